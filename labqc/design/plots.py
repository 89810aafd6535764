"""Figures of a protector design, of the kinds of thesis Figs. 4.12-4.15 and D.1-D.2.

matplotlib is imported on use, with the non-interactive Agg backend.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from labqc.design.protector import SWEEP_W_U, ProtectorDesign
from labqc.errors import LabqcError
from labqc.materials.registry import model_info

__all__ = ["plot_design", "check_plot_path", "PLOT_SUFFIXES"]

PLOT_SUFFIXES = (".png", ".pdf", ".svg")

_MARK = {"weighted": ("o", "C3"), "l2": ("s", "C2"), "minmax": ("D", "C4"),
         "min_restitution": ("v", "C5")}
_LABEL = {"weighted": "weighted sum", "l2": "L2 compromise", "minmax": "min-max compromise",
          "min_restitution": "min. restitution"}


def check_plot_path(path) -> Path:
    """The plot path as a Path, or :class:`~labqc.errors.LabqcError` for an unknown suffix."""
    path = Path(path)
    if path.suffix.lower() not in PLOT_SUFFIXES:
        raise LabqcError(f"plot file must end in {', '.join(PLOT_SUFFIXES)}, got {path.name!r}")
    return path


def plot_design(design: ProtectorDesign, path) -> Path:
    """Draw the six-panel design figure and save it to ``path`` (.png, .pdf or .svg).

    Panels: (a) the objectives f_u, f_a over Pi_tau_theta (cf. Fig. 4.12a,f); (b) weighted
    sums F for several weights with their minima (Fig. 4.12b-e); (c) the restitution and its
    minimum (dissipation); (d) the distances d_u, d_a, ||d||_2 and max d_i with the L2 and
    min-max optima (Fig. 4.13a); (e) the Pareto front in the space of distances with the L2
    circle and the line d_u = d_a (Fig. 4.13b); (f) the Pareto front in objective space with
    the tangent of slope -w_u/w_a at the weighted optimum (Fig. D.2).
    """
    path = check_plot_path(path)
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    c = design.curves
    x, fu, fa, pr = c["Pi_tau_theta"], c["f_u"], c["f_a"], c["Pi_rest"]
    fs = np.array(design.ideal)
    du, da = fu - fs[0], fa - fs[1]
    if design.normalisation == "relative":
        du, da = du / abs(fs[0]), da / abs(fs[1])
    opt = design.optimum

    fig, axs = plt.subplots(2, 3, figsize=(15, 9), constrained_layout=True)
    title = design.model + (f", {_shape_label(design)}" if design.shape is not None else "")
    title += ", half-space" if design.chi == 0 else (
        f", finite specimen chi = {design.chi:.3g}, nu = {design.nu:g}, {design.base} base")
    src = "library" if design.source == "library" else "direct simulation"
    fig.suptitle(f"Protector design: {title}  (curves: {src})")

    ax = axs[0, 0]
    ax.semilogx(x, fu, "C0-", label=r"$f_u = 1 - u_{el}/u_{ve}$")
    ax.semilogx(x, fa, "C1-", label=r"$f_a = a_{ve}/a_{el} - 1$")
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.set_xlabel(r"$\Pi_{\tau\theta} = \tau/\theta$")
    ax.set_ylabel("objective")
    ax.set_title("(a) single objectives")
    ax.legend()

    ax = axs[0, 1]
    ws = sorted(set(SWEEP_W_U[1:-1]) | {design.w_u})
    for i, w in enumerate(ws):
        F = w * fu + (1.0 - w) * fa
        ax.semilogx(x, F, color=f"C{i}", label=rf"$w_u$ = {w:g}")
        sol = next((s for s in design.sweep if abs(s.w_u - w) < 1e-12), None)
        if sol is None and abs(w - design.w_u) < 1e-12:
            sol = opt["weighted"]
        if sol is not None:
            ax.plot(sol.Pi_tau_theta, sol.F, "o", color=f"C{i}", mfc="none", ms=8)
    o = opt["weighted"]
    ax.annotate(rf"$\tau^*/\theta$ = {o.Pi_tau_theta:.3g}", (o.Pi_tau_theta, o.F),
                textcoords="offset points", xytext=(8, -14))
    ax.set_xlabel(r"$\Pi_{\tau\theta}$")
    ax.set_ylabel(r"$F = w_u f_u + w_a f_a$")
    ax.set_title("(b) weighted sums and their minima")
    ax.legend()

    ax = axs[0, 2]
    ax.semilogx(x, pr, "C0-")
    o = opt["min_restitution"]
    ax.plot(o.Pi_tau_theta, o.Pi_rest, *_MARK["min_restitution"][:1],
            color=_MARK["min_restitution"][1], ms=8,
            label=rf"min at $\Pi_{{\tau\theta}}$ = {o.Pi_tau_theta:.3g}")
    ax.set_xlabel(r"$\Pi_{\tau\theta}$")
    ax.set_ylabel(r"$\Pi_{rest} = v_{final}/V$")
    ax.set_ylim(bottom=0.0)
    ax.set_title("(c) restitution (dissipation objective)")
    ax.legend()

    ax = axs[1, 0]
    norm = np.sqrt(du**2 + da**2)
    ax.semilogx(x, du, "C0-", label=r"$d_u$")
    ax.semilogx(x, da, "C1-", label=r"$d_a$")
    ax.semilogx(x, norm, "k:", label=r"$\|d\|_2$")
    ax.semilogx(x, np.maximum(du, da), "0.5", lw=0.8, ls="--", label=r"max $d_i$")
    for key in ("l2", "minmax"):
        o = opt[key]
        m, col = _MARK[key]
        ax.plot(o.Pi_tau_theta, o.value, m, color=col, ms=8,
                label=rf"{_LABEL[key]}: {o.Pi_tau_theta:.3g}")
    ax.set_xlabel(r"$\Pi_{\tau\theta}$")
    ax.set_ylabel("normalised distance")
    ax.set_title(f"(d) distances to the ideal point ({design.ideal_rule})")
    ax.legend(fontsize=8)

    pf = design.pareto
    ax = axs[1, 1]
    ax.plot(pf.d[:, 0], pf.d[:, 1], "k-", lw=2, label="Pareto front")
    o = opt["l2"]
    r = np.hypot(o.d_u, o.d_a)
    t = np.linspace(0, np.pi / 2, 100)
    ax.plot(r * np.cos(t), r * np.sin(t), "C2--", lw=0.8)
    lim = float(np.nanmax(np.concatenate([pf.d[:, 0], pf.d[:, 1], [r]])))
    ax.plot([0, lim], [0, lim], "C4:", lw=0.8)
    for key in ("l2", "minmax", "weighted"):
        o = opt[key]
        m, col = _MARK[key]
        ax.plot(o.d_u, o.d_a, m, color=col, ms=8, label=rf"{_LABEL[key]}: {o.Pi_tau_theta:.3g}")
    ax.set_xlabel(r"$d_u$")
    ax.set_ylabel(r"$d_a$")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("(e) Pareto front, space of distances")
    ax.legend(fontsize=8)

    ax = axs[1, 2]
    ax.plot(pf.f[:, 0], pf.f[:, 1], "k-", lw=2, label="Pareto front")
    o = opt["weighted"]
    if o.w_a > 0:
        s = -o.w_u / o.w_a
        span = np.array([-0.3, 0.3]) * max(1e-9, float(np.ptp(pf.f[:, 0])))
        ax.plot(o.f_u + span, o.f_a + s * span, "C3--", lw=1.5,
                label=f"tangent, slope {s:.3g}")
    for key in ("weighted", "l2", "minmax"):
        o = opt[key]
        m, col = _MARK[key]
        ax.plot(o.f_u, o.f_a, m, color=col, ms=8, label=_LABEL[key])
    ax.set_xlabel(r"$f_u$")
    ax.set_ylabel(r"$f_a$")
    ax.set_title("(f) Pareto front, objective space")
    ax.legend(fontsize=8)

    if design.rebound_limit is not None:  # the fluid's not-ejected band, left of the curves
        for ax in (axs[0, 0], axs[0, 1], axs[0, 2], axs[1, 0]):
            left = design.rebound_limit / 3.0
            ax.axvspan(left, design.rebound_limit, color="0.88", zorder=0)
            ax.set_xlim(left=left)
        axs[0, 0].text(design.rebound_limit / 2.9, 0.02, "not ejected", rotation=90,
                       transform=axs[0, 0].get_xaxis_transform(), fontsize=8, color="0.35")

    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _shape_label(design: ProtectorDesign) -> str:
    """The shape parameter (and fixed parameters) with their registry symbols."""
    info = model_info(design.model)
    parts = [f"{info.shape_param.label} = {design.shape:g}"]
    parts += [f"{info.param(k).label} = {v:g}" for k, v in design.fixed.items()]
    return ", ".join(parts)
