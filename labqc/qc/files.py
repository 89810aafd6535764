"""Atomic file output (kept for existing imports): see :mod:`labqc.io.atomic`."""

from __future__ import annotations

from labqc.io.atomic import atomic_path, atomic_write_bytes, atomic_write_text

__all__ = ["atomic_path", "atomic_write_text", "atomic_write_bytes"]
