"""Master-curve figures of the thesis kinds, drawn from a library (PNG or PDF).

* ``family``: Pi_u, Pi_rest, Pi_a against Pi_tau_theta, one curve per shape parameter
  (thesis Figs. 4.6-4.10 b, d, f; SLS with its (1-alpha)^-+0.4 limits);
* ``au-plane``: Pi_a against Pi_u for all models (Fig. 4.11c), with the elastic line
  Pi_a = 1/Pi_u (u_el * a_el = 1.25 V² for any modulus);
* ``<model>-chart`` (``srkv-chart``, ``log-chart``, ... one per model with a shape
  parameter): the model's identification chart. For a solid, Pi_rest against Pi_u for a
  family of shape values with iso-Pi_tau_theta lines (Fig. 4.16a, the SRKV chart); for a
  fluid, Pi_rest against Pi_theta_tu = theta/t_u (Fig. 4.18a, the LOG chart).

Shape families, symbols and colours are the model registry's declarations
(``ModelInfo.plot_shapes``, ``Param.symbol``, ``ModelInfo.color``).

matplotlib is imported only here, through its object-oriented API (no global state).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from labqc.errors import LabqcError
from labqc.library.groups import check_model
from labqc.materials import material
from labqc.materials.registry import master_curve_models, model_info

__all__ = ["PLOT_KINDS", "make_plot", "plot_family", "plot_au_plane", "plot_chart",
           "plot_srkv_chart", "plot_log_chart", "FAMILY_SHAPES", "plot_kinds"]

_CHART = "-chart"


def _chart_models() -> tuple[str, ...]:
    return tuple(m for m in master_curve_models() if model_info(m).shape is not None)


def plot_kinds() -> tuple[str, ...]:
    """The figure kinds: family, au-plane and one ``<model>-chart`` per shape model."""
    return ("family", "au-plane", *(m.lower() + _CHART for m in _chart_models()))


def _family_shapes() -> dict:
    return {m: (model_info(m).plot_shapes or (None,)) if model_info(m).shape else (None,)
            for m in master_curve_models()}


def __getattr__(name: str):
    # PLOT_KINDS and FAMILY_SHAPES (shape values drawn by default, thesis-like families)
    # follow the model registry (computed at each access)
    if name == "PLOT_KINDS":
        return plot_kinds()
    if name == "FAMILY_SHAPES":
        return _family_shapes()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _chart_model(kind: str) -> str:
    """The model of chart kind ``<model>-chart``."""
    for m in _chart_models():
        if kind == m.lower() + _CHART:
            return m
    raise LabqcError(f"unknown plot {kind!r}; allowed: {', '.join(plot_kinds())}")


def _figure(ncols: int = 1, width: float = 5.0, height: float = 4.0):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width * ncols, height), layout="constrained")
    axes = [fig.add_subplot(1, ncols, k + 1) for k in range(ncols)]
    return fig, axes


def _save(fig, out) -> Path:
    out = Path(out)
    if out.suffix.lower() not in (".png", ".pdf"):
        raise LabqcError(f"figure file must end in .png or .pdf, got {out.name!r}")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=150)
    return out


def _curve(lib, model, shape, chi, nu, base, fixed=None, n=400):
    rng = lib.ranges(model, chi, base)["Pi_tau_theta"]
    x = np.logspace(np.log10(rng[0]), np.log10(rng[1]), n)
    r = lib.lookup(model, shape=shape, Pi_tau_theta=x, chi=chi, nu=nu, base=base,
                   fixed=fixed or None)
    return x, r


def _fixed(lib, model, fixed, chi, base) -> dict[str, float]:
    """The values of the model's fixed parameters for a figure: the given ones (checked), or
    the middle tabulated node of each fixed axis."""
    info = model_info(model)
    if fixed:
        return info.check_fixed(fixed)
    if not info.fixed:
        return {}
    t = lib.table(model, chi, base)
    return {f: t.spec.axis(f).values[(len(t.spec.axis(f).values) - 1) // 2] for f in info.fixed}


def _fixed_text(model, fx) -> str:
    info = model_info(model)
    return "".join(f", {info.param(k).label} = {v:g}" for k, v in fx.items())


def _shapes(lib, model, shapes, chi, base):
    info = model_info(model)
    if info.shape is None:
        return [None]
    lo, hi = lib.ranges(model, chi, base)["shape"]
    vals = (info.plot_shapes or _node_family(lib, model, chi, base)) if shapes is None else shapes
    vals = [float(s) for s in vals if lo <= float(s) <= hi]
    if not vals:
        raise LabqcError(f"no shape value of the family lies in the library range [{lo}, {hi}]")
    return vals


def _node_family(lib, model, chi, base, n=6):
    """Up to ``n`` tabulated shape nodes, evenly picked (for a model without plot_shapes)."""
    t = lib.table(model, chi, base)
    v = np.array(t.spec.axis("shape").values)
    return tuple(v[np.unique(np.linspace(0, v.size - 1, min(n, v.size)).round().astype(int))])


def _label(model, s):
    return model if s is None else f"{model_info(model).shape_param.label} = {s:g}"


def _instantaneous_scaling(model) -> bool:
    """True when the model's Hertz scales use its instantaneous modulus (E_ref·J(0+) = 1):
    then Pi_u grows well above 1 and is drawn on a log axis."""
    info = model_info(model)
    kw = {info.modulus: 1.0, "tau": 1.0}
    for p in info.params:
        if p.name not in kw:
            kw[p.name] = _inside(p)
    m = material(model, **kw)
    return abs(float(m.J0) * float(m.E_ref) - 1.0) < 1e-9


def _inside(p) -> float:
    """A value inside the admissible range of ``p`` (for a nominal material)."""
    if np.isinf(p.hi):
        return p.lo + 1.0
    return 0.5 * (p.lo + p.hi)


def _relaxed_ratio(model, s) -> float | None:
    """E_eq/E_ref of a solid with an equilibrium modulus (its ``Y_eq`` declaration), else
    None: the long-time Hertz limits are Pi_u = ratio^-0.4, Pi_a = ratio^0.4."""
    f = model_info(model).aux.get("Y_eq")
    return None if f is None or s is None else float(f(1.0, s))


def plot_family(lib, model: str, out, chi: float = 0.0, nu: float = 0.0,
                base: str = "bonded", shapes=None, fixed=None) -> Path:
    """Pi_u, Pi_rest and Pi_a against Pi_tau_theta for a family of shape parameters (at the
    given values of the model's fixed parameters, default: their middle tabulated nodes)."""
    model = check_model(model)
    fx = _fixed(lib, model, fixed, chi, base)
    fig, axes = _figure(3, 4.3, 3.8)
    for s in _shapes(lib, model, shapes, chi, base):
        x, r = _curve(lib, model, s, chi, nu, base, fx)
        for ax, key in zip(axes, ("Pi_u", "Pi_rest", "Pi_a"), strict=True):
            ax.plot(x, r[key], label=_label(model, s))
        ratio = _relaxed_ratio(model, s)
        if ratio is not None and ratio > 0 and abs(ratio - 1.0) > 1e-12:
            axes[0].axhline(ratio ** -0.4, ls=":", lw=0.8, color="0.5")
            axes[2].axhline(ratio ** 0.4, ls=":", lw=0.8, color="0.5")
    for ax, ylab in zip(axes, ("Π_u = u_ve/u_el", "Π_rest = v_final/V", "Π_a = a_ve/a_el"),
                        strict=True):
        ax.set_xscale("log")
        ax.set_xlabel("Π_τθ = τ/θ")
        ax.set_ylabel(ylab)
        ax.grid(True, which="both", lw=0.3)
    if _instantaneous_scaling(model):
        axes[0].set_yscale("log")
        axes[2].set_yscale("log")
    where = "half-space" if not chi else f"χ = {chi:g}, ν = {nu:g}, {base} base"
    fig.suptitle(f"{model} master curves ({where}{_fixed_text(model, fx)})")
    axes[1].legend(fontsize=7)
    return _save(fig, out)


def plot_au_plane(lib, out, chi: float = 0.0, nu: float = 0.0, base: str = "bonded") -> Path:
    """Pi_a against Pi_u for all models (log-log), with the elastic line Pi_a = 1/Pi_u."""
    fig, (ax,) = _figure(1, 6.0, 5.0)
    colors = {m: model_info(m).color for m in lib.models}
    for model in lib.models:
        fx = _fixed(lib, model, None, chi, base)
        for k, s in enumerate(_shapes(lib, model, None, chi, base)):
            _, r = _curve(lib, model, s, chi, nu, base, fx)
            ax.plot(r["Pi_u"], r["Pi_a"], color=colors[model], lw=0.9, alpha=0.5 + 0.5 * (k % 2),
                    label=model + _fixed_text(model, fx) if k == 0 else None)
    u = np.logspace(-1, 1.5, 50)
    ax.plot(u, 1.0 / u, "k--", lw=1.0, label="elastic: Π_a Π_u = 1")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("Π_u = u_ve/u_el")
    ax.set_ylabel("Π_a = a_ve/a_el")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Maximum deceleration against maximum penetration")
    return _save(fig, out)


def plot_chart(lib, model: str, out, chi: float = 0.0, nu: float = 0.0, base: str = "bonded",
               shapes=None, fixed=None) -> Path:
    """The identification chart of ``model``: for a solid Pi_rest against Pi_u per shape value
    with iso-Pi_tau_theta lines (thesis Fig. 4.16a), for a fluid Pi_rest against
    Pi_theta_tu = theta/t_u per shape value (Fig. 4.18a); fixed parameters as in
    :func:`plot_family`."""
    model = check_model(model)
    info = model_info(model)
    if info.shape is None:
        raise LabqcError(f"{model} has no shape parameter: draw its family plot instead")
    fx = _fixed(lib, model, fixed, chi, base)
    sym = info.shape_param.label
    fig, (ax,) = _figure(1, 6.0, 5.0)
    if info.fluid:
        for s in _shapes(lib, model, shapes, chi, base):
            _, r = _curve(lib, model, s, chi, nu, base, fx)
            ax.plot(r["Pi_theta_tu"], r["Pi_rest"], label=f"{sym} = {s:g}")
        ax.set_xscale("log")
        ax.set_xlabel("Π_θtu = θ/t_u")
        ax.set_ylabel("Π_rest = v_final/V")
        ax.grid(True, which="both", lw=0.3)
        ax.legend(fontsize=8)
        ax.set_title(f"{model}: restitution against θ/t_u{_fixed_text(model, fx)}")
        return _save(fig, out)
    for s in _shapes(lib, model, shapes, chi, base):
        _, r = _curve(lib, model, s, chi, nu, base, fx)
        ax.plot(r["Pi_u"], r["Pi_rest"], label=f"{sym} = {s:g}")
    lo, hi = lib.ranges(model, chi, base)["shape"]
    fam = _shapes(lib, model, shapes, chi, base)
    ss = np.linspace(max(lo, min(fam)), min(hi, max(fam)), 60)
    x_lo, x_hi = lib.ranges(model, chi, base)["Pi_tau_theta"]
    for p in (v for v in (0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0) if x_lo <= v <= x_hi):
        r = lib.lookup(model, shape=ss, Pi_tau_theta=p, chi=chi, nu=nu, base=base,
                       fixed=fx or None)
        ax.plot(r["Pi_u"], r["Pi_rest"], "k:", lw=0.7)
        ax.annotate(f"Π_τθ={p:g}", (r["Pi_u"][-1], r["Pi_rest"][-1]), fontsize=6)
    ax.set_xlabel(f"Π_u = u_ve/u_el (u_el with {info.modulus})")
    ax.set_ylabel("Π_rest = v_final/V")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{model}: restitution against penetration (identification chart)"
                 f"{_fixed_text(model, fx)}")
    return _save(fig, out)


def plot_srkv_chart(lib, out, chi: float = 0.0, nu: float = 0.0, base: str = "bonded",
                    shapes=None) -> Path:
    """The ``srkv-chart`` (:func:`plot_chart` of that model; kept for existing callers)."""
    return plot_chart(lib, _chart_model("srkv" + _CHART), out, chi, nu, base, shapes)


def plot_log_chart(lib, out, chi: float = 0.0, nu: float = 0.0, base: str = "bonded",
                   shapes=None) -> Path:
    """The ``log-chart`` (:func:`plot_chart` of that model; kept for existing callers)."""
    return plot_chart(lib, _chart_model("log" + _CHART), out, chi, nu, base, shapes)


def make_plot(kind: str, lib, out, model: str | None = None, chi: float = 0.0,
              nu: float = 0.0, base: str = "bonded", fixed=None) -> Path:
    """Draw figure ``kind`` (one of :func:`plot_kinds`) into ``out`` (.png or .pdf); the
    family plot draws ``model`` (default: the library's first model with a shape parameter);
    ``fixed`` gives the values of its fixed parameters (family and chart plots)."""
    kinds = plot_kinds()
    if kind not in kinds:
        raise LabqcError(f"unknown plot {kind!r}; allowed: {', '.join(kinds)}")
    if kind == "family":
        if model is None:
            with_shape = [m for m in lib.models if model_info(m).shape is not None]
            if not with_shape:
                raise LabqcError("the library has no model with a shape parameter; give --model")
            model = with_shape[0]
        return plot_family(lib, model, out, chi, nu, base, fixed=fixed)
    if model is not None:
        raise LabqcError(f"--model applies to the family plot only, not to {kind}")
    if kind == "au-plane":
        if fixed:
            raise LabqcError("fixed parameters apply to the family and chart plots, not to "
                             "au-plane (it draws every model at its middle tabulated values)")
        return plot_au_plane(lib, out, chi, nu, base)
    return plot_chart(lib, _chart_model(kind), out, chi, nu, base, fixed=fixed)
