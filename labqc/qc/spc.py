"""Statistical process control: summary statistics, X̄–R and X–mR control charts, Cp and Cpk.

The control-chart constants are computed from their definitions for normal data (not copied
from a table), so every subgroup size works and the formulas stay consistent:

* ``d2(n) = E[R]/σ = ∫₀^∞ (1 − P(R ≤ r)) dr`` with
  ``P(R ≤ r) = n ∫ φ(x) (Φ(x + r) − Φ(x))^(n−1) dx`` (range of n standard normal values);
* ``d3(n) = sd(R)/σ``, from ``E[R²] = ∫₀^∞ 2r (1 − P(R ≤ r)) dr``;
* ``c4(n) = E[s]/σ = √(2/(n−1)) Γ(n/2)/Γ((n−1)/2)``;
* ``A2 = 3/(d2 √n)``, ``D3 = max(0, 1 − 3 d3/d2)``, ``D4 = 1 + 3 d3/d2``.

They reproduce the published table (REFERENCES.md, n = 2..6) to its last digit (tested).

Charts (``X̿ ± A2·R̄``, ``D3·R̄ … D4·R̄``; σ̂ = R̄/d2; individuals: σ̂ = MR̄/d2(2),
``X̄ ± 3σ̂``, ``MR ≤ D4(2)·MR̄``) and capability (``Cp = (USL − LSL)/(6σ̂)``,
``Cpk = min(USL − μ, μ − LSL)/(3σ̂)``) follow REFERENCES.md (SPC). A chart may be drawn
against *frozen* limits (``center``, ``sigma`` of a Phase I baseline) instead of its own.

Run rules (:func:`rule_flags`, Western Electric / Nelson), on z = (X̄_i − X̿)/(σ̂/√n_i):

* ``WE1`` one point beyond 3σ;
* ``WE2`` 2 of 3 successive points beyond 2σ on the same side;
* ``WE3`` 4 of 5 successive points beyond 1σ on the same side;
* ``WE4`` 8 successive points on the same side of the centre line;
* ``TREND`` 6 successive points steadily increasing or decreasing (Nelson rule 3).

A point is flagged with a rule when it completes the pattern and is itself one of the
points beyond the rule's zone (WE2, WE3), or ends the run (WE4, TREND).

Confidence intervals of the capability indices (:func:`capability`, confidence 1 − α):
``Cp·√(χ²_{α/2,ν}/ν) … Cp·√(χ²_{1−α/2,ν}/ν)`` (exact for a σ̂ with ν degrees of freedom)
and Bissell's approximation ``Cpk ± z_{1−α/2}·√(1/(9N) + Cpk²/(2ν))`` (N observations).
For σ̂ = mean(R_i/d2) or MR̄/d2(2), ν is the effective number of degrees of freedom that
gives σ̂ its coefficient of variation (``1/(2ν) = CV²(σ̂)``, Patnaik): from d3/d2 of every
subgroup, and for moving ranges from the covariance of neighbouring |x_{i+1} − x_i|
(correlation −1/2 of the differences: closed form, :func:`sigma_dof`). Below
:data:`MIN_CAPABILITY_OBSERVATIONS` observations no index is given (the reason says so).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from labqc.errors import LabqcError

__all__ = [
    "Stats",
    "describe",
    "spc_constants",
    "ControlChart",
    "xbar_r_chart",
    "x_mr_chart",
    "control_chart",
    "capability",
    "sigma_from_ranges",
    "sigma_from_std",
    "sigma_dof",
    "rule_flags",
    "RULES",
    "MIN_CAPABILITY_OBSERVATIONS",
]

#: Run rules flagged per point (:func:`rule_flags`): id -> what it means.
RULES = {
    "WE1": "1 point beyond 3 sigma",
    "WE2": "2 of 3 points beyond 2 sigma, same side",
    "WE3": "4 of 5 points beyond 1 sigma, same side",
    "WE4": "8 points in a row on one side of the centre line",
    "TREND": "6 points in a row steadily increasing or decreasing",
}
#: Fewest observations (specimen values) for which Cp/Cpk are given.
MIN_CAPABILITY_OBSERVATIONS = 30


@dataclass(frozen=True)
class Stats:
    """Summary of a sample: ``n``, ``mean``, ``s`` (sample standard deviation, n − 1),
    ``range`` (max − min), ``min``, ``max``; NaN where undefined (s needs n ≥ 2)."""

    n: int
    mean: float
    s: float
    range: float
    min: float
    max: float

    def as_dict(self) -> dict[str, Any]:
        return {"n": self.n, "mean": self.mean, "s": self.s, "range": self.range,
                "min": self.min, "max": self.max}


def describe(values) -> Stats:
    """Mean, sample standard deviation, range, min and max of the finite values."""
    x = np.asarray([v for v in np.asarray(values, float).ravel() if math.isfinite(v)], float)
    n = int(x.size)
    if n == 0:
        nan = math.nan
        return Stats(0, nan, nan, nan, nan, nan)
    s = float(np.std(x, ddof=1)) if n >= 2 else math.nan
    return Stats(n, float(np.mean(x)), s, float(np.ptp(x)), float(np.min(x)), float(np.max(x)))


# --------------------------------------------------------------------------- constants

_GH_X, _GH_W = np.polynomial.hermite_e.hermegauss(120)  # weight exp(-x²/2), Σw = √(2π)
_GH_W = _GH_W / math.sqrt(2.0 * math.pi)


def _cdf_range(r: float, n: int) -> float:
    """P(R ≤ r) for the range of n independent standard normal values."""
    from scipy.special import ndtr

    d = ndtr(_GH_X + r) - ndtr(_GH_X)
    return float(n * np.sum(_GH_W * d ** (n - 1)))


@functools.lru_cache(maxsize=64)
def spc_constants(n: int) -> dict[str, float]:
    """Control-chart constants for subgroups of ``n`` normal values (see module docstring).

    Returns
    -------
    dict
        ``d2``, ``d3``, ``c4``, ``A2``, ``D3``, ``D4`` (dimensionless).

    Raises
    ------
    LabqcError
        ``n`` is not an integer in 2..100.
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or not 2 <= int(n) <= 100:
        raise LabqcError(f"subgroup size n must be an integer 2..100, got {n!r}")
    n = int(n)
    from scipy.integrate import quad
    from scipy.special import gammaln

    tail = lambda r: 1.0 - _cdf_range(r, n)  # noqa: E731
    # P(R > 20) < n·P(|X| > 10) < 1e-20: the integrals end there
    d2 = quad(tail, 0.0, 20.0, epsabs=1e-13, epsrel=1e-12, limit=200)[0]
    er2 = quad(lambda r: 2.0 * r * tail(r), 0.0, 20.0, epsabs=1e-13, epsrel=1e-12,
               limit=200)[0]
    d3 = math.sqrt(max(er2 - d2 * d2, 0.0))
    c4 = math.sqrt(2.0 / (n - 1)) * math.exp(gammaln(n / 2.0) - gammaln((n - 1) / 2.0))
    return {"d2": d2, "d3": d3, "c4": c4, "A2": 3.0 / (d2 * math.sqrt(n)),
            "D3": max(0.0, 1.0 - 3.0 * d3 / d2), "D4": 1.0 + 3.0 * d3 / d2}


def sigma_from_ranges(ranges, n) -> float:
    """Within-subgroup σ̂ = mean(R_i / d2(n_i)) (R̄/d2 for equal sizes)."""
    r = np.asarray(ranges, float)
    ns = np.broadcast_to(np.asarray(n), r.shape)
    return float(np.mean([ri / spc_constants(int(ni))["d2"] for ri, ni in zip(r, ns,
                                                                               strict=True)]))


def sigma_from_std(stds, n) -> float:
    """Within-subgroup σ̂ = mean(s_i / c4(n_i)) (s̄/c4 for equal sizes)."""
    s = np.asarray(stds, float)
    ns = np.broadcast_to(np.asarray(n), s.shape)
    return float(np.mean([si / spc_constants(int(ni))["c4"] for si, ni in zip(s, ns,
                                                                               strict=True)]))


# --------------------------------------------------------------------------- charts


@dataclass(frozen=True, eq=False)
class ControlChart:
    """A control chart of one quantity over subgroups (lots).

    Attributes
    ----------
    kind : {"xbar-r", "x-mr"}
        X̄–R chart of subgroup means and ranges, or individuals and moving ranges.
    labels : tuple of str
        Subgroup (lot) labels, in time order.
    n : ndarray of int
        Subgroup sizes.
    points : ndarray
        Subgroup means X̄_i (individual values for x-mr).
    center : float
        X̿ (the n-weighted grand mean) or X̄; a frozen baseline's centre if ``frozen``.
    ucl, lcl : ndarray
        Control limits of each point (constant for equal subgroup sizes); NaN: no limits.
    spread : ndarray
        Ranges R_i (NaN for subgroups of one) or moving ranges MR_i (MR_0 = NaN).
    spread_center : float
        R̄ for equal sizes (d2(n)·σ̂ per point otherwise: see ``spread_cl``) or MR̄.
    spread_cl, spread_ucl, spread_lcl : ndarray
        Centre line and limits of the spread chart, per point.
    sigma : float
        Within-subgroup σ̂ (R̄/d2 or MR̄/d2(2)); NaN if it cannot be estimated.
    out_of_control : tuple of int
        Indices of subgroups beyond a limit of either chart.
    flags : tuple of tuple of str
        Per point, the run rules it breaks (:data:`RULES` ids; ``"R"``: the range or moving
        range beyond its limit); empty tuples where none.
    frozen : bool
        The limits come from a frozen baseline (``center`` and ``sigma`` given), not from
        the chart's own points.
    dof : float
        Effective degrees of freedom of σ̂ (:func:`sigma_dof`; NaN if unknown).
    """

    kind: str
    labels: tuple[str, ...]
    n: np.ndarray
    points: np.ndarray
    center: float
    ucl: np.ndarray
    lcl: np.ndarray
    spread: np.ndarray
    spread_center: float
    spread_cl: np.ndarray
    spread_ucl: np.ndarray
    spread_lcl: np.ndarray
    sigma: float
    out_of_control: tuple[int, ...]
    flags: tuple[tuple[str, ...], ...] = ()
    frozen: bool = False
    dof: float = math.nan

    @property
    def has_limits(self) -> bool:
        """Are there control limits (a finite σ̂)?"""
        return bool(math.isfinite(self.sigma)) and bool(np.any(np.isfinite(self.ucl)))

    def as_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "labels": list(self.labels), "n": self.n.tolist(),
                "points": self.points.tolist(), "center": self.center,
                "ucl": self.ucl.tolist(), "lcl": self.lcl.tolist(),
                "spread": self.spread.tolist(), "spread_center": self.spread_center,
                "spread_ucl": self.spread_ucl.tolist(), "spread_lcl": self.spread_lcl.tolist(),
                "sigma": self.sigma, "out_of_control": list(self.out_of_control),
                "flags": [list(f) for f in self.flags], "frozen": self.frozen,
                "dof": self.dof}

    def without_limits(self) -> ControlChart:
        """The same points with no control limits, no σ̂ and no flags (too little data)."""
        nan = np.full(self.points.size, math.nan)
        return replace(self, ucl=nan, lcl=nan, spread_center=math.nan, spread_cl=nan,
                       spread_ucl=nan, spread_lcl=nan, sigma=math.nan, out_of_control=(),
                       flags=tuple(() for _ in self.labels), frozen=False, dof=math.nan)


def _beyond(x, lo, hi) -> np.ndarray:
    x = np.asarray(x, float)
    with np.errstate(invalid="ignore"):
        return np.isfinite(x) & ((x > hi * (1 + 1e-12) + 1e-300) | (x < lo - 1e-12 * abs(lo)))


def rule_flags(points, center: float, sigma_points) -> tuple[tuple[str, ...], ...]:
    """Western Electric rules 1-4 and the trend rule, per point (module docstring).

    Parameters
    ----------
    points : array_like
        Plotted values in time order (NaN: a missing point, which breaks every run).
    center : float
        Centre line.
    sigma_points : array_like or float
        Standard deviation of each plotted value (σ̂/√n_i for subgroup means).

    Returns
    -------
    tuple of tuple of str
        For every point the ids (:data:`RULES`) of the rules it completes; all empty if
        ``center`` or ``sigma_points`` is not finite and positive.
    """
    x = np.asarray(points, float).ravel()
    sp = np.broadcast_to(np.asarray(sigma_points, float), x.shape)
    out: list[list[str]] = [[] for _ in range(x.size)]
    if not math.isfinite(center) or not np.all(np.isfinite(sp) & (sp > 0)):
        return tuple(() for _ in out)
    with np.errstate(invalid="ignore"):
        z = (x - center) / sp
    ok = np.isfinite(z)
    for i in range(x.size):
        if not ok[i]:
            continue
        if abs(z[i]) > 3.0:
            out[i].append("WE1")
        for rule, m, k, lim in (("WE2", 3, 2, 2.0), ("WE3", 5, 4, 1.0)):
            if i + 1 < m:
                continue
            w = z[i + 1 - m:i + 1]
            for side in (1.0, -1.0):
                beyond = np.isfinite(w) & (side * w > lim)
                if side * z[i] > lim and int(beyond.sum()) >= k:
                    out[i].append(rule)
                    break
        if i >= 7:
            w = z[i - 7:i + 1]
            if np.all(np.isfinite(w)) and (np.all(w > 0) or np.all(w < 0)):
                out[i].append("WE4")
        if i >= 5:
            w = x[i - 5:i + 1]
            if np.all(np.isfinite(w)):
                d = np.diff(w)
                if np.all(d > 0) or np.all(d < 0):
                    out[i].append("TREND")
    return tuple(tuple(f) for f in out)


def _with_range_flags(flags, bad_spread) -> tuple[tuple[str, ...], ...]:
    return tuple(tuple(f) + (("R",) if b else ()) for f, b in zip(flags, bad_spread,
                                                                   strict=True))


def sigma_dof(kind: str, n) -> float:
    """Effective degrees of freedom ν of σ̂ (``1/(2ν) = CV²(σ̂)``).

    Parameters
    ----------
    kind : {"xbar-r", "x-mr"}
    n : array_like of int
        X̄–R: the sizes of the subgroups that give a range (σ̂ = mean(R_i/d2(n_i)),
        CV² = Σ(d3_i/d2_i)²/k²); X–mR: the number of individual values m (σ̂ = MR̄/d2(2) of
        k = m − 1 moving ranges, Var(MR̄) = [k·Var|D| + 2(k − 1)·Cov(|D_i|, |D_i+1|)]/k²
        with D ~ N(0, 2σ²), corr(D_i, D_i+1) = −1/2).

    Returns
    -------
    float
        ν; NaN where σ̂ cannot be estimated.
    """
    if kind == "x-mr":
        m = int(np.asarray(n).ravel()[0]) if np.ndim(n) else int(n)
        k = m - 1
        if k < 1:
            return math.nan
        # in units of sigma^2: Var|D| = 2(1 - 2/pi), E|D_i||D_i+1| = (4/pi)(sqrt(1 - r^2)
        # + r asin r) at r = -1/2, E|D| = 2/sqrt(pi)
        r = -0.5
        var_d = 2.0 * (1.0 - 2.0 / math.pi)
        cov = 4.0 / math.pi * (math.sqrt(1.0 - r * r) + r * math.asin(r)) - 4.0 / math.pi
        var_mr = (k * var_d + 2.0 * (k - 1) * cov) / k ** 2
        cv2 = var_mr / (4.0 / math.pi)
        return 1.0 / (2.0 * cv2)
    if kind != "xbar-r":
        raise LabqcError(f"chart kind must be 'xbar-r' or 'x-mr', got {kind!r}")
    ns = [int(v) for v in np.asarray(n).ravel() if int(v) >= 2]
    if not ns:
        return math.nan
    cv2 = sum((spc_constants(v)["d3"] / spc_constants(v)["d2"]) ** 2 for v in ns) / len(ns) ** 2
    return 1.0 / (2.0 * cv2)


def _clean_groups(subgroups):
    return [np.asarray([v for v in np.asarray(g, float).ravel() if math.isfinite(v)])
            for g in subgroups]


def xbar_r_chart(subgroups, labels=None, *, center: float | None = None,
                 sigma: float | None = None) -> ControlChart:
    """X̄–R chart of subgroups (e.g. the specimen values of each lot).

    Subgroups of one value get no range and are left out of σ̂; every other subgroup
    contributes R_i/d2(n_i). Limits per point: X̿ ± 3σ̂/√n_i (= X̿ ± A2·R̄ for equal sizes),
    range chart d2(n_i)σ̂ between D3(n_i)·d2σ̂ and D4(n_i)·d2σ̂ (= D3·R̄ … D4·R̄).

    Parameters
    ----------
    subgroups : sequence of array_like
    labels : sequence of str, optional
    center, sigma : float, optional
        Frozen centre line and within σ̂ (a Phase I baseline), in the values' unit: the
        limits come from them instead of the subgroups (both or neither).

    Raises
    ------
    LabqcError
        No subgroup, an empty subgroup, or (without a frozen σ̂) no subgroup of two or more
        values; only one of ``center`` and ``sigma``.
    """
    groups = _clean_groups(subgroups)
    if not groups:
        raise LabqcError("a control chart needs at least one subgroup")
    if any(g.size == 0 for g in groups):
        raise LabqcError("a control chart subgroup has no finite value")
    if (center is None) != (sigma is None):
        raise LabqcError("frozen limits need both center and sigma")
    frozen = sigma is not None
    n = np.array([g.size for g in groups], int)
    if not frozen and not np.any(n >= 2):
        raise LabqcError("an X̄–R chart needs a subgroup of at least 2 values; use x_mr_chart")
    labels = tuple(str(s) for s in (labels or range(1, len(groups) + 1)))
    means = np.array([g.mean() for g in groups])
    ranges = np.array([np.ptp(g) if g.size >= 2 else math.nan for g in groups])
    ok = n >= 2
    if frozen:
        sigma, center = float(sigma), float(center)
        dof = math.nan
    else:
        sigma = sigma_from_ranges(ranges[ok], n[ok])
        center = float(np.sum(n * means) / np.sum(n))
        dof = sigma_dof("xbar-r", n[ok])
    half = 3.0 * sigma / np.sqrt(n)
    ucl, lcl = center + half, center - half
    d2 = np.array([spc_constants(int(k))["d2"] if k >= 2 else math.nan for k in n])
    d3 = np.array([spc_constants(int(k))["D3"] if k >= 2 else math.nan for k in n])
    d4 = np.array([spc_constants(int(k))["D4"] if k >= 2 else math.nan for k in n])
    r_cl = d2 * sigma
    r_ucl, r_lcl = d4 * r_cl, d3 * r_cl
    bad_r = _beyond(ranges, r_lcl, r_ucl)
    bad = _beyond(means, lcl, ucl) | bad_r
    if np.any(ok) and len(set(n[ok].tolist())) == 1:
        r_bar = float(d2[ok][0] * sigma) if frozen else float(np.mean(ranges[ok]))
    else:
        r_bar = float(np.nanmean(r_cl)) if np.any(ok) else math.nan
    flags = _with_range_flags(rule_flags(means, center, sigma / np.sqrt(n)), bad_r)
    return ControlChart(kind="xbar-r", labels=labels, n=n, points=means, center=center,
                        ucl=ucl, lcl=lcl, spread=ranges, spread_center=r_bar, spread_cl=r_cl,
                        spread_ucl=r_ucl, spread_lcl=r_lcl, sigma=sigma,
                        out_of_control=tuple(int(i) for i in np.flatnonzero(bad)),
                        flags=flags, frozen=frozen, dof=dof)


def x_mr_chart(values, labels=None, *, center: float | None = None,
               sigma: float | None = None) -> ControlChart:
    """Individuals and moving-range chart: σ̂ = MR̄/d2(2), limits X̄ ± 3σ̂, MR ≤ D4(2)·MR̄.

    With a single value the chart has a centre line only (σ̂ = NaN, no limits). With a
    frozen ``center`` and ``sigma`` (a baseline) the limits are X̄₀ ± 3σ₀ and
    MR ≤ D4(2)·d2(2)·σ₀.

    Raises
    ------
    LabqcError
        No finite value; only one of ``center`` and ``sigma``.
    """
    x = np.asarray(values, float).ravel()
    if x.size == 0 or not np.all(np.isfinite(x)):
        raise LabqcError("an X–mR chart needs one or more finite values")
    if (center is None) != (sigma is None):
        raise LabqcError("frozen limits need both center and sigma")
    frozen = sigma is not None
    labels = tuple(str(s) for s in (labels or range(1, x.size + 1)))
    mr = np.concatenate(([math.nan], np.abs(np.diff(x))))
    c = spc_constants(2)
    if frozen:
        center, sigma = float(center), float(sigma)
        mr_bar = c["d2"] * sigma
        dof = math.nan
    else:
        center = float(np.mean(x))
        if x.size >= 2:
            mr_bar = float(np.mean(mr[1:]))
            sigma = mr_bar / c["d2"]
        else:
            mr_bar = sigma = math.nan
        dof = sigma_dof("x-mr", x.size)
    ones = np.ones(x.size)
    ucl, lcl = (center + 3 * sigma) * ones, (center - 3 * sigma) * ones
    mr_ucl, mr_lcl = c["D4"] * mr_bar * ones, c["D3"] * mr_bar * ones
    if math.isfinite(sigma):
        bad_r = _beyond(mr, mr_lcl, mr_ucl)
        bad = _beyond(x, lcl, ucl) | bad_r
    else:
        bad_r = bad = np.zeros(x.size, bool)
    flags = _with_range_flags(rule_flags(x, center, sigma), bad_r)
    return ControlChart(kind="x-mr", labels=labels, n=np.ones(x.size, int), points=x,
                        center=center, ucl=ucl, lcl=lcl, spread=mr, spread_center=mr_bar,
                        spread_cl=mr_bar * ones, spread_ucl=mr_ucl, spread_lcl=mr_lcl,
                        sigma=sigma, out_of_control=tuple(int(i) for i in np.flatnonzero(bad)),
                        flags=flags, frozen=frozen, dof=dof)


def control_chart(subgroups, labels=None, *, center: float | None = None,
                  sigma: float | None = None, kind: str | None = None) -> ControlChart:
    """X̄–R if any subgroup has two or more values (or ``kind="xbar-r"``), else X–mR of the
    single values; ``center``/``sigma``: frozen limits (see :func:`xbar_r_chart`)."""
    groups = _clean_groups(subgroups)
    if kind not in (None, "xbar-r", "x-mr"):
        raise LabqcError(f"chart kind must be 'xbar-r' or 'x-mr', got {kind!r}")
    multi = any(g.size >= 2 for g in groups)
    if kind == "xbar-r" or (kind is None and multi) or (kind == "x-mr" and multi):
        return xbar_r_chart(groups, labels, center=center, sigma=sigma)
    return x_mr_chart([float(g[0]) if g.size else math.nan for g in groups], labels,
                      center=center, sigma=sigma)


def capability(mean: float, sigma: float, lsl: float | None = None,
               usl: float | None = None, *, n_obs: int | None = None,
               dof: float | None = None, confidence: float = 0.95,
               min_obs: int = MIN_CAPABILITY_OBSERVATIONS) -> dict[str, Any]:
    """Process capability from the process mean and the within σ̂, with confidence intervals.

    Parameters
    ----------
    mean, sigma : float
        Process mean μ̂ and within σ̂ (same unit as the limits).
    lsl, usl : float, optional
        Specification limits.
    n_obs : int, optional
        Observations behind μ̂ and σ̂ (N). Given: below ``min_obs`` no index is computed and
        ``reason`` says so; with ``dof`` the intervals are computed (module docstring).
    dof : float, optional
        Effective degrees of freedom ν of σ̂ (:func:`sigma_dof`).
    confidence : float
        Two-sided confidence level of the intervals (0 < confidence < 1).
    min_obs : int
        The minimum-data rule: fewest observations for an index.

    Returns
    -------
    dict
        ``cp`` = (USL − LSL)/(6σ̂) (both limits only), ``cpu`` = (USL − μ)/(3σ̂),
        ``cpl`` = (μ − LSL)/(3σ̂), ``cpk`` = min of the available one-sided indices;
        ``cp_ci``, ``cpk_ci`` = (low, high) or None; ``n_obs``, ``dof``, ``confidence``;
        ``reason``: why an index is missing ("" if none is); ``None`` where a limit is
        missing, σ̂ is not a positive finite number or the data are too few.

    Raises
    ------
    LabqcError
        ``confidence`` not strictly between 0 and 1.
    """
    if not 0.0 < confidence < 1.0:
        raise LabqcError(f"confidence must be between 0 and 1 (exclusive), got {confidence!r}")
    out: dict[str, Any] = {"cp": None, "cpu": None, "cpl": None, "cpk": None, "cp_ci": None,
                           "cpk_ci": None, "n_obs": n_obs, "dof": dof,
                           "confidence": confidence, "reason": ""}
    if lsl is None and usl is None:
        out["reason"] = "the band has no limit"
        return out
    if n_obs is not None and n_obs < min_obs:
        out["reason"] = (f"insufficient data: {n_obs} observation(s); Cp and Cpk need >= "
                         f"{min_obs}")
        return out
    if not (sigma is not None and math.isfinite(sigma) and sigma > 0 and math.isfinite(mean)):
        out["reason"] = "no within-lot sigma"
        return out
    if usl is not None:
        out["cpu"] = (usl - mean) / (3.0 * sigma)
    if lsl is not None:
        out["cpl"] = (mean - lsl) / (3.0 * sigma)
    if usl is not None and lsl is not None:
        out["cp"] = (usl - lsl) / (6.0 * sigma)
    sides = [v for v in (out["cpu"], out["cpl"]) if v is not None]
    out["cpk"] = min(sides) if sides else None
    if n_obs is not None and dof is not None and math.isfinite(dof) and dof > 0:
        from scipy.stats import chi2, norm

        a = 1.0 - confidence
        if out["cp"] is not None:
            out["cp_ci"] = (out["cp"] * math.sqrt(chi2.ppf(a / 2, dof) / dof),
                            out["cp"] * math.sqrt(chi2.ppf(1 - a / 2, dof) / dof))
        k = out["cpk"]
        half = float(norm.ppf(1 - a / 2)) * math.sqrt(1.0 / (9.0 * n_obs) + k * k / (2.0 * dof))
        out["cpk_ci"] = (k - half, k + half)
    return out
