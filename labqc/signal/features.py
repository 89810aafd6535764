"""Model fits and peak features used by the impact kinematics.

* :func:`fit_free_run` — least-squares constant-deceleration motion of the sled on its
  rails (a quadratic in time), with covariance; before contact it gives V and the
  rail-friction deceleration, after rebound the rebound velocity.
* :func:`fit_departure` — where the trace leaves a free run: the free-run quadratic plus a
  power-law deviation ``c·(t − t0)₊^p`` (contact onset, forward) or ``c·(t1 − t)₊^p``
  (separation, backward), fitted jointly by variable projection.
* :func:`peak_parabola` — sub-sample peak of sampled values (vertex of the parabola
  through the three samples around the largest one).
* :func:`hic` — head injury criterion of a deceleration history (ASTM F355).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from labqc.errors import LabqcError

__all__ = ["FreeRunFit", "DepartureFit", "fit_free_run", "fit_departure", "peak_parabola",
           "hic", "STANDARD_GRAVITY"]

#: Standard acceleration of gravity [m/s²] (ISO 80000-3), for peak deceleration in g.
STANDARD_GRAVITY = 9.80665


@dataclass(frozen=True)
class FreeRunFit:
    """Constant-acceleration motion ``x(t) = b0 + b1·τ + b2·τ²``, ``τ = t − t_ref``.

    Attributes
    ----------
    coef : tuple of float
        (b0 [m], b1 [m/s], b2 [m/s²]).
    cov : ndarray
        3×3 covariance of ``coef`` (zero row/column for a fixed ``b2``).
    t_ref : float
        Reference time [s].
    sigma : float
        Residual standard deviation [m] (the position noise).
    n : int
        Number of samples fitted.
    t_first, t_last : float
        Time span of the fitted samples [s].
    fixed_curvature : bool
        True when ``b2`` was imposed, not fitted.
    """

    coef: tuple[float, float, float]
    cov: np.ndarray
    t_ref: float
    sigma: float
    n: int
    t_first: float
    t_last: float
    fixed_curvature: bool

    def position(self, t):
        """Position [m] at time(s) ``t`` [s]."""
        tau = np.asarray(t, float) - self.t_ref
        b0, b1, b2 = self.coef
        return b0 + b1 * tau + b2 * tau * tau

    def velocity(self, t):
        """Velocity dx/dt [m/s] at time(s) ``t`` [s]."""
        tau = np.asarray(t, float) - self.t_ref
        return self.coef[1] + 2.0 * self.coef[2] * tau

    def velocity_std(self, t: float) -> float:
        """Standard uncertainty [m/s] of :meth:`velocity` at ``t`` from the fit covariance."""
        g = np.array([0.0, 1.0, 2.0 * (t - self.t_ref)])
        return float(np.sqrt(max(g @ self.cov @ g, 0.0)))

    def position_std(self, t: float) -> float:
        """Standard uncertainty [m] of :meth:`position` at ``t``."""
        tau = t - self.t_ref
        g = np.array([1.0, tau, tau * tau])
        return float(np.sqrt(max(g @ self.cov @ g, 0.0)))

    @property
    def acceleration(self) -> float:
        """d²x/dt² [m/s²] (negative for friction on the approach)."""
        return 2.0 * self.coef[2]

    @property
    def acceleration_std(self) -> float:
        """Standard uncertainty of :attr:`acceleration` [m/s²]."""
        return float(2.0 * np.sqrt(max(self.cov[2, 2], 0.0)))


def fit_free_run(t, x, t_ref: float | None = None,
                 acceleration: float | None = None) -> FreeRunFit:
    """Least-squares constant-acceleration fit of a free run.

    Parameters
    ----------
    t, x : array_like
        Times [s] and positions [m] of valid samples of the free run.
    t_ref : float, optional
        Reference time of the coefficients [s] (default the last time).
    acceleration : float, optional
        Impose d²x/dt² [m/s²] (then only position and velocity are fitted).

    Returns
    -------
    FreeRunFit

    Raises
    ------
    LabqcError
        Fewer samples than parameters plus two.
    """
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    n_par = 2 if acceleration is not None else 3
    if t.size < n_par + 2:
        raise LabqcError(f"free-run fit needs at least {n_par + 2} samples, got {t.size}")
    if t_ref is None:
        t_ref = float(t[-1])
    # scaled time keeps the normal equations well conditioned
    h = float(max(abs(t[0] - t_ref), abs(t[-1] - t_ref), 1e-12))
    s = (t - t_ref) / h
    if acceleration is not None:
        y = x - 0.5 * acceleration * (t - t_ref) ** 2
        A = np.column_stack([np.ones_like(s), s])
    else:
        y = x
        A = np.column_stack([np.ones_like(s), s, s * s])
    c, *_ = np.linalg.lstsq(A, y, rcond=None)
    r = y - A @ c
    dof = t.size - n_par
    sigma = float(np.sqrt(r @ r / dof))
    cov_s = np.linalg.inv(A.T @ A) * sigma ** 2
    scale = np.array([1.0, 1.0 / h, 1.0 / h ** 2])[:n_par]
    cov = np.zeros((3, 3))
    cov[:n_par, :n_par] = cov_s * np.outer(scale, scale)
    coef = c * scale
    b2 = 0.5 * acceleration if acceleration is not None else float(coef[2])
    return FreeRunFit(coef=(float(coef[0]), float(coef[1]), b2), cov=cov, t_ref=float(t_ref),
                      sigma=sigma, n=int(t.size), t_first=float(t[0]), t_last=float(t[-1]),
                      fixed_curvature=acceleration is not None)


@dataclass(frozen=True)
class DepartureFit:
    """Joint fit of a free run and a power-law departure from it.

    Model: ``x(t) = b0 + b1·τ + b2·τ² − c·(σ·(t − t_dep))₊^p`` with ``σ = +1`` for a
    departure after ``t_dep`` (contact onset) and ``σ = −1`` before it (separation, the
    free run being the rebound).

    Attributes
    ----------
    t_dep : float
        Departure time [s] (onset or separation).
    t_dep_std : float
        Its standard uncertainty [s] from the fit (Gauss–Newton covariance).
    p : float
        Fitted exponent of the departure (3.5 for an elastic Hertz contact).
    c : float
        Departure amplitude [m/s^p].
    free : FreeRunFit
        The free-run part (coefficients from the joint fit).
    sigma : float
        Residual standard deviation [m].
    n : int
        Samples fitted.
    """

    t_dep: float
    t_dep_std: float
    p: float
    c: float
    free: FreeRunFit
    sigma: float
    n: int


_P_GRID = np.arange(1.5, 6.01, 0.5)
_P_BOUNDS = (1.2, 7.0)


def _departure_solve(tt, x, t_dep, p, direction, accel, dt, n_terms=2):
    """Linear part of the variable-projection problem for fixed (t_dep, p).

    Deviation ``−(c1·s^p + c2·s^{p+1})``, ``s = σ·(t − t_dep)₊`` in samples; with
    ``n_terms=1`` only the first term.
    """
    s = np.maximum(direction * (tt - t_dep), 0.0)  # samples
    g = s ** p
    cols = [np.ones_like(tt), tt]
    y = x
    if accel is None:
        cols.append(tt * tt)
    else:
        y = x - 0.5 * accel * (tt * dt) ** 2
    n_free = len(cols)
    cols.append(-g)
    if n_terms >= 2:
        cols.append(-g * s)
    if n_terms == 3:
        cols.append(-g * s * s)
    A = np.column_stack(cols)
    c, *_ = np.linalg.lstsq(A, y, rcond=None)
    if c[n_free] < 0.0:  # a departure must pull the trace back from the free run
        A = A[:, :n_free]
        c0, *_ = np.linalg.lstsq(A, y, rcond=None)
        c = np.concatenate([c0, np.zeros(n_terms)])
        r = y - A @ c0
    else:
        r = y - A @ c
    return c, r


def fit_departure(t, x, t_guess: float, direction: int = 1, t_ref: float | None = None,
                  acceleration: float | None = None, search: float = 8.0,
                  n_terms: int = 2,
                  p_bounds: tuple[float, float] | None = None,
                  p_std: float = 0.0) -> DepartureFit:
    """Fit where a trace departs from a free run (contact onset or separation).

    Parameters
    ----------
    t, x : array_like
        Times [s] and positions [m] of valid samples: the free run plus the first part of
        the contact (onset) or the end of the contact plus the rebound free run (separation).
    t_guess : float
        First estimate of the departure time [s].
    direction : {+1, -1}
        +1: free run before ``t_dep``, departure after it (onset). −1: free run after
        ``t_dep`` and departure before it (separation).
    t_ref : float, optional
        Reference time of the free-run coefficients (default ``t_guess``).
    acceleration : float, optional
        Impose the free-run acceleration d²x/dt² [m/s²].
    search : float
        Half-width of the initial grid search around ``t_guess`` [median samples].
    n_terms : {1, 2}
        Deviation ``c1·s^p`` (1) or ``c1·s^p + c2·s^{p+1}`` (2, allows the fit to reach
        further into the contact).
    p_bounds : (float, float), optional
        Admissible exponents p (default (1.2, 7.0)). Physics narrows it where it is known:
        at the onset of a sphere or paraboloid on a linear viscoelastic specimen the
        deviation grows as s^3.5 (instantaneous modulus) to s^3 (creep ~ sqrt(t)), and an
        unbounded p lets a soft onset pass for a kink (p ~ 2) several samples late.
        Equal bounds fix the exponent: only ``t_dep`` (and the linear coefficients) are
        fitted.
    p_std : float
        With a fixed exponent, its standard uncertainty [1]: ``t_dep_std`` is that of the
        fit with a normal prior of this width on p at the fixed value (0: p known exactly).

    Returns
    -------
    DepartureFit
    """
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    if n_terms not in (1, 2, 3):
        raise LabqcError("n_terms must be 1, 2 or 3")
    if direction not in (1, -1):
        raise LabqcError("direction must be +1 (onset) or -1 (separation)")
    n_lin = 3 if acceleration is None else 2
    if t.size < n_lin + 4:
        raise LabqcError(f"departure fit needs at least {n_lin + 4} samples, got {t.size}")
    t_ref = float(t_guess if t_ref is None else t_ref)
    dt = float(np.median(np.diff(t)))
    tt = (t - t_ref) / dt  # time in samples from the reference
    g0 = (t_guess - t_ref) / dt

    p_lo, p_hi = _P_BOUNDS if p_bounds is None else (float(p_bounds[0]), float(p_bounds[1]))
    if not 0.0 < p_lo <= p_hi:
        raise LabqcError(f"p_bounds must be 0 < low <= high, got {p_bounds}")
    fixed_p = p_lo == p_hi
    p_grid = _P_GRID[(_P_GRID >= p_lo) & (_P_GRID <= p_hi)]
    if fixed_p:
        p_grid = np.array([p_lo])
    elif p_grid.size < 2:
        p_grid = np.linspace(p_lo, p_hi, 3)

    def cost(theta):
        t_dep, p = theta
        if not p_lo <= p <= p_hi:
            return np.inf
        _, r = _departure_solve(tt, x, t_dep, p, direction, acceleration, dt, n_terms)
        return float(r @ r)

    best = (np.inf, g0, float(np.clip(3.5, p_lo, p_hi)))
    # half-sample grid up to the default width; a wider search (a fast-sampled, soft onset)
    # keeps 16 steps each side (Nelder-Mead refines from the best)
    step = 0.5 if search <= 8.0 else search / 16.0
    for t_dep in np.arange(g0 - search, g0 + search + 1e-9, step):
        for p in p_grid:
            c = cost((t_dep, p))
            if c < best[0]:
                best = (c, t_dep, p)
    fatol = 1e-7 * max(best[0], 1e-300)
    if fixed_p:  # one nonlinear parameter: a 1-D simplex over t_dep
        x_nm, f_nm = nelder_mead(lambda th: cost((th[0], p_lo)),
                                 [[best[1]], [best[1] + 0.5]], xatol=1e-3, fatol=fatol,
                                 maxiter=400)
        t_dep_s = float(x_nm[0]) if f_nm <= best[0] else best[1]
        p = p_lo
    else:
        x_nm, f_nm = nelder_mead(cost, [[best[1], best[2]], [best[1] + 0.5, best[2]],
                                        [best[1], best[2] + 0.5]],
                                 xatol=1e-3, fatol=fatol, maxiter=400)
        t_dep_s, p = (x_nm if f_nm <= best[0] else np.array(best[1:]))
    coef, r = _departure_solve(tt, x, t_dep_s, p, direction, acceleration, dt, n_terms)
    n_par = n_lin + (1 if fixed_p else 2) + n_terms
    sigma = float(np.sqrt(r @ r / max(t.size - n_par, 1)))
    t_std = _departure_std(tt, x, t_dep_s, p, direction, acceleration, dt, sigma, n_terms,
                           p_std=(p_std if fixed_p else None))
    if acceleration is None:
        b0, b1, b2 = coef[0], coef[1] / dt, coef[2] / dt ** 2
    else:
        b0, b1, b2 = coef[0], coef[1] / dt, 0.5 * acceleration
    free = FreeRunFit(coef=(float(b0), float(b1), float(b2)), cov=np.zeros((3, 3)),
                      t_ref=t_ref, sigma=sigma, n=int(t.size), t_first=float(t[0]),
                      t_last=float(t[-1]), fixed_curvature=acceleration is not None)
    return DepartureFit(t_dep=float(t_ref + t_dep_s * dt), t_dep_std=float(t_std * dt),
                        p=float(p), c=float(coef[n_lin] / dt ** p), free=free, sigma=sigma,
                        n=int(t.size))


def nelder_mead(f, simplex, xatol: float, fatol: float, maxiter: int):
    """Minimise ``f`` from the initial ``simplex`` (n+1 points of n dimensions) by the
    Nelder–Mead method with the standard coefficients (reflection 1, expansion 2,
    contraction 1/2, shrink 1/2) and scipy's stopping rule: every vertex within ``xatol``
    of the best in every coordinate and within ``fatol`` in value, or ``maxiter``
    iterations. ``scipy.optimize.minimize(method="Nelder-Mead")`` does the same (tested
    against it); this copy keeps ~0.25 s of scipy.optimize import out of every analysis.
    Returns ``(x_best, f_best)``; infinite values are allowed (outside bounds)."""
    sim = np.array(simplex, dtype=float)
    fs = np.array([f(v) for v in sim])
    for _ in range(maxiter):
        order = np.argsort(fs, kind="stable")
        sim, fs = sim[order], fs[order]
        if (np.max(np.abs(sim[1:] - sim[0])) <= xatol
                and np.max(np.abs(fs[0] - fs[1:])) <= fatol):
            break
        centre = sim[:-1].mean(axis=0)
        xr = centre + (centre - sim[-1])
        fr = f(xr)
        if fr < fs[0]:
            xe = centre + 2.0 * (centre - sim[-1])
            fe = f(xe)
            sim[-1], fs[-1] = (xe, fe) if fe < fr else (xr, fr)
            continue
        if fr < fs[-2]:
            sim[-1], fs[-1] = xr, fr
            continue
        if fr < fs[-1]:  # outside contraction
            xc = centre + 0.5 * (xr - centre)
            fc = f(xc)
            if fc <= fr:
                sim[-1], fs[-1] = xc, fc
                continue
        else:  # inside contraction
            xc = centre + 0.5 * (sim[-1] - centre)
            fc = f(xc)
            if fc < fs[-1]:
                sim[-1], fs[-1] = xc, fc
                continue
        sim[1:] = sim[0] + 0.5 * (sim[1:] - sim[0])  # shrink toward the best
        fs[1:] = [f(v) for v in sim[1:]]
    k = int(np.argmin(fs))
    return sim[k], float(fs[k])


def _departure_std(tt, x, t_dep, p, direction, accel, dt, sigma, n_terms, p_std=None):
    """Standard uncertainty of t_dep [samples] from a finite-difference Jacobian of t_dep
    and p; ``p_std`` (a fixed exponent): p's prior standard uncertainty adds 1/p_std² to
    its information (0: t_dep alone)."""
    def model(theta):
        _, r = _departure_solve(tt, x, theta[0], theta[1], direction, accel, dt, n_terms)
        return x - r

    base = np.array([t_dep, p], float)
    cols = []
    for j, h in enumerate((1e-4,) if p_std == 0.0 else (1e-4, 1e-4)):
        e = np.zeros(2)
        e[j] = h
        cols.append((model(base + e) - model(base - e)) / (2 * h))
    J = np.column_stack(cols)
    if not sigma > 0:  # a noise-free fit
        return 0.0
    info = J.T @ J / sigma ** 2
    if p_std:  # a normal prior on the fixed exponent
        info[1, 1] += 1.0 / p_std ** 2
    try:
        cov = np.linalg.inv(info)
    except np.linalg.LinAlgError:
        return float("inf")
    return float(np.sqrt(max(cov[0, 0], 0.0)))


def peak_parabola(t, y, i: int) -> tuple[float, float]:
    """Vertex (time, value) of the parabola through samples ``i-1, i, i+1``.

    Falls back to the sample itself at the ends or when the three points are not concave.
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    if i <= 0 or i >= t.size - 1 or not np.all(np.isfinite(y[i - 1:i + 2])):
        return float(t[i]), float(y[i])
    t0, t1, t2 = t[i - 1], t[i], t[i + 1]
    y0, y1, y2 = y[i - 1], y[i], y[i + 1]
    # divided differences
    d01 = (y1 - y0) / (t1 - t0)
    d12 = (y2 - y1) / (t2 - t1)
    A = (d12 - d01) / (t2 - t0)
    if not A < 0:
        return float(t1), float(y1)
    B = d01 - A * (t0 + t1)
    tp = -B / (2 * A)
    tp = min(max(tp, t0), t2)
    yp = y1 + (tp - t1) * (d01 + A * (tp - t0))
    return float(tp), float(yp)


def hic(t, a, max_duration: float | None = None) -> tuple[float, float, float]:
    """Head injury criterion ``max (t2−t1)·[mean of a/g over (t1, t2)]^2.5``.

    Parameters
    ----------
    t : array_like
        Times [s], increasing.
    a : array_like
        Deceleration [m/s²] (negative values count as zero).
    max_duration : float, optional
        Longest interval t2 − t1 [s] (e.g. 0.015 for HIC15); default unlimited.

    Returns
    -------
    (hic, t1, t2) : tuple of float
        HIC [s·(1)^2.5, conventionally dimensionless with t in s and a in g] and the
        maximising interval [s]. The integral uses the trapezoidal rule.
    """
    t = np.asarray(t, float)
    g = np.maximum(np.asarray(a, float), 0.0) / STANDARD_GRAVITY
    if t.size < 2:
        return 0.0, float(t[0]) if t.size else 0.0, float(t[0]) if t.size else 0.0
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (g[1:] + g[:-1]) * np.diff(t))])
    dur = t[None, :] - t[:, None]
    integ = cum[None, :] - cum[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        val = np.where(dur > 0, dur * (integ / np.where(dur > 0, dur, 1.0)) ** 2.5, 0.0)
    if max_duration is not None:
        val = np.where(dur <= max_duration * (1 + 1e-12), val, 0.0)
    i, j = np.unravel_index(int(np.argmax(val)), val.shape)
    return float(val[i, j]), float(t[i]), float(t[j])
