"""Validated access to TOML tables (calibration files, product specs).

Every error names the file, the key and what is allowed.
"""

from __future__ import annotations

import math
import os
import stat
from pathlib import Path
from typing import Any

from labqc.errors import LabqcError

__all__ = ["TomlTable", "MAX_TOML_BYTES", "read_limited"]

#: Largest TOML file labqc reads (rig, sensor, spec, lot) [bytes]; real ones are < 10 kB.
MAX_TOML_BYTES = 1_000_000


def read_limited(path: str | Path, what: str, limit: int = MAX_TOML_BYTES) -> bytes:
    """The bytes of a small regular file, read without trusting its size.

    Refuses a missing file, anything but a regular file (``/dev/zero``, a FIFO, a folder)
    and a file larger than ``limit`` bytes (checked on the open file and while reading, so
    a file that grows meanwhile is refused too). ``what`` names the file in the messages
    ("calibration file", "spec file").
    """
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise LabqcError(f"{what} {path} does not exist") from None
    except OSError as exc:
        raise LabqcError(f"{what} {path} cannot be read: {exc.strerror}") from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        kind = "a folder" if stat.S_ISDIR(mode) else "not a regular file"
        raise LabqcError(f"{what} {path} is {kind}; give a TOML file")
    with os.fdopen(fd, "rb") as f:
        try:
            raw = f.read(limit + 1)
        except OSError as exc:
            raise LabqcError(f"{what} {path} cannot be read: {exc.strerror}") from None
    if len(raw) > limit:
        raise LabqcError(f"{what} {path} is larger than {limit} bytes; a labqc TOML file is "
                         f"a few kB (is it the right file?)")
    return raw


class TomlTable:
    """Typed access to one TOML table with errors naming file, key and allowed values.

    ``allowed`` (a set of key names, or None for any) is checked on construction.
    ``numbers_as_text``: whether ``string()`` accepts a bare number as its text (product
    specs accept ``revision = 1`` for ``"1"``; calibration files do not).
    """

    numbers_as_text = False

    def __init__(self, table: Any, file: str, section: str, allowed: set[str] | None):
        if not isinstance(table, dict):
            raise LabqcError(f"{file}: [{section}] must be a table")
        if allowed is not None:
            unknown = sorted(set(table) - allowed)
            if unknown:
                raise LabqcError(f"{file}: unknown key {section}.{unknown[0]}; allowed keys in "
                                 f"[{section}]: {', '.join(sorted(allowed))}")
        self.t, self.file, self.section = table, file, section

    def where(self, key: str) -> str:
        return f"{self.file}: {self.section}.{key}"

    def has(self, key: str) -> bool:
        return key in self.t

    def number(self, key: str, lo: float, hi: float, *, default: float | None = None,
               lo_open: bool = False, hi_open: bool = False, allow_inf: bool = False,
               required: bool = True) -> float | None:
        rng = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
        rng += " or inf" if allow_inf else ""
        if key not in self.t:
            if default is not None or not required:
                return default
            raise LabqcError(f"{self.where(key)} is missing; allowed range {rng}")
        v = self.t[key]
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise LabqcError(f"{self.where(key)} = {v!r} is not a number; allowed range {rng}")
        v = float(v)
        if allow_inf and v == math.inf:
            return v
        outside = v < lo or v > hi or (lo_open and v == lo) or (hi_open and v == hi)
        if not math.isfinite(v) or outside:
            raise LabqcError(f"{self.where(key)} = {v!r} is outside the allowed range {rng}")
        return v

    def integer(self, key: str, lo: int, hi: int, *, default: int | None = None) -> int:
        if key not in self.t:
            if default is not None:
                return default
            raise LabqcError(f"{self.where(key)} is missing; allowed: an integer {lo}..{hi}")
        v = self.t[key]
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise LabqcError(f"{self.where(key)} = {v!r}; allowed: an integer {lo}..{hi}")
        return int(v)

    def string(self, key: str, *, choices: tuple[str, ...] | None = None,
               default: str | None = None) -> str:
        if key not in self.t:
            if default is not None:
                return default
            allowed = " | ".join(choices) if choices else "a non-empty string"
            raise LabqcError(f"{self.where(key)} is missing; allowed: {allowed}")
        v = self.t[key]
        if (self.numbers_as_text and isinstance(v, int | float) and not isinstance(v, bool)
                and choices is None):
            v = str(v)  # revision = 1 is as good as revision = "1"
        if not isinstance(v, str) or not v.strip():
            raise LabqcError(f"{self.where(key)} = {v!r} must be a non-empty string")
        if choices is not None and v not in choices:
            raise LabqcError(f"{self.where(key)} = {v!r} is not allowed; allowed: "
                             + " | ".join(choices))
        return v

    def boolean(self, key: str, default: bool) -> bool:
        if key not in self.t:
            return default
        v = self.t[key]
        if not isinstance(v, bool):
            raise LabqcError(f"{self.where(key)} = {v!r}; allowed: true | false")
        return v
