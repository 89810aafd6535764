"""Creep test -> log-log strain-rate analysis (thesis §3.2.3, Appendix B.3 and B.5).

Under a constant stress sigma0 the creep laws give straight lines (or their asymptotes) for
the strain rate against time in a log-log plot:

* PL  (B.30-31): eps_dot = (sigma0/E0)·beta·tau^-beta·t^(beta-1): slope beta - 1;
* LOG (B.46-47): eps_dot = sigma0·(lam/E0)/(tau + t): slope -1 for t >> tau, and the offset
  of that line from a reference line through (1|1) is log10(sigma0) + log10(lam/E0); at
  t = tau the rate is half its initial value.

Method:

1. *Time origin and start*: with a stress column, the load ramp is found (stress from 1 % to
   99 % of its held value); the time origin is the ramp's midpoint (the equivalent step) and
   data are used from three ramp durations after its end (the ramp transient then changes the
   rate by < 1 %). Without a stress column a step at the first sample is assumed (give
   ``t_start`` otherwise).
2. *Rates*: the record is cut into log-spaced bins (``bins_per_decade``); in each, the slope
   of a straight-line fit of the strain is the rate, with its standard error from the
   residuals. Bins whose rate is not resolved (standard error above half the rate) are
   reported but not used (the thesis' "oscillations in the rate").
3. *Fits* in log10(rate) with weights from the standard errors: a straight line (slope and
   its uncertainty, PL beta = 1 + slope), and the LOG form C/(tau + t) with tau profiled
   (C = sigma0·lam/E0). tau is reported only when its profile likelihood bounds it on both
   sides (relative uncertainty < 50 %); otherwise its upper bound is given, as in the
   thesis, where the 6 s load ramp hides it.
4. *Checks*: LOG needs a late slope of -1 (within ``slope_tolerance``) and an acceptable fit;
   PL needs 0 < beta <= 1 -- a negative beta (rate falling faster than 1/t, the thesis'
   DampVisc) is refused with the reason.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from labqc._version import __version__
from labqc.errors import LabqcError
from labqc.identify.priors import Prior, models_with
from labqc.identify.records import CreepRecord

__all__ = ["CreepSettings", "CreepResult", "identify_creep", "CREEP_MODELS"]



def _creep_forms() -> dict[str, tuple[str, ...]]:
    """Which models each form of the creep analysis gives priors for, from the registry:
    the logarithmic form (lam/E0 [and tau]) for the models declaring ``lambda_over_E0``, the
    power law (beta) for those declaring ``beta`` (``ModelInfo.aux``)."""
    return {"lambda_over_E0": models_with("lambda_over_E0"), "beta": models_with("beta")}


def __getattr__(name: str):
    # CREEP_MODELS: the models a creep test gives auxiliary data for (from the registry)
    if name == "CREEP_MODELS":
        f = _creep_forms()
        return (*f["lambda_over_E0"], *f["beta"])
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@dataclass(frozen=True)
class CreepSettings:
    """Settings of :func:`identify_creep`.

    Attributes
    ----------
    t_start : float or None
        Use data from this record time [s] on (None: automatic, see module docstring).
    t_origin : float or None
        Time origin of the creep (the load step) [s] (None: automatic).
    bins_per_decade : int
        Log-spaced rate bins per decade of time.
    min_samples : int
        Fewest samples per bin.
    slope_tolerance : float
        |late slope + 1| allowed for the LOG model (plus twice its uncertainty).
    ramp_factor : float
        Data are used from this many ramp durations after the end of the load ramp.
    """

    t_start: float | None = None
    t_origin: float | None = None
    bins_per_decade: int = 10
    min_samples: int = 4
    slope_tolerance: float = 0.1
    ramp_factor: float = 3.0

    def __post_init__(self):
        if int(self.bins_per_decade) < 2:
            raise LabqcError("bins_per_decade must be >= 2")
        if int(self.min_samples) < 3:
            raise LabqcError("min_samples must be >= 3")
        if not (0 < self.slope_tolerance < 1):
            raise LabqcError("slope_tolerance must lie in (0, 1)")


@dataclass(frozen=True)
class CreepResult:
    """Log-log strain-rate analysis of a creep record (SI units).

    Attributes
    ----------
    sigma0 : float
        Held stress [Pa].
    t_origin, t_start, t_end : float
        Time origin (load step) and the analysed span [s] (record times).
    slope, slope_std : float
        Slope of log10(rate) against log10(t) over the analysed span.
    log10_offset : float
        log10(sigma0·lam/E0) (thesis Eq. 3.5: the distance to the reference line).
    lambda_over_E0, lambda_over_E0_std : float
        LOG creep ratio lam/E0 [1/Pa].
    tau, tau_std : float or None
        LOG characteristic time [s] when the data bound it; else None.
    tau_upper : float or None
        Upper bound (1 sigma) of tau when it is not resolved.
    tau_note : str
    beta, beta_std : float or None
        PL exponent 1 + slope when admissible; else None.
    beta_note : str
    J1 : float or None
        PL creep coefficient 1/(E0·tau^beta) [1/(Pa·s^beta)].
    tau_pl : float or None
        PL tau from J1 when E0 was given.
    model_check : dict
        Per model (LOG, PL): ``consistent`` and ``reason``.
    chi2_red : dict
        Reduced chi² of the straight line ("line") and of the logarithmic form, keyed by
        the model(s) it belongs to ("LOG").
    bins : dict
        The rate table: ``t`` (from the origin), ``rate``, ``rate_std``, ``used``.
    warnings : tuple of str
    provenance : dict
    """

    sigma0: float
    t_origin: float
    t_start: float
    t_end: float
    slope: float
    slope_std: float
    log10_offset: float
    lambda_over_E0: float
    lambda_over_E0_std: float
    tau: float | None
    tau_std: float | None
    tau_upper: float | None
    tau_note: str
    beta: float | None
    beta_std: float | None
    beta_note: str
    J1: float | None
    tau_pl: float | None
    model_check: dict[str, dict[str, Any]]
    chi2_red: dict[str, float]
    bins: dict[str, list]
    warnings: tuple[str, ...] = ()
    provenance: dict[str, Any] = field(default_factory=dict)

    def priors(self, model: str) -> list[Prior]:
        """Auxiliary data for identifying ``model`` (LOG: lam/E0 [and tau]; PL: beta).

        Raises
        ------
        LabqcError
            If the record contradicts the model (e.g. a slope that is not -1 for LOG, or a
            negative beta for PL), with the reason.
        """
        model = str(model).upper()
        src = f"creep test ({self.provenance.get('source', 'record')})"
        chk = self.model_check.get(model)
        if chk is None:
            f = _creep_forms()
            raise LabqcError(f"a creep test gives auxiliary data for "
                             f"{', '.join((*f['lambda_over_E0'], *f['beta']))}; not for {model}")
        if not chk["consistent"]:
            raise LabqcError(f"the creep record contradicts the {model} model: {chk['reason']}")
        if model in _creep_forms()["lambda_over_E0"]:
            out = [Prior("lambda_over_E0", self.lambda_over_E0, self.lambda_over_E0_std,
                         source=src)]
            if self.tau is not None and self.tau_std is not None:
                out.append(Prior("tau", self.tau, self.tau_std, source=src))
            return out
        return [Prior("beta", self.beta, self.beta_std, source=src)]

    def summary(self) -> dict[str, Any]:
        d = asdict(self)
        d["warnings"] = list(self.warnings)
        return d


def _bin_rates(tt, eps, lo, hi, per_decade, min_n):
    """Rates in log-spaced bins of tt (time from the origin) over [lo, hi].

    Returns per bin the mean time, the OLS slope of the strain (rate) and its standard
    error, the sample count and the index array of its samples (so that a model's own OLS
    slope over the same samples can be compared exactly, without curvature bias).
    """
    n_dec = math.log10(hi / lo)
    nb = max(int(math.ceil(n_dec * per_decade)), 1)
    edges = lo * 10.0 ** (np.arange(nb + 1) * n_dec / nb)
    tm, rate, rstd, cnt, idx = [], [], [], [], []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        m = (tt >= a) & (tt < b) if b < hi else (tt >= a) & (tt <= b)
        k = int(m.sum())
        if k < min_n:
            continue
        x = tt[m]
        y = eps[m]
        xm = x.mean()
        sxx = float(((x - xm) ** 2).sum())
        if sxx <= 0:
            continue
        slope = float(((x - xm) * (y - y.mean())).sum() / sxx)
        res = y - y.mean() - slope * (x - xm)
        s2 = float(res @ res) / max(k - 2, 1)
        tm.append(float(xm))
        rate.append(slope)
        rstd.append(math.sqrt(s2 / sxx) if s2 > 0 else 0.0)
        cnt.append(k)
        idx.append(np.flatnonzero(m))
    return np.array(tm), np.array(rate), np.array(rstd), np.array(cnt), idx


class _Bins:
    """OLS-slope operators of the used bins: slope(f) = sum_k w_k f(t_k) per bin."""

    def __init__(self, tt, idx):
        self.t = [tt[i] for i in idx]
        self.w = []
        for x in self.t:
            d = x - x.mean()
            self.w.append(d / float(d @ d))

    def slopes(self, f) -> np.ndarray:
        return np.array([float(w @ f(x)) for w, x in zip(self.w, self.t, strict=True)])


def _f_power(p: float):
    """Strain shape whose rate is t^p: (t^(p+1) - 1)/(p+1), ln t at p = -1."""
    if abs(p + 1.0) < 1e-9:
        return np.log
    return lambda x: np.expm1((p + 1.0) * np.log(x)) / (p + 1.0)


def _fit_power(bins: _Bins, ly, sl, p0: float):
    """Power-law rate B·t^p fitted to the bins' OLS slopes: (log10 B, p), cov, chi2_red."""
    from scipy.optimize import least_squares

    def resid(z):
        S = bins.slopes(_f_power(z[1]))
        if np.any(S <= 0):
            return np.full(ly.size, 1e6)
        return (ly - z[0] - np.log10(S)) / sl

    r = least_squares(resid, [float(np.mean(ly)) + 0.0, p0], method="lm", xtol=1e-12,
                      ftol=1e-12)
    J = r.jac
    chi2 = float(r.fun @ r.fun)
    dof = max(ly.size - 2, 1)
    cov = np.linalg.inv(J.T @ J) * max(chi2 / dof, 1.0)
    return r.x, cov, chi2 / dof


def _log_profile(bins: _Bins, ly, sl, tau):
    """LOG form C·ln(tau + t) at fixed tau: log10 C (WLS), its std and chi²."""
    S = bins.slopes(lambda x: np.log(tau + x))
    w = 1.0 / sl ** 2
    z = ly - np.log10(S)
    lc = float((w * z).sum() / w.sum())
    res = z - lc
    chi2 = float((w * res * res).sum())
    return lc, math.sqrt(1.0 / w.sum()), chi2


def identify_creep(rec: CreepRecord, *, settings: CreepSettings | None = None,
                   E0: float | None = None) -> CreepResult:
    """Log-log strain-rate analysis of a creep record (LOG lam/E0 and tau, PL beta).

    Parameters
    ----------
    rec : CreepRecord
        Strain over time under a constant stress (:func:`labqc.identify.read_creep`).
    settings : CreepSettings, optional
    E0 : float, optional
        Instantaneous modulus [Pa], if known, to give the PL tau from its coefficient.

    Raises
    ------
    LabqcError
        Bad input, an unknown stress, too short a record or too few resolved rates.
    """
    s = settings or CreepSettings()
    if not isinstance(rec, CreepRecord):
        raise LabqcError("rec must be a CreepRecord (labqc.identify.read_creep)")
    sigma0 = rec.sigma0
    if sigma0 is None or not (math.isfinite(sigma0) and sigma0 > 0):
        raise LabqcError("the creep stress is unknown or not positive; give it [Pa]")
    t, eps = rec.t, rec.strain
    warnings: list[str] = []
    # --- time origin and start of the analysed span
    if rec.stress is not None:
        st = rec.stress
        above = st >= 0.99 * sigma0
        if not above.any():
            raise LabqcError("the stress never reaches its held value")
        # the ramp ends where the stress reaches (and keeps) 99 % of the held value
        below = np.flatnonzero(~above)
        i_end = int(below[-1]) + 1 if below.size else 0
        pre = np.flatnonzero(st[:max(i_end, 1)] <= 0.01 * sigma0)
        i_beg = int(pre[-1]) if pre.size else 0
        if i_end >= t.size - 10:
            raise LabqcError("the stress does not settle: it reaches 99 % of its held value "
                             "only at the end of the record")
        t_r0, t_r1 = float(t[i_beg]), float(t[i_end])
        ramp = t_r1 - t_r0
        t_origin = 0.5 * (t_r0 + t_r1) if s.t_origin is None else float(s.t_origin)
        t_start = t_r1 + s.ramp_factor * ramp if s.t_start is None else float(s.t_start)
        if np.any(np.abs(st[i_end:] - sigma0) > 0.02 * sigma0):
            warnings.append("the stress varies by more than 2 % during the hold")
    else:
        ramp = 0.0
        t_origin = float(t[0]) if s.t_origin is None else float(s.t_origin)
        dt = float(np.median(np.diff(t)))
        t_start = t_origin + 5.0 * dt if s.t_start is None else float(s.t_start)
        warnings.append("no stress column: a step load at the first sample is assumed (give "
                        "t_start if the load was ramped)")
    t_end = float(t[-1])
    if not (t_origin < t_start < t_end):
        raise LabqcError(f"the analysed span is empty: origin {t_origin:.4g} s, start "
                         f"{t_start:.4g} s, end {t_end:.4g} s")
    lo, hi = t_start - t_origin, t_end - t_origin
    if math.log10(hi / lo) < 1.0:
        raise LabqcError(f"the creep record spans only {math.log10(hi / lo):.2f} decades of time "
                         f"after the start ({t_start:.4g} s); the log-log analysis needs at "
                         "least one")
    tt = t - t_origin
    tm, rate, rstd, cnt, idx = _bin_rates(tt, eps, lo, hi, int(s.bins_per_decade),
                                          int(s.min_samples))
    used = (rate > 0) & (rstd < 0.5 * rate)
    if used.sum() < 4:
        raise LabqcError(f"only {int(used.sum())} resolved strain-rate bins (of {rate.size}); "
                         "the record is too noisy or too short for the log-log analysis")
    if (rate <= 0).any():
        warnings.append(f"{int((rate <= 0).sum())} bins with a non-positive rate (noise or "
                        "recovery) were left out")
    bins = _Bins(tt, [i for i, u in zip(idx, used, strict=True) if u])
    x = np.log10(tm[used])
    ly = np.log10(rate[used])
    sl = np.maximum(rstd[used] / (rate[used] * math.log(10.0)), 1e-12)
    # --- power law (straight line of the exact bin slopes)
    p0 = float(np.polyfit(x, ly, 1)[0])
    (q, p), cov, chi2_line = _fit_power(bins, ly, sl, p0)
    p_std = math.sqrt(cov[1, 1])
    # --- LOG form, tau profiled on a log grid then refined
    from scipy.optimize import brentq, minimize_scalar

    def prof_at(ta):
        return _log_profile(bins, ly, sl, ta)[2]

    taus = np.concatenate([[0.0], lo * 10.0 ** np.linspace(-4, math.log10(10 * hi / lo), 61)])
    prof = np.array([prof_at(ta) for ta in taus])
    k = int(np.argmin(prof))
    if 0 < k < taus.size - 1:
        z_lo = math.log10(taus[k - 1]) if k > 1 else math.log10(taus[1]) - 2.0
        r = minimize_scalar(lambda z: prof_at(10.0 ** z), bounds=(z_lo, math.log10(taus[k + 1])),
                            method="bounded", options={"xatol": 1e-7})
        tau_hat = float(10.0 ** r.x) if r.fun < prof[k] else float(taus[k])
    else:
        tau_hat = float(taus[k])
    lc, lc_std, chi2_log = _log_profile(bins, ly, sl, tau_hat)
    dof = max(int(used.sum()) - 2, 1)
    scale = max(chi2_log / dof, 1.0)
    lim = chi2_log + scale  # 1-sigma profile interval (scaled for overdispersed data)
    bounded_below = tau_hat > 0 and prof_at(0.0) > lim
    bounded_above = prof[-1] > lim
    if bounded_below:
        t_lo = float(10.0 ** brentq(lambda z: prof_at(10.0 ** z) - lim,
                                    math.log10(tau_hat) - 12.0, math.log10(tau_hat)))
    else:
        t_lo = 0.0
    if bounded_above:
        start = math.log10(tau_hat) if tau_hat > 0 else math.log10(taus[1]) - 2.0
        t_hi = float(10.0 ** brentq(lambda z: prof_at(10.0 ** z) - lim, start,
                                    math.log10(taus[-1])))
    else:
        t_hi = math.inf
    tau_val = tau_std = tau_upper = None
    if bounded_below and bounded_above and (t_hi - t_lo) < tau_hat:
        tau_val = tau_hat
        tau_std = 0.5 * (t_hi - t_lo)
        tau_note = (f"resolved: the rate halves at t = tau (thesis B.5); 1-sigma interval "
                    f"[{t_lo:.4g}, {t_hi:.4g}] s")
    else:
        tau_upper = t_hi if bounded_above else None
        tau_note = (f"not resolved by this record (data from {lo:.3g} s after the load step"
                    + (f"; ramp {ramp:.3g} s" if ramp > 0 else "")
                    + (f"): tau < {t_hi:.3g} s (1 sigma); determine it from an impact"
                       if bounded_above else "): determine it from an impact"))
    # lam/E0 with the tau uncertainty folded in
    dev = [abs(_log_profile(bins, ly, sl, ta)[0] - lc) for ta in (t_lo, t_hi)
           if math.isfinite(ta)]
    lc_tot = math.hypot(lc_std * math.sqrt(scale), max(dev, default=0.0))
    C = 10.0 ** lc
    kappa = C / sigma0
    kappa_std = kappa * math.log(10.0) * lc_tot
    # late slope (t > 10 tau) for the LOG check
    late = tm[used] > 10.0 * tau_hat
    if 4 <= late.sum() < used.sum():
        sub = _Bins(tt, [i for i, u in zip(idx, used, strict=True) if u])
        sub.t = [b_ for b_, m_ in zip(bins.t, late, strict=True) if m_]
        sub.w = [w_ for w_, m_ in zip(bins.w, late, strict=True) if m_]
        (_, p_late), c_late, _ = _fit_power(sub, ly[late], sl[late], p)
        p_late_std = math.sqrt(c_late[1, 1])
    else:
        p_late, p_late_std = p, p_std
    log_ok_slope = abs(p_late + 1.0) <= s.slope_tolerance + 2.0 * p_late_std
    log_ok_fit = chi2_log / dof <= 4.0 * max(1.0, chi2_line)
    if log_ok_slope and log_ok_fit:
        log_chk = {"consistent": True,
                   "reason": f"late slope {p_late:.3f} ± {p_late_std:.2g} agrees with -1"}
    elif not log_ok_slope:
        log_chk = {"consistent": False,
                   "reason": (f"the strain rate falls with slope {p_late:.3f} ± {p_late_std:.2g} "
                              f"in the log-log plot, LOG needs -1 (tolerance "
                              f"{s.slope_tolerance:g})" + (
                                  "; a slope above -1 is power-law (PL) creep" if p_late > -1
                                  else "; steeper than -1: bounded creep (a solid, e.g. SRKV "
                                       "or SLS)"))}
    else:
        log_chk = {"consistent": False,
                   "reason": f"the LOG form C/(tau + t) does not fit the rates (reduced chi2 "
                             f"{chi2_log / dof:.3g} vs {chi2_line:.3g} for a straight line)"}
    if not log_chk["consistent"]:
        tau_val = tau_std = tau_upper = None
        tau_note = "not given: the record does not follow the LOG model"
    # --- PL
    beta = 1.0 + p
    J1 = tau_pl = None
    if beta <= 0 or p < -1.0 - 2.0 * p_std:
        beta_val = beta_std = None
        beta_note = (f"refused: the slope {p:.3f} ± {p_std:.2g} is steeper than -1, so PL would "
                     f"need beta = {beta:.3f} < 0, which is physically excluded (a foam does not "
                     "creep without bound faster than logarithmically; thesis §3.2.3, DampVisc)"
                     if p < -1.0 - 2.0 * p_std else
                     f"beta = {beta:.3f} ± {p_std:.2g} is 0 within its uncertainty: the PL "
                     "model degenerates; a slope of -1 is the LOG signature")
        pl_chk = {"consistent": False, "reason": beta_note}
    elif beta > 1.0 + 2.0 * p_std:
        beta_val = beta_std = None
        beta_note = (f"refused: the slope {p:.3f} is positive (accelerating creep): beta = "
                     f"{beta:.3f} > 1 is outside the PL range (0, 1]")
        pl_chk = {"consistent": False, "reason": beta_note}
    else:
        beta_val = min(beta, 1.0)
        beta_std = p_std
        beta_note = f"beta = 1 + slope = {beta_val:.4f} ± {p_std:.2g} (thesis Eq. B.31)"
        J1 = 10.0 ** q / (sigma0 * beta_val)  # rate = sigma0·J1·beta·t^(beta-1)
        if E0 is not None:
            tau_pl = float((float(E0) * J1) ** (-1.0 / beta_val))
        fit_ok = chi2_line <= 4.0 * max(1.0, chi2_log / dof)
        pl_chk = {"consistent": bool(fit_ok), "reason": beta_note if fit_ok else
                  f"the rates are not a straight line in the log-log plot (reduced chi2 "
                  f"{chi2_line:.3g})"}
    table = {"t": tm.tolist(), "rate": rate.tolist(), "rate_std": rstd.tolist(),
            "n": cnt.astype(int).tolist(), "used": used.tolist()}
    prov = {"software": "labqc", "version": __version__, "settings": asdict(s),
            "source": rec.meta.get("source", ""), "ramp_s": ramp,
            "n_bins_used": int(used.sum())}
    return CreepResult(
        sigma0=float(sigma0), t_origin=float(t_origin), t_start=float(t_start), t_end=t_end,
        slope=float(p), slope_std=float(p_std), log10_offset=float(lc),
        lambda_over_E0=float(kappa), lambda_over_E0_std=float(kappa_std), tau=tau_val,
        tau_std=tau_std, tau_upper=tau_upper, tau_note=tau_note, beta=beta_val,
        beta_std=beta_std, beta_note=beta_note, J1=J1, tau_pl=tau_pl,
        model_check={**{m: log_chk for m in _creep_forms()["lambda_over_E0"]},
                     **{m: pl_chk for m in _creep_forms()["beta"]}},
        chi2_red={"line": float(chi2_line),
                  **{m: float(chi2_log / dof) for m in _creep_forms()["lambda_over_E0"]}},
        bins=table,
        warnings=tuple(warnings), provenance=prov)
