"""Dirichlet (Prony) series of creep compliances with a measured, bounded error.

A :class:`DirichletSeries` represents

    J_fit(t) = J0 + sum_i J_i (1 - exp(-t/lam_i)) + inv_eta * t

which the solvers use for O(n K) hereditary integrals with exponential integrators.

Exact representations (Elastic, MX, SLS, PL with beta = 1, FZ with q = 1, Prony) are built
in closed form. PL, SRKV, LOG and FZ are fitted in dimensionless time x = t/tau by
non-negative least squares (``scipy.optimize.nnls``): log-spaced retardation times from one
decade below to one decade above the window (for SRKV, LOG and FZ at least up to x = 10,
where their creep spectrum lives), plus one fast term three decades below, which absorbs
creep that happens before the window (important for small beta), plus the times a model
declares for a narrow spectrum (FZ: a cluster around its retardation time), rows weighted by
1/J, J0 fixed to J(0+), and a linear fluid column for PL and LOG. The number of terms per decade is increased through
``(1, 2, 3, 4, 6, 8)`` until the maximum relative error, measured on a log grid with
max(24, 16 m) points per decade (m terms per decade) over the window and refined around
its largest peaks, is <= rtol.

What a fit needs to know about a model (E_ref·J(τx) as a function of x and the shape values,
E_ref·J(0+), fluid or not, the smallest top retardation time) comes from its registry
declaration (:class:`labqc.materials.registry.ModelInfo`). The *shape values* are the shape
parameter followed by the model's fixed parameters (``(alpha, q)`` for FZ, ``(beta,)`` for
PL).

The window is snapped outward to whole half decades of t/tau and the dimensionless fit cached
(``functools.lru_cache`` keyed by model, shape values, snapped window, rtol), so a repeated
request costs microseconds and a new one a few milliseconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from scipy.optimize import nnls

from labqc.errors import LabqcError
from labqc.materials._checks import _time_array
from labqc.materials._dimless import sum_creep_integral, sum_exp
from labqc.materials.interconversion import dirichlet_to_prony
from labqc.materials.registry import ModelInfo, model_info

if TYPE_CHECKING:  # pragma: no cover
    from labqc.materials.base import Material

__all__ = [
    "DirichletSeries",
    "TERMS_PER_DECADE",
    "fit_dirichlet",
    "clear_cache",
]

TERMS_PER_DECADE = (1, 2, 3, 4, 6, 8)
MAX_DECADES = 30.0


def _readonly(a) -> np.ndarray:
    arr = np.array(a, dtype=float)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class DirichletSeries:
    """Dirichlet series ``J0 + sum J_i (1 - exp(-t/lam_i)) + inv_eta t`` of a creep compliance.

    Attributes
    ----------
    J0 : float
        Instantaneous compliance J(0+) [1/Pa].
    J_i : ndarray
        Retardation strengths [1/Pa], >= 0 (read-only).
    lam_i : ndarray
        Retardation times [s], > 0, increasing (read-only).
    inv_eta : float
        Coefficient of the linear fluid term [1/(Pa s)] (>= 0).
    t_min, t_max : float
        Window [s] on which ``max_rel_error`` holds. For fitted series this is the requested
        window snapped outward to half decades of t/tau; for exact series the requested one.
    max_rel_error : float
        Maximum of |J_fit/J - 1| measured on a log grid (>= 24 points per decade) over the
        window. For Prony materials (where J itself is defined through the series) it is the
        maximum of |s J_hat(s) * s R_hat(s) - 1| at s = 1/t on that grid.
    terms_per_decade : int
        Terms per decade of the fit (0 for exact representations).
    exact : bool
        True when the series is the closed-form representation of J (rounding errors only).
    model : str
        Name of the material model the series represents.
    rtol : float
        The requested tolerance (NaN when built directly).
    """

    J0: float
    J_i: np.ndarray
    lam_i: np.ndarray
    inv_eta: float
    t_min: float
    t_max: float
    max_rel_error: float
    terms_per_decade: int
    exact: bool
    model: str = ""
    rtol: float = math.nan

    @property
    def n_terms(self) -> int:
        """Number of exponential terms."""
        return int(self.J_i.size)

    @property
    def provenance(self) -> dict:
        """How the series was made (software version, method, settings), JSON-able."""
        from labqc import __version__

        return {
            "software": f"labqc {__version__}",
            "model": self.model,
            "method": "exact" if self.exact else "nnls",
            "terms_per_decade": self.terms_per_decade,
            "n_terms": self.n_terms,
            "rtol": self.rtol,
            "window_s": [self.t_min, self.t_max],
            "max_rel_error": self.max_rel_error,
        }

    def J(self, t):
        """Series creep compliance [1/Pa] at times ``t`` >= 0 [s]."""
        arr, scalar = _time_array(t)
        val = self.J0 + sum_exp(arr, self.J_i, self.lam_i, creep=True) + self.inv_eta * arr
        return float(val) if scalar else val

    def J_integral(self, t):
        """Closed-form integral of the series, int_0^t J_fit(s) ds [s/Pa]."""
        arr, scalar = _time_array(t)
        val = (
            self.J0 * arr
            + sum_creep_integral(arr, self.J_i, self.lam_i)
            + 0.5 * self.inv_eta * arr * arr
        )
        return float(val) if scalar else val

    def to_prony(self) -> tuple[float, np.ndarray, np.ndarray]:
        """Exact relaxation series (E_inf [Pa], E_i [Pa], tau_i [s]) of this creep series."""
        return dirichlet_to_prony(self.J0, self.J_i, self.lam_i, self.inv_eta)

    def __repr__(self) -> str:
        kind = "exact" if self.exact else f"{self.terms_per_decade}/decade"
        return (
            f"DirichletSeries({self.model or '?'}, {self.n_terms} terms ({kind}), "
            f"inv_eta={self.inv_eta:.3g}, window {self.t_min:.3g}..{self.t_max:.3g} s, "
            f"max_rel_error={self.max_rel_error:.2g})"
        )


# ---------------------------------------------------------------------------------------------
# generic NNLS fit (uncached)
# ---------------------------------------------------------------------------------------------
class DimensionlessFit(NamedTuple):
    J0: float
    J_i: np.ndarray
    lam_i: np.ndarray
    inv_eta: float
    max_rel_error: float
    terms_per_decade: int


def _check_grid(lo: float, hi: float, m: int) -> np.ndarray:
    dec = math.log10(hi / lo)
    n = max(int(math.ceil(dec * max(24, 16 * m))), 2) + 1
    return np.logspace(math.log10(lo), math.log10(hi), n)


def _fit_once(Jfun, J0: float, lo: float, hi: float, m: int, fluid: bool, lam_top: float,
              lam_extra: tuple[float, ...] = ()):
    dec = math.log10(hi / lo)
    top = max(hi * 10.0, lam_top)
    n_lam = int(round(math.log10(top / (lo / 10.0)) * m)) + 1
    lam = np.concatenate(([lo * 1e-3], (lo / 10.0) * 10.0 ** (np.arange(n_lam) / m)))
    if lam_extra:  # within 3 decades of the basis (beyond, a column is ~0 or ~1 on the window)
        ex = np.asarray(lam_extra, dtype=float)
        ex = ex[(ex >= lo * 1e-6) & (ex <= top * 1e3)]
        lam = np.unique(np.concatenate((lam, ex)))
    n_rows = max(int(math.ceil(dec * max(3 * m, 6))), 4) + 1
    tr = np.logspace(math.log10(lo), math.log10(hi), n_rows)
    Jr = Jfun(tr)
    A = -np.expm1(-tr[:, None] / lam[None, :]) / Jr[:, None]
    if fluid:
        A = np.column_stack([A, (tr / hi) / Jr])
    b = 1.0 - J0 / Jr
    coef, _ = nnls(A, b, maxiter=20 * A.shape[1])
    J_i = coef[: lam.size]
    inv_eta = float(coef[lam.size] / hi) if fluid else 0.0
    keep = J_i > 0.0
    J_i, lam = J_i[keep], lam[keep]
    err = _max_rel_error(Jfun, J0, J_i, lam, inv_eta, lo, hi, m)
    return J_i, lam, inv_eta, err


def _max_rel_error(Jfun, J0, J_i, lam, inv_eta, lo, hi, m) -> float:
    """max |J_fit/J - 1| on [lo, hi]: a log grid, then a finer look around its largest peaks.

    The error oscillates with the spacing of the retardation times; a grid alone can miss the
    top of a peak by several per cent, so the five largest local maxima are re-sampled on 32
    points between their neighbours.
    """

    def rel(t):
        return np.abs((J0 + sum_exp(t, J_i, lam, creep=True) + inv_eta * t) / Jfun(t) - 1.0)

    tc = _check_grid(lo, hi, m)
    e = rel(tc)
    best = float(np.max(e))
    inner = np.flatnonzero((e[1:-1] >= e[:-2]) & (e[1:-1] >= e[2:])) + 1
    if inner.size:
        top = inner[np.argsort(e[inner])[-5:]]
        fine = np.concatenate([np.geomspace(tc[k - 1], tc[k + 1], 33) for k in top])
        best = max(best, float(np.max(rel(fine))))
    return best


def fit_dirichlet(
    Jfun, J0: float, lo: float, hi: float, rtol: float, *, fluid: bool, lam_top: float = 0.0,
    lam_extra: tuple[float, ...] = (),
):
    """Fit ``J0 + sum J_i (1 - exp(-x/lam_i)) [+ inv_eta x]`` to ``Jfun`` on [lo, hi].

    Parameters
    ----------
    Jfun : callable
        Vectorised creep compliance (any consistent units).
    J0 : float
        Fixed instantaneous value J(0+).
    lo, hi : float
        Window (0 < lo < hi), same time unit as ``Jfun``.
    rtol : float
        Target maximum relative error.
    fluid : bool
        Add a non-negative linear term.
    lam_top : float
        Smallest allowed value of the largest retardation time (default: only 10 hi). A model
        whose creep spectrum sits at its own time scale (SRKV, LOG: around x = 1) needs
        retardation times there even when the window lies far below it, otherwise the
        curvature of J on the window cannot be represented below ~1e-6.
    lam_extra : tuple of float
        Retardation times (same unit) always in the basis besides the log-spaced ones: a
        narrow creep spectrum (FZ near q = 1 concentrates its creep around one time) needs
        times at its peak, which a log grid with up to 8 per decade misses by ~1e-4.

    Returns
    -------
    DimensionlessFit
        The first fit over ``TERMS_PER_DECADE`` meeting ``rtol``.

    Raises
    ------
    LabqcError
        If even 8 terms per decade do not reach ``rtol``.
    """
    best = math.inf
    for m in TERMS_PER_DECADE:
        J_i, lam, inv_eta, err = _fit_once(Jfun, J0, lo, hi, m, fluid, lam_top, lam_extra)
        best = min(best, err)
        if err <= rtol:
            return DimensionlessFit(
                float(J0), _readonly(J_i), _readonly(lam), inv_eta, err, m
            )
    raise LabqcError(
        f"Dirichlet fit cannot reach rtol={rtol:g} on [{lo:g}, {hi:g}] with up to "
        f"{TERMS_PER_DECADE[-1]} terms per decade (best max relative error {best:.2g}); "
        "allowed rtol is >= ~1e-10 for these models"
    )


def _fitted_model(name: str) -> ModelInfo:
    """The registry declaration of ``name``, which must declare a dimensionless J to fit."""
    info = model_info(name)
    if info.dimless_J is None or info.dimless_J0 is None:
        raise LabqcError(f"model {info.key} declares no dimensionless creep compliance to fit "
                         "(dimless_J, dimless_J0); its Dirichlet series must be exact")
    return info


def shape_values(mat: Material) -> tuple[float, ...]:
    """The shape parameter of ``mat`` followed by its fixed parameters (``(alpha, q)`` for FZ).

    The dimensionless creep compliance of a model depends on these values only.
    """
    fixed = model_info(mat.name).fixed
    return (float(mat.shape), *(float(getattr(mat, f)) for f in fixed))


def _as_shape_values(shape) -> tuple[float, ...]:
    if isinstance(shape, tuple):
        return tuple(float(v) for v in shape)
    return (float(shape),)


@lru_cache(maxsize=1024)
def _fit_cached(name: str, shape: tuple[float, ...], k_lo: int, k_hi: int,
                rtol: float) -> DimensionlessFit:
    """Dimensionless fit on [10**(k_lo/2), 10**(k_hi/2)] (x = t/tau, J scaled by E_ref)."""
    info = _fitted_model(name)
    jf = info.dimless_J
    lo, hi = 10.0 ** (k_lo / 2.0), 10.0 ** (k_hi / 2.0)
    extra = () if info.dimless_lam is None else tuple(float(v) for v in info.dimless_lam(shape))
    return fit_dirichlet(
        lambda x: jf(x, shape), float(info.dimless_J0(shape)), lo, hi, rtol, fluid=info.fluid,
        lam_top=info.lam_top, lam_extra=extra,
    )


def snap_window(x_lo: float, x_hi: float) -> tuple[int, int]:
    """Half-decade exponents (k_lo, k_hi) with 10**(k_lo/2) <= x_lo < x_hi <= 10**(k_hi/2)."""
    k_lo = math.floor(2.0 * math.log10(x_lo) + 1e-9)
    k_hi = math.ceil(2.0 * math.log10(x_hi) - 1e-9)
    if 10.0 ** (k_lo / 2.0) > x_lo:
        k_lo -= 1
    if 10.0 ** (k_hi / 2.0) < x_hi:
        k_hi += 1
    return k_lo, max(k_hi, k_lo + 1)


def clear_cache() -> None:
    """Empty the caches of dimensionless fits (for benchmarks)."""
    _fit_cached.cache_clear()
    _relaxation_cached.cache_clear()
    _exact_cached.cache_clear()


# ---------------------------------------------------------------------------------------------
# entry point used by Material.dirichlet
# ---------------------------------------------------------------------------------------------
def _validate_window(t_min, t_max, rtol) -> tuple[float, float, float]:
    try:
        a, b, r = float(t_min), float(t_max), float(rtol)
    except (TypeError, ValueError):
        raise LabqcError("t_min, t_max [s] and rtol must be real numbers") from None
    if not (math.isfinite(a) and math.isfinite(b) and 0.0 < a < b):
        raise LabqcError(f"window must satisfy 0 < t_min < t_max < inf [s], got {a:g}, {b:g}")
    if not (math.isfinite(r) and 0.0 < r < 0.5):
        raise LabqcError(f"rtol must be in (0, 0.5), got {r:g}")
    if math.log10(b / a) > MAX_DECADES:
        raise LabqcError(
            f"window spans {math.log10(b / a):.1f} decades; at most {MAX_DECADES:g} allowed"
        )
    return a, b, r


@lru_cache(maxsize=256)
def _exact_cached(mat: Material, t_min: float, t_max: float, rtol: float) -> DirichletSeries:
    J0, J_i, lam_i, inv_eta = mat._exact_dirichlet()
    J_i, lam_i = _readonly(J_i), _readonly(lam_i)
    series = DirichletSeries(
        float(J0), J_i, lam_i, float(inv_eta), t_min, t_max, 0.0, 0, True, mat.name
    )
    grid = np.logspace(math.log10(t_min), math.log10(t_max),
                       max(int(math.ceil(math.log10(t_max / t_min) * 24)), 2) + 1)
    err = float(mat._exact_series_error(series, grid))
    return DirichletSeries(
        float(J0), J_i, lam_i, float(inv_eta), t_min, t_max, err, 0, True, mat.name, rtol
    )


def material_dirichlet(mat: Material, t_min, t_max, rtol) -> DirichletSeries:
    """Dirichlet series of ``mat`` on [t_min, t_max] [s] with max relative error <= rtol."""
    a, b, r = _validate_window(t_min, t_max, rtol)
    if mat._exact_dirichlet() is not None:
        return _exact_cached(mat, a, b, r)
    tau = mat.tau
    k_lo, k_hi = snap_window(a / tau, b / tau)
    fit = _fit_cached(mat.name, shape_values(mat), k_lo, k_hi, r)
    E = mat.E_ref
    return DirichletSeries(
        fit.J0 / E,
        _readonly(fit.J_i / E),
        _readonly(fit.lam_i * tau),
        fit.inv_eta / (E * tau),
        tau * 10.0 ** (k_lo / 2.0),
        tau * 10.0 ** (k_hi / 2.0),
        fit.max_rel_error,
        fit.terms_per_decade,
        False,
        mat.name,
        r,
    )


# ---------------------------------------------------------------------------------------------
# relaxation modulus of the fitted models by fit + exact interconversion
# ---------------------------------------------------------------------------------------------
R_FIT_RTOL = (1e-9, 1e-8, 1e-7, 1e-6)
R_DECADES_BELOW = 3.0
R_MAX_DECADES = 24.0


@lru_cache(maxsize=256)
def _relaxation_cached(name: str, shape: tuple[float, ...], k_lo: int, k_hi: int):
    err = None
    for rt in R_FIT_RTOL:
        try:
            fit = _fit_cached(name, shape, k_lo, k_hi, rt)
            break
        except LabqcError as exc:  # pragma: no cover - fall back to a looser fit
            err = exc
    else:  # pragma: no cover
        raise err
    E_inf, E_i, tau_i = dirichlet_to_prony(fit.J0, fit.J_i, fit.lam_i, fit.inv_eta)
    return float(E_inf), _readonly(E_i), _readonly(tau_i), fit.max_rel_error


def relaxation_from_fit(name: str, shape, x: np.ndarray) -> np.ndarray:
    """Dimensionless relaxation modulus R(tau x)/E_ref of a fitted model at x >= 0.

    ``shape`` is the shape value, or the tuple of shape values (shape parameter, then the
    fixed parameters; see :func:`shape_values`).

    J is fitted (rtol 1e-9, or the tightest of 1e-8..1e-6 reachable) on a window from three
    decades below the smallest positive x (at most 24 decades below the largest) up to the
    largest x, and converted exactly. R(t) depends on J over [0, t] only, and fit errors at
    times far below t affect R(t) in proportion to their duration, so the window suffices.
    """
    shape = _as_shape_values(shape)
    pos = x[x > 0.0]
    if pos.size == 0:
        return np.full(x.shape, 1.0 / float(_fitted_model(name).dimless_J0(shape)))
    x_hi = float(pos.max())
    x_lo = max(float(pos.min()) * 10.0**-R_DECADES_BELOW, x_hi * 10.0**-R_MAX_DECADES)
    if x_lo >= x_hi:
        x_lo = x_hi / 10.0
    k_lo, k_hi = snap_window(x_lo, x_hi)
    E_inf, E_i, tau_i, _ = _relaxation_cached(name, shape, k_lo, k_hi)
    return E_inf + sum_exp(x, E_i, tau_i, creep=False)
