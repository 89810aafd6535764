"""Which launcher port goes with a laser sensor port."""

from __future__ import annotations

from urllib.parse import urlsplit

__all__ = ["launcher_url_for"]


def launcher_url_for(port: str) -> str | None:
    """The launcher port that goes with a ``sim://`` or ``replay://`` laser port (None for a
    device path: a real rig names its launcher)."""
    parts = urlsplit(port)
    scheme = parts.scheme.lower()
    if scheme == "sim":
        return f"sim://launcher{'?' + parts.query if parts.query else ''}"
    if scheme == "replay":
        q = "&".join(p for p in parts.query.split("&") if p and not p.startswith("device="))
        base = port.split("?", 1)[0]
        return f"{base}?{q + '&' if q else ''}device=launcher"
    return None
