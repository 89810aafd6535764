"""Which launcher port goes with a laser sensor port."""

from __future__ import annotations

from pathlib import Path
from urllib.parse import parse_qsl, quote, urlsplit

__all__ = ["launcher_url_for", "sim_port_for_rig"]


def sim_port_for_rig(port: str, rig_file: str | Path | None) -> str:
    """A ``sim://`` port that simulates the rig file ``rig_file`` (its impactor, specimen and
    sensor) unless the URL names its own ``calib`` file; any other port unchanged.

    This is what makes the simulated rig simulate the rig the trace will store, so the
    simulation and the identification read the test from one file."""
    parts = urlsplit(port)
    if (parts.scheme.lower() != "sim" or rig_file is None or not Path(rig_file).is_file()
            or any(k == "calib" for k, _ in parse_qsl(parts.query))):
        return port
    calib = "calib=" + quote(str(Path(rig_file).resolve()), safe="/")
    base = port.split("?", 1)[0]
    return f"{base}?{parts.query}{'&' if parts.query else ''}{calib}"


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
