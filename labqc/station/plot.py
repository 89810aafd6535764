"""``labqc rig --plot``: one PNG per shot (headless backend) beside its trace file.

Three panels against time from contact onset: penetration u, velocity v and deceleration a of
this shot (bold) over the specimen's earlier kept shots (thin), with the spec's bands where it
has one for the panel (``u_max``; ``a_max`` or ``peak_g``; ``v_final``, or ``restitution``
times this shot's V, as the rebound speed) shaded.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from labqc.io.atomic import atomic_path
from labqc.qc.tasks import analyse_file

__all__ = ["shot_figure", "G"]

#: Standard gravity [m/s^2] (peak_g bands in g).
G = 9.80665


def _curves(session, name: str):
    """(t, u, v, a) of a kept file, analysed once per session (None if not analysable)."""
    if name not in session._curves:
        res = analyse_file(str(session.lot_dir / name))
        kin = res.get("kinematics")
        session._curves[name] = None if kin is None else (kin.t, kin.u, kin.v, kin.a, kin.V)
    return session._curves[name]


def _band(spec, quantity: str):
    for b in spec.measured:
        if b.quantity == quantity:
            return b
    return None


def shot_figure(session, att, judged: dict[str, Any] | None) -> Path | None:
    """Draw the shot's figure; returns its path (None if the shot has no analysable trace)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    this = _curves(session, att.file) if att.file else None
    if this is None:
        return None
    earlier = [a.file for a in session.state.kept(att.specimen) if a.file != att.file]
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 7.5), sharex=True)
    labels = (("u", 1e3, "penetration u [mm]"), ("v", 1.0, "velocity v [m/s]"),
              ("a", 1.0 / G, "deceleration a [g]"))
    for name in earlier:
        c = _curves(session, name)
        if c is None:
            continue
        for k, ax in enumerate(axes):
            ax.plot(c[0], c[k + 1] * labels[k][1], lw=0.8, color="0.6", label=name)
    for k, ax in enumerate(axes):
        ax.plot(this[0], this[k + 1] * labels[k][1], lw=1.8, color="C0", label=att.file)
        ax.set_ylabel(labels[k][2])
        ax.grid(alpha=0.3)
    spec = session.spec
    V = this[4]
    shades = []
    b = _band(spec, "u_max")
    if b is not None:
        shades.append((0, b.min, b.max, 1e3, "u_max band"))
    b = _band(spec, "v_final") or _band(spec, "restitution")
    if b is not None:
        f = 1.0 if b.quantity == "v_final" else V
        shades.append((1, None if b.max is None else -b.max * f,
                       None if b.min is None else -b.min * f, 1.0, f"rebound ({b.quantity}) band"))
    b = _band(spec, "a_max") or _band(spec, "peak_g")
    if b is not None:
        f = 1.0 / G if b.quantity == "a_max" else 1.0
        shades.append((2, b.min, b.max, f, f"{b.quantity} band"))
    for k, lo, hi, f, label in shades:
        ax = axes[k]
        y0, y1 = ax.get_ylim()
        lo = y0 if lo is None else lo * f
        hi = y1 if hi is None else hi * f
        ax.axhspan(lo, hi, color="C2", alpha=0.15, label=label)
    axes[0].legend(fontsize=7, loc="best")
    axes[-1].set_xlabel("time from contact onset [s]")
    verdict = att.verdict or "?"
    fig.suptitle(f"{att.file}: specimen {att.specimen}, {verdict}", fontsize=10)
    fig.tight_layout()
    path = (session.lot_dir / att.file).with_suffix(".rig.png")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=90)
    plt.close(fig)
    return path
