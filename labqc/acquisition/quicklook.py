"""The operator's quick look at a shot: a contact detection and a figure (not the analysis)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["detect_contact", "quicklook"]


def detect_contact(t, x, valid, surface: float | None = None) -> dict[str, Any] | None:
    """A quick contact detection for the operator's figure (not the analysis).

    The contact starts where the sled passes the calibrated ``surface`` position (or, without
    one, where the central-difference velocity falls below 95 % of the approach plateau's
    median) and ends where the velocity reaches 95 % of the rebound plateau's median (a
    viscoelastic surface has not recovered when the sled leaves it, so the sled is still
    beyond the surface position at separation).

    Returns
    -------
    dict or None
        ``t_start``, ``t_end`` [s], ``x_max`` [m] at ``t_max``, ``V_in``, ``V_out`` [m/s]
        (plateau medians), ``t_free_start`` [s] (where the free run before contact begins:
        the first sample at 95 % of ``V_in``), ``method``; None when no forward motion and
        return are found.
    """
    t = np.asarray(t, float)
    x = np.where(np.asarray(valid, bool), np.asarray(x, float), np.nan)
    if t.size < 5 or np.all(np.isnan(x)):
        return None
    v = np.full(t.size, np.nan)
    v[1:-1] = (x[2:] - x[:-2]) / (t[2:] - t[:-2])
    p = int(np.nanargmax(x))
    vin = v[:p][v[:p] > 0.5 * np.nanmax(v[:p])] if p > 2 and np.any(v[:p] > 0) else np.array([])
    after = v[p:]
    vout = after[after < 0.5 * np.nanmin(after)] if np.any(after < 0) else np.array([])
    if vin.size == 0 or vout.size == 0:
        return None
    V_in, V_out = float(np.median(vin)), float(np.median(vout))
    later = np.flatnonzero(v[p:] <= 0.95 * V_out)
    end = p + int(later[0]) if later.size else t.size - 1
    if surface is not None and np.nanmax(x) > surface:
        start = int(np.flatnonzero(x > surface)[0])
        method = "surface position, rebound plateau"
    else:
        before = np.flatnonzero(v[:p] >= 0.95 * V_in)
        start = int(before[-1]) if before.size else 0
        method = "velocity plateaus"
    plateau = np.flatnonzero(v[:start] >= 0.95 * V_in) if start > 0 else np.array([], int)
    t_free = float(t[plateau[0]]) if plateau.size else float(t[0])
    return {"t_start": float(t[start]), "t_end": float(t[end]), "x_max": float(x[p]),
            "t_max": float(t[p]), "V_in": V_in, "V_out": -V_out, "method": method,
            "t_free_start": t_free}


def quicklook(rec, png: str | Path, *, contact: dict[str, Any] | None = None) -> Path:
    """Save the operator's figure of a shot: position and velocity, contact shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, x, valid = rec.time, rec.position, rec.valid
    xv = np.where(valid, x, np.nan)
    v = np.full(t.size, np.nan)
    if t.size > 2:
        v[1:-1] = (xv[2:] - xv[:-2]) / (t[2:] - t[:-2])
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(8, 5.5), constrained_layout=True)
    a1.plot(t, xv * 1e3, lw=1)
    bad = ~valid
    if np.any(bad):
        y0 = np.nanmin(xv * 1e3) if np.any(valid) else 0.0
        a1.plot(t[bad], np.full(np.count_nonzero(bad), y0), "|", color="tab:red", ms=8,
                label=f"invalid ({np.count_nonzero(bad)})")
        a1.legend(loc="upper left")
    a2.plot(t, v, lw=0.8)
    for ax in (a1, a2):
        ax.axvline(0.0, color="k", ls=":", lw=0.8)
        if contact:
            ax.axvspan(contact["t_start"], contact["t_end"], color="tab:orange", alpha=0.25)
        ax.grid(alpha=0.3)
    a1.set_ylabel("position [mm]")
    a2.set_ylabel("velocity [m/s] (central diff.)")
    a2.set_xlabel("time since FIRE [s]")
    st = rec.attrs.get("status", "?")
    title = (f"{Path(rec.path).name}: {st}, {t.size} samples, lost {rec.attrs.get('n_lost', 0)}, "
             f"invalid {int(np.count_nonzero(bad))}")
    if contact:
        title += (f"\nV_in {contact['V_in']:.3f} m/s, V_out {contact['V_out']:.3f} m/s, "
                  f"contact {1e3 * (contact['t_end'] - contact['t_start']):.1f} ms "
                  f"({contact['method']})")
    else:
        title += "\nno contact detected: check the shot"
    a1.set_title(title, fontsize=9)
    png = Path(png)
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png
