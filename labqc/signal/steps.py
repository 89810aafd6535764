"""The named steps of :func:`labqc.signal.analyse_impact`, each returning a frozen result.

``recording`` (the file's status) → ``prepare`` → ``locate_contact`` → ``free_run_before`` → ``contact_onset`` → ``rebound`` →
``smoothing_window`` → ``window_features`` → ``uncertainties`` → ``energies`` →
``validity_checks``. Every step takes the results of the earlier ones, the
:class:`~labqc.signal.AnalysisSettings` ``s`` and the :class:`~labqc.signal.limits.AnalysisLimits`
``lim``, and raises :class:`~labqc.errors.LabqcError` for a trace it cannot analyse. The
``warnings`` of the steps, in this order, are the analysis' warnings; their ``checks`` its
checks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from labqc.errors import LabqcError
from labqc.signal.features import (
    STANDARD_GRAVITY,
    DepartureFit,
    FreeRunFit,
    fit_departure,
    fit_free_run,
    hic,
    peak_parabola,
)
from labqc.signal.limits import LIMITS, AnalysisLimits
from labqc.signal.smoothing import Smoothed, _savgol_unit, find_gaps, noise_gain, smooth
from labqc.signal.window import WindowChoice, candidate_windows, choose_window, odd_window

if TYPE_CHECKING:  # types only: kinematics imports this module
    from labqc.signal.kinematics import AnalysisSettings, RigParams

__all__ = ["Recording", "Prepared", "Pilot", "Approach", "Onset", "Rebound", "Window", "WindowFeatures",
           "Uncertainties", "Energies", "Checks", "recording", "prepare", "locate_contact",
           "free_run_before", "contact_onset", "rebound", "smoothing_window",
           "window_features", "uncertainties", "energies", "validity_checks"]

#: Consistency factor of the median absolute deviation for normal noise (a constant of the
#: normal distribution, not a threshold).
_MAD_NORMAL = 1.4826


# ------------------------------------------------------------------------------ results
@dataclass(frozen=True)
class Recording:
    """The trace file's own status: ``complete`` (False for a recording that did not finish
    normally: a disconnect, a killed recorder), ``status`` as stored (``complete``,
    ``incomplete``, ``recording``; None without one, e.g. a bare CSV) and the ``end_reason``;
    ``warnings`` names an incomplete recording."""

    complete: bool
    status: str | None
    end_reason: str
    warnings: tuple[str, ...]

    def annotate(self, message: str) -> str:
        """``message`` of a failed analysis, followed by the incompleteness if any (the
        failure is then most likely the cut, not the specimen)."""
        if self.complete:
            return message
        return (f"{message} (the recording is incomplete: "
                f"{self.end_reason or 'no end reason stored'})")


@dataclass(frozen=True)
class Prepared:
    """The cropped trace: times ``t`` [s], positions ``x`` [m], validity ``ok``, sample
    period ``dt`` [s], removed samples and the bridged ``gaps``."""

    t: np.ndarray
    x: np.ndarray
    ok: np.ndarray
    dt: float
    n_spikes: int
    n_out_of_range: int
    gaps: list
    warnings: tuple[str, ...]


@dataclass(frozen=True)
class Pilot:
    """Pilot smoothing (window ``window`` [samples], order 2) and the contact it locates.

    ``a`` is the pilot deceleration [m/s²], ``sigma_x`` [m] / ``sigma_a`` [m/s²] the noise
    of position and pilot deceleration, ``peak_a`` [m/s²] the deceleration at the turning
    point ``i_peak``; ``i_onset`` / ``i_separation`` bound the samples above the contact
    level; ``guard`` [samples] separates them from the free runs.
    """

    window: int
    smoothed: Smoothed
    a: np.ndarray
    i_peak: int
    sigma_x: float
    sigma_a: float
    peak_a: float
    i_onset: int
    i_separation: int
    guard: int


@dataclass(frozen=True)
class Approach:
    """The free run before contact: quadratic ``fit`` of the samples ``idx`` (from
    ``i_start``), the refined contact sample ``i_onset``, the rail ``friction``
    deceleration [m/s²] and its uncertainty, whether it was assumed (``friction_fixed``,
    then ``accel_prior`` [m/s²]), the free-run tolerance ``tol_free`` [m/s²] and the noise
    ``sigma_x`` [m]."""

    fit: FreeRunFit
    idx: np.ndarray
    i_start: int
    i_onset: int
    friction_fixed: bool
    accel_prior: float | None
    tol_free: float
    sigma_x: float
    friction: float
    friction_std: float
    checks: dict[str, bool]
    warnings: tuple[str, ...]


@dataclass(frozen=True)
class Onset:
    """Contact onset ``t0`` ± ``t0_std`` [s], surface ``x_s`` [m] and how it was found,
    the onset departure fit (None if it failed), the impact velocity ``V`` ± ``V_std``
    [m/s]."""

    t0: float
    t0_std: float
    x_s: float
    method: str
    fit: DepartureFit | None
    V: float
    V_std: float
    checks: dict[str, bool]
    warnings: tuple[str, ...]


@dataclass(frozen=True)
class Rebound:
    """The free run after rebound (``fit`` of the samples ``idx``, ending before sample
    ``end``; ``model`` is the one of the separation fit when it succeeded), separation
    ``t_sep`` ± ``t_sep_std`` [s], ``v_final`` ± ``v_final_std`` [m/s], the free-run
    deceleration after the rebound measured freely (None: too short) [m/s²]."""

    fit: FreeRunFit
    model: FreeRunFit
    idx: np.ndarray
    end: int
    t_sep: float
    t_sep_std: float
    v_final: float
    v_final_std: float
    friction_after: float | None
    warnings: tuple[str, ...]


@dataclass(frozen=True)
class Window:
    """The smoothing window ``k`` [samples], the automatic choice (None for a user window)
    and its rule."""

    k: int
    choice: WindowChoice | None
    rule: str


@dataclass(frozen=True)
class WindowFeatures:
    """Features at the chosen window (``at``, with arrays) and at the sensitivity windows
    (``others``: window → features), and the sensitivity table."""

    at: dict[str, Any]
    others: dict[int, dict[str, float]]
    sensitivity: dict[str, dict[str, float]]


@dataclass(frozen=True)
class Uncertainties:
    """Standard uncertainties by feature name (SI units), the restitution v_final/V, and
    ``onset``: the part of each feature's uncertainty that the contact onset's error gives
    it, signed (the change of the feature, in its unit, for an onset one standard
    uncertainty late). Features sharing it are fully correlated through it: a late onset
    lowers u_max by V·δt0 (without a surface reference) and t_u, t_a, t_contact by δt0.
    Features not named are independent of the onset."""

    values: dict[str, float]
    restitution: float
    onset: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Energies:
    """Energies [J] and peak force [N] (None without the mass), the penetration at
    separation ``u_separation`` [m], their uncertainties."""

    energy_in: float | None
    energy_out: float | None
    energy_absorbed: float | None
    energy_at_peak: float | None
    force_max: float | None
    u_separation: float
    uncertainty: dict[str, float]
    warnings: tuple[str, ...]


@dataclass(frozen=True)
class Checks:
    """The validity checks after the features, and their warnings."""

    checks: dict[str, bool]
    warnings: tuple[str, ...]


# --------------------------------------------------------------------- recording status
def recording(trace) -> Recording:
    """The trace's recording status (``Trace.complete``, ``meta["status"]``,
    ``meta["end_reason"]``, see ``docs/trace-format.md``); an incomplete one gets a warning:
    its values may describe a cut impact."""
    meta = getattr(trace, "meta", None) or {}
    c = getattr(trace, "complete", None)
    complete = bool(c) if isinstance(c, bool) else meta.get("status") in (None, "", "complete")
    status = meta.get("status")
    reason = str(meta.get("end_reason") or "")
    warnings = () if complete else (
        f"the recording is incomplete ({reason or 'no end reason stored'}): the trace may "
        f"end inside the impact or its rebound; these values are not those of a complete "
        f"impact",)
    return Recording(complete=complete, status=None if status is None else str(status),
                     end_reason=reason, warnings=warnings)


# ------------------------------------------------------------------------- preparation
def prepare(trace, s: AnalysisSettings, rig: RigParams,
            lim: AnalysisLimits = LIMITS) -> Prepared:
    """Crop, mark spikes and out-of-range samples invalid; refuse saturation, long gaps and
    traces too short for the analysis."""
    t = np.asarray(trace.t, float)
    x = np.asarray(trace.x, float)
    ok = np.asarray(trace.valid, bool) & np.isfinite(x)
    sel = np.ones(t.size, bool)
    if s.t_start is not None:
        sel &= t >= s.t_start
    if s.t_end is not None:
        sel &= t <= s.t_end
    t, x, ok = t[sel], x[sel], ok[sel].copy()
    if t.size < 3 * s.min_free_samples:
        raise LabqcError(
            f"trace too short: {t.size} samples (after cropping); an impact analysis needs "
            f"at least {3 * s.min_free_samples} (free run, contact, rebound)"
        )
    n_oor = 0
    cause = np.zeros(t.size, np.int8)  # 0 given invalid/NaN, 1 out of range, 2 spike
    if rig.position_range is not None:
        lo, hi = rig.position_range
        out = ok & ((x < lo) | (x > hi))
        n_oor = int(out.sum())
        ok &= ~out
        cause[out] = 1
    n_spk = 0
    idx = np.flatnonzero(ok)
    if idx.size >= lim.spike_filter:
        # sensor error values and spikes: far from the running median of the valid samples
        # (runs of up to 7 bad samples; longer runs are caught as jumps below)
        xv = x[idx]
        med = running_median(xv, lim.spike_filter)
        spk = np.abs(xv - med) > s.spike_threshold
        n_spk = int(spk.sum())
        ok[idx[spk]] = False
        cause[idx[spk]] = 2
        idx = np.flatnonzero(ok)
        # bursts of 1-3 samples below spike_threshold but far above the noise (a 0.2 mm
        # spike at the peak moved a_max by 15 %, one before the onset cut the free run)
        small = idx[_small_spikes(t[idx], x[idx], lim)]
        n_spk += int(small.size)
        ok[small] = False
        cause[small] = 2
        idx = np.flatnonzero(ok)
        if idx.size >= 2:
            jump = np.abs(np.diff(x[idx])) > s.spike_threshold * np.diff(idx)
            if jump.any():
                j = int(np.argmax(jump))
                a, b = int(idx[j]), int(idx[j + 1])
                step = float(np.median(np.abs(np.diff(x[idx])) / np.diff(idx)))
                cause = ("sensor error values, out of range or dropouts" if step <=
                         s.spike_threshold else
                         f"the typical step is {step:.3g} m per sample, i.e. the whole trace "
                         f"moves that fast: are the positions in mm or µm (position_mm header "
                         f"or --position-unit mm)?")
                raise LabqcError(
                    f"the position jumps from {x[a]:.6g} m to {x[b]:.6g} m between t="
                    f"{t[a]:.6g} s and t={t[b]:.6g} s (more than spike_threshold="
                    f"{s.spike_threshold:g} m per sample): {cause}"
                )
    idx = np.flatnonzero(ok)
    if idx.size < 3 * s.min_free_samples:
        what = []
        if n_oor:
            lo, hi = rig.position_range
            xf = x[np.isfinite(x)]
            what.append(f"{n_oor} outside the sensor's measuring range {lo:.4g}..{hi:.4g} m"
                        + (f", the positions span {np.min(xf):.4g}..{np.max(xf):.4g} m: check "
                           "the sign, the units (mm?) and the calibration" if
                           n_oor == int(np.sum(np.isfinite(x))) else ""))
        if n_spk:
            what.append(f"{n_spk} sensor error values/spikes")
        raise LabqcError(
            f"trace too short: only {idx.size} valid samples of {t.size}"
            + (f" ({', '.join(what)})" if what else "")
            + f"; at least {3 * s.min_free_samples} are needed"
        )
    # invalid samples before the first / after the last valid sample are dropped
    first, last = int(idx[0]), int(idx[-1])
    t, x, ok = t[first:last + 1], x[first:last + 1], ok[first:last + 1]
    cause = cause[first:last + 1]
    dt = float(np.median(np.diff(t)))
    gaps = find_gaps(t, ok, dt)
    long = [g for g in gaps if g.n_missing > s.max_gap]
    if long:
        g = long[0]
        inner = cause[g.before + 1:g.after]
        if g.kind != "invalid":
            cause = "dropped samples (timestamps jump)"
        elif inner.size and np.all(inner == 1):
            cause = "sensor out of range: positions outside the calibrated measuring range"
        elif inner.size and np.all(inner == 2):
            cause = "sensor error values / spikes"
        else:
            cause = "sensor out of range / error codes / NaN run"
        raise LabqcError(
            f"trace has a gap too long to bridge ({cause}): {g.describe()}; at most "
            f"max_gap={s.max_gap} samples can be bridged; crop the trace with t_start/t_end "
            f"if the gap is outside the impact"
        )
    # saturation: the sensor output stuck at its largest (or smallest) value, or at the
    # end of the measuring range
    xv = x[ok]
    iv = np.flatnonzero(ok)
    tv = t[ok]
    speed = np.abs(np.diff(xv) / np.diff(tv))
    speed_ref = float(np.percentile(speed, lim.saturation_speed_percentile)) if speed.size \
        else 0.0
    for which, xe in (("maximum", float(np.max(xv))), ("minimum", float(np.min(xv)))):
        at = np.isclose(xv, xe, rtol=0.0, atol=lim.saturation_atol * max(1.0, abs(xe)))
        run, j0 = _longest_run(at)
        if run >= s.saturation_run and _moving_into(tv, xv, j0, which == "maximum",
                                                    speed_ref, lim):
            i = int(iv[j0])
            hint = ("sensor at the end of its range or clipped output" if which == "maximum"
                    else "sled outside the measuring range or at rest; crop with t_start")
            raise LabqcError(
                f"saturation: the position stays at its {which} x={xe:.6g} m for {run} "
                f"consecutive samples from t={t[i]:.6g} s ({hint}); at most "
                f"{s.saturation_run - 1} equal samples are allowed there"
            )
    if rig.position_range is not None:
        lo, hi = rig.position_range
        tol = lim.range_end_fraction * (hi - lo)
        xmax, xmin = float(np.max(xv)), float(np.min(xv))
        if xmax >= hi - tol or xmin <= lo + tol:
            raise LabqcError(
                f"saturation: the position reaches the end of the sensor's range "
                f"({xmin:.6g}..{xmax:.6g} m vs range {lo:.6g}..{hi:.6g} m incl. reserve)"
            )
    warnings = []
    if gaps:
        warnings.append(f"{len(gaps)} short gap(s) bridged (at most {s.max_gap} samples)")
    if n_spk:
        warnings.append(f"{n_spk} sensor error value(s)/spike(s) removed")
    if n_oor:
        warnings.append(f"{n_oor} sample(s) outside the measuring range removed")
    return Prepared(t=t, x=x, ok=ok, dt=dt, n_spikes=n_spk, n_out_of_range=n_oor, gaps=gaps,
                    warnings=tuple(warnings))


def running_median(v: np.ndarray, size: int) -> np.ndarray:
    """Centred running median over ``size`` (odd) samples, the ends padded with the edge
    values: ``scipy.ndimage.median_filter(v, size, mode="nearest")`` (tested equal), in
    numpy (importing scipy.ndimage costs ~0.3 s per process, more than the analysis)."""
    from numpy.lib.stride_tricks import sliding_window_view

    if size % 2 != 1 or size < 1:
        raise LabqcError(f"running median needs an odd size, got {size}")
    h = size // 2
    padded = np.concatenate([np.full(h, v[0]), v, np.full(h, v[-1])]) if v.size else v
    return np.median(sliding_window_view(padded, size), axis=1) if v.size else v.copy()


def _small_spikes(tv: np.ndarray, xv: np.ndarray, lim: AnalysisLimits = LIMITS) -> np.ndarray:
    """Indices of short outlier bursts (1 to 3 samples) among the valid samples ``(tv, xv)``.

    The second divided difference of the samples (an acceleration, scaled to a position by
    the median step squared) is compared with its running median (``lim.spike_median``),
    which follows the motion, steps of the acceleration at contact onset and separation
    included (a median keeps monotone runs and steps exactly). A burst of L samples offset
    by h leaves the residual template (h, -2h, h) for L = 1, (h, -h, -h, h) for L = 2 and
    (h, -h, 0, -h, h) for L = 3; a real motion does not alternate in sign like that. A burst
    is flagged where the least-squares template amplitude exceeds ``lim.spike_sigma`` robust
    noise deviations of the residual and ``lim.spike_peak_fraction`` of the largest |median|
    (the peak deceleration: this floor keeps noise-free traces safe), the template leaves
    at most ``lim.spike_residual_fraction`` of the residual's energy in its window
    unexplained, and the samples just outside it are quiet.
    """
    n = xv.size
    out = np.zeros(0, dtype=np.intp)
    if n < lim.spike_min_samples:
        return out
    from numpy.lib.stride_tricks import sliding_window_view

    h = np.diff(tv)
    slope = np.diff(xv) / h
    d2 = 2.0 * np.diff(slope) / (tv[2:] - tv[:-2]) * float(np.median(h)) ** 2
    med = running_median(d2, lim.spike_median)
    r = d2 - med
    sig = _MAD_NORMAL * float(np.median(np.abs(r - np.median(r))))
    thr = max(lim.spike_sigma * sig, lim.spike_peak_fraction * float(np.max(np.abs(med))))
    if not thr > 0:
        return out
    found = []  # (amplitude, first sample, length)
    for tpl in (np.array([1.0, -2.0, 1.0]), np.array([1.0, -1.0, -1.0, 1.0]),
                np.array([1.0, -1.0, 0.0, -1.0, 1.0])):
        w = tpl.size
        if r.size < w + 2:
            continue
        win = sliding_window_view(r, w)  # window k covers r[k .. k+w-1]
        amp = win @ tpl / float(tpl @ tpl)
        fit = np.abs(amp) * float(np.max(np.abs(tpl)))
        res = np.sum((win - amp[:, None] * tpl) ** 2, axis=1)
        energy = np.sum(win * win, axis=1)
        k = np.flatnonzero((fit > thr) & (res <= lim.spike_residual_fraction * energy))
        k = k[(k >= 1) & (k + w < r.size)]
        quiet = (np.abs(r[k - 1]) < lim.spike_quiet_fraction * np.abs(amp[k])) & (
            np.abs(r[k + w]) < lim.spike_quiet_fraction * np.abs(amp[k]))
        for kk in k[quiet]:
            # r[kk] belongs to sample kk + 1, the burst is samples kk + 2 .. kk + w - 1
            found.append((float(abs(amp[kk])), int(kk) + 2, w - 2))
    taken = np.zeros(n, bool)
    for _, first, length in sorted(found, reverse=True):
        sl = slice(first - 1, first + length + 1)  # the burst and a neighbour on each side
        if not taken[sl].any():
            taken[first:first + length] = True
    return np.flatnonzero(taken)


def _longest_run(mask: np.ndarray) -> tuple[int, int]:
    """Length and start index of the longest run of True."""
    if not mask.any():
        return 0, 0
    m = np.concatenate([[0], mask.astype(np.int8), [0]])
    d = np.diff(m)
    starts = np.flatnonzero(d == 1)
    stops = np.flatnonzero(d == -1)
    k = int(np.argmax(stops - starts))
    return int(stops[k] - starts[k]), int(starts[k])


def _moving_into(tv: np.ndarray, xv: np.ndarray, j0: int, upward: bool, speed_ref: float,
                 lim: AnalysisLimits = LIMITS) -> bool:
    """True if the trace runs into the flat run at ``j0`` at speed (clipping: more than
    ``lim.saturation_speed_fraction`` of the trace's typical high speed), False if it
    arrives at rest (a sled stopped by friction is not saturation)."""
    back = lim.saturation_lookback
    if j0 < back:
        return True  # flat from the start: the sled was outside the range when recording began
    v_in = (xv[j0] - xv[j0 - back]) / (tv[j0] - tv[j0 - back])
    return bool((v_in if upward else -v_in) > lim.saturation_speed_fraction * speed_ref)


def _mad_sigma(v: np.ndarray) -> float:
    v = v[np.isfinite(v)]
    if v.size == 0:
        return float("nan")
    return float(_MAD_NORMAL * np.median(np.abs(v - np.median(v))))


# ------------------------------------------------------------------------ contact location
def locate_contact(p: Prepared, s: AnalysisSettings, lim: AnalysisLimits = LIMITS) -> Pilot:
    """Pilot smoothing: the turning point (largest position) and the contact as the samples
    where the deceleration exceeds the friction level."""
    t, x, ok, dt = p.t, p.x, p.ok, p.dt
    kp = odd_window(max(lim.pilot_min_window, lim.pilot_duration / dt), lim.min_window)
    if int(ok.sum()) < lim.pilot_min_windows * kp:
        raise LabqcError(
            f"trace too short: {int(ok.sum())} valid samples; at least "
            f"{lim.pilot_min_windows * kp} are needed"
        )
    pil = smooth(t, x, kp, lim.pilot_order, valid=ok, max_gap=s.max_gap)
    xs_p = np.where(np.isfinite(pil.x), pil.x, -np.inf)
    i_pk = int(np.argmax(xs_p))
    n = t.size
    if i_pk >= n - kp:
        raise LabqcError(
            "no rebound found: the position increases until the end of the trace "
            f"(t={t[-1]:.6g} s); the record must include the rebound and a free run after it"
        )
    if i_pk <= kp:
        raise LabqcError(
            "no contact found: the position is largest at the start of the trace and only "
            "decreases (is the position increasing toward the specimen? flip its sign)"
        )
    a_p = -pil.d2x
    # noise of the pilot deceleration from the position noise, itself from the pilot's
    # residuals (robust MAD; the residual of a white-noise sample has variance
    # σ²·(1 − h), h = ‖w₀‖² the centre weight)
    g0 = noise_gain(kp, lim.pilot_order, 0)
    sig_x0 = _mad_sigma((x - pil.x)[ok]) / math.sqrt(1.0 - g0 * g0)
    sig_ap = max(sig_x0 * noise_gain(kp, lim.pilot_order, 2) / dt ** 2, lim.position_floor)
    peak_a = float(a_p[i_pk])
    if not peak_a > lim.contact_sigma * sig_ap:
        raise LabqcError(
            "no contact found: the deceleration at the turning point "
            f"({peak_a:.3g} m/s²) is less than {lim.contact_sigma:g}x its noise "
            f"({sig_ap:.2g} m/s²): either the sled stopped without an impact, or the impact "
            f"is too weak to be resolved (a slow impact where rail friction dominates: "
            f"raise V)"
        )
    thr = max(lim.contact_level_sigma * sig_ap, lim.contact_level_fraction * peak_a)
    i_on_r = i_pk
    while i_on_r > 0 and a_p[i_on_r - 1] > thr:
        i_on_r -= 1
    i_sep_r = i_pk
    while i_sep_r < n - 1 and a_p[i_sep_r + 1] > thr:
        i_sep_r += 1
    guard = (kp - 1) // 2 + lim.guard_samples
    if i_on_r - guard < 1:
        raise LabqcError(
            "trace too short before contact: the contact starts at the beginning of the "
            "record; a free run before contact is needed to measure V"
        )
    return Pilot(window=kp, smoothed=pil, a=a_p, i_peak=i_pk, sigma_x=sig_x0, sigma_a=sig_ap,
                 peak_a=peak_a, i_onset=i_on_r, i_separation=i_sep_r, guard=guard)


# ---------------------------------------------------------------------- free run before
def free_run_before(p: Prepared, pl: Pilot, s: AnalysisSettings, rig: RigParams,
                    lim: AnalysisLimits = LIMITS) -> Approach:
    """The free run before contact: back from the contact while the pilot deceleration stays
    at the friction level and the sled keeps its speed (a launch phase or the sled at rest
    before it are excluded); a least-squares quadratic gives the friction, the noise and
    (at the onset) V."""
    t, x, ok = p.t, p.x, p.ok
    a_p, sig_ap, peak_a, pil = pl.a, pl.sigma_a, pl.peak_a, pl.smoothed
    half_p = (pl.window - 1) // 2
    tol_free = max(lim.free_level_sigma * sig_ap, lim.free_level_fraction * peak_a)
    i_end = pl.i_onset - pl.guard
    seg = a_p[max(i_end - lim.free_median_samples, 0):i_end + 1]
    base_free = float(np.nanmedian(seg))
    if not peak_a - base_free > lim.contact_sigma * sig_ap:
        raise LabqcError(
            "no contact found: the deceleration at the turning point "
            f"({peak_a:.3g} m/s²) is within the noise of the free-run level "
            f"({base_free:.3g} ± {sig_ap:.2g} m/s²)"
        )
    v_end = float(pil.dx[i_end])
    i_fr0 = i_end
    while (i_fr0 > 0 and abs(a_p[i_fr0 - 1] - base_free) <= tol_free
           and pil.dx[i_fr0 - 1] >= lim.free_speed_fraction * v_end):
        i_fr0 -= 1
    if i_fr0 > 0:  # skip the samples the pilot window mixes with the launch
        i_fr0 = min(i_fr0 + half_p, i_end)
    pre_idx = i_fr0 + np.flatnonzero(ok[i_fr0: i_end + 1])
    if pre_idx.size < s.min_free_samples:
        raise LabqcError(
            f"trace too short before contact: {pre_idx.size} valid samples of free run, "
            f"at least {s.min_free_samples} are needed to measure V and the friction"
        )
    warnings: list[str] = []
    friction_fixed = pre_idx.size < lim.friction_measure_factor * s.min_free_samples
    accel_prior = None
    if friction_fixed:
        if rig.friction_force is not None and rig.M:
            accel_prior = -rig.friction_force / rig.M
        else:
            accel_prior = 0.0
        warnings.append(
            f"free run before contact short ({pre_idx.size} samples): friction not measured, "
            f"{'calibrated friction' if accel_prior else 'zero friction'} assumed"
        )
    pre = fit_free_run(t[pre_idx], x[pre_idx], t_ref=float(t[pre_idx[-1]]),
                       acceleration=accel_prior)
    # the contact starts where the trace falls below the free run for good; the free run is
    # refitted without the samples near it
    i_on_r = pl.i_onset
    for _ in range(lim.refit_passes):
        i_dep = _first_departure(t, x, ok, pre, int(pre_idx[-1]) + 1, pl.i_peak, +1, lim)
        if i_dep is None:
            break
        i_on_r = i_dep
        new_idx = i_fr0 + np.flatnonzero(
            ok[i_fr0: max(i_dep - lim.departure_exclude_before, i_fr0)])
        if new_idx.size < s.min_free_samples or np.array_equal(new_idx, pre_idx):
            break
        pre_idx = new_idx
        pre = fit_free_run(t[pre_idx], x[pre_idx], t_ref=float(t[pre_idx[-1]]),
                           acceleration=accel_prior)
    if pre.velocity(pre.t_last) <= 0:
        raise LabqcError(
            "the sled does not approach the specimen before the turning point (velocity "
            f"{pre.velocity(pre.t_last):.3g} m/s); the position must increase toward the "
            "specimen (check the calibration sign)"
        )
    sigma_x = max(pre.sigma, lim.position_floor)
    # a constant-deceleration run leaves only the noise (measured locally by the pilot)
    quadratic = bool(pre.sigma <= lim.free_run_noise_factor * pl.sigma_x + lim.free_run_slack)
    if not quadratic:
        warnings.append(
            f"the free run before contact is not a constant-deceleration motion (residual "
            f"{pre.sigma:.2g} m vs noise {pl.sigma_x:.2g} m): launch phase included? crop "
            f"with t_start"
        )
    friction = -pre.acceleration
    friction_std = pre.acceleration_std if not pre.fixed_curvature else float("nan")
    return Approach(fit=pre, idx=pre_idx, i_start=i_fr0, i_onset=i_on_r,
                    friction_fixed=friction_fixed, accel_prior=accel_prior, tol_free=tol_free,
                    sigma_x=sigma_x, friction=friction, friction_std=friction_std,
                    checks={"free_run_quadratic": quadratic}, warnings=tuple(warnings))


# --------------------------------------------------------------------------- contact onset
def contact_onset(p: Prepared, pl: Pilot, ap: Approach, s: AnalysisSettings, rig: RigParams,
                  lim: AnalysisLimits = LIMITS) -> Onset:
    """Contact onset: where the free run crosses the surface reference (settings, else the
    rig's), else a joint fit of the free run and a power-law departure."""
    t, x, ok, dt = p.t, p.x, p.ok, p.dt
    pil, i_pk, i_on_r, pre = pl.smoothed, pl.i_peak, ap.i_onset, ap.fit
    x_pk = float(pil.x[i_pk])
    surface = s.surface_position if s.surface_position is not None else rig.surface_position
    warnings: list[str] = []
    checks: dict[str, bool] = {}
    x_s_r = float(pil.x[i_on_r])
    frac_level = x_s_r + s.onset_fraction * (x_pk - x_s_r)
    i_win = i_on_r
    while i_win < i_pk and pil.x[i_win] < frac_level:
        i_win += 1
    sel = ap.i_start + np.flatnonzero(ok[ap.i_start: i_win + 1])
    search = _onset_search(t, x, pre, i_on_r, i_win, ap.i_start, p.dt, lim)

    def departure(idx, p_bounds=lim.onset_p_bounds):
        return fit_departure(t[idx], x[idx], float(t[i_on_r]), 1, t_ref=float(t[i_on_r]),
                             acceleration=ap.accel_prior, n_terms=lim.onset_terms,
                             p_bounds=p_bounds, search=search)

    try:
        dep_on = departure(sel)
    except LabqcError:
        dep_on = None
    if surface is not None:
        t0 = _crossing(pre, float(surface), float(t[i_on_r]), float(t[i_pk]))
        if t0 is None:
            raise LabqcError(
                f"surface reference {surface:.6g} m is not crossed by the approach (free-run "
                f"positions {pre.position(pre.t_first):.6g}..{x_pk:.6g} m); check the "
                f"calibration's surface position"
            )
        x_s = float(surface)
        method = "surface reference"
        t0_std = float(abs(pre.position_std(t0) / max(pre.velocity(t0), lim.position_floor)))
        if dep_on is not None:
            tol = lim.surface_sigma * dep_on.t_dep_std + lim.surface_samples * dt
            checks["surface_consistent"] = bool(abs(t0 - dep_on.t_dep) <= tol)
            if not checks["surface_consistent"]:
                warnings.append(
                    f"the surface reference puts the onset at t={t0:.6g} s but the trace "
                    f"departs from the free run at t={dep_on.t_dep:.6g} s "
                    f"(± {dep_on.t_dep_std:.2g} s): check the surface position"
                )
    else:
        if dep_on is None:
            raise LabqcError("contact onset could not be fitted: too few samples in the loading")
        t0 = dep_on.t_dep
        # statistical part from the fit, plus the model error of the power-law departure:
        # a floor measured on synthetic Hertz / Hunt–Crossley traces and the change of t0
        # when the fit stops earlier in the loading (a departure law that does not hold
        # over the whole window moves t0 with the window; the fit statistics cannot see it)
        sens = 0.0
        i_alt = i_on_r
        alt_level = x_s_r + lim.onset_sensitivity_fraction * (frac_level - x_s_r)
        while i_alt < i_win and pil.x[i_alt] < alt_level:
            i_alt += 1
        sel_alt = ap.i_start + np.flatnonzero(ok[ap.i_start: i_alt + 1])
        if sel_alt.size < sel.size:
            try:
                sens = _nested_excess(departure(sel_alt), dep_on)
            except LabqcError:
                sens = 0.0
        # ... and the change of t0 when the exponent is held at the instantaneous-elastic
        # value: p and t0 trade off (a deep, soft contact sampled fast fitted p ~ 3.8 with
        # t0 1 ms early, u_max +3 % at 0.7 % stated); a law that creeps at once (SRKV with
        # gamma -> 1) really departs from p = 3.5, and then this term is conservative
        sens_p = 0.0
        if abs(dep_on.p - lim.onset_elastic_p) > 0.02:
            try:
                el = departure(sel, (lim.onset_elastic_p - 0.01, lim.onset_elastic_p + 0.01))
                # the exponent lies between the two: t0 rectangular between them (std
                # half-width / sqrt(3))
                sens_p = _nested_excess(dep_on, el) / (2.0 * math.sqrt(3.0))
            except LabqcError:
                sens_p = 0.0
        t0_std = math.sqrt(dep_on.t_dep_std ** 2 + (lim.onset_model_error * dt) ** 2
                           + sens ** 2 + sens_p ** 2)
        x_s = float(pre.position(t0))
        method = "departure fit"
        if t0_std > lim.onset_warn_samples * dt:
            warnings.append(
                f"contact onset uncertain by {t0_std / dt:.2g} samples without a surface "
                f"reference (u_max uncertain by about {pre.velocity(t0) * t0_std:.2g} m); "
                f"give the surface position for the calibrated accuracy"
            )
    return Onset(t0=t0, t0_std=t0_std, x_s=x_s, method=method, fit=dep_on,
                 V=float(pre.velocity(t0)), V_std=pre.velocity_std(t0), checks=checks,
                 warnings=tuple(warnings))


def _nested_excess(wide, narrow) -> float:
    """|t_dep difference| of two nested departure fits beyond what the noise alone gives.

    ``wide`` is the less constrained fit (fewer samples, or a free exponent), ``narrow`` the
    more constrained one: from the noise alone their difference has the variance
    var_wide - var_narrow; only the excess is model error [s]."""
    excess = ((wide.t_dep - narrow.t_dep) ** 2
              - max(wide.t_dep_std ** 2 - narrow.t_dep_std ** 2, 0.0))
    return math.sqrt(max(excess, 0.0))


def _onset_search(t, x, pre: FreeRunFit, i_dep: int, i_win: int, i_start: int, dt: float,
                  lim: AnalysisLimits = LIMITS) -> float:
    """Half-width [samples] of the onset fit's grid search around the first departure.

    The first departure (the trace ``departure_sigma`` σ below the free run) lags the onset:
    a deviation c·s^p that reaches D at the end of the fitted loading (s_end after the onset)
    exceeds kσ from s = s_end·(kσ/D)^(1/p) on. With the largest admissible p that lag bounds
    the search; for a soft, long contact sampled fast it is tens of samples (9 ms, 47 samples
    at 5 kHz for a 60 ms loading), beyond the default 8, where the fit settled at the lower
    p bound 2-4 ms late. Never further back than the free run's start."""
    default = 8.0
    if i_win <= i_dep:
        return default
    D = float(pre.position(t[i_win]) - x[i_win])
    k_sig = lim.departure_sigma * max(pre.sigma, lim.position_floor)
    if not (math.isfinite(D) and D > k_sig):
        return default
    r = (k_sig / D) ** (1.0 / lim.onset_p_bounds[1])
    span = (float(t[i_win]) - float(t[i_dep])) / dt
    lag = span * r / (1.0 - r) + lim.departure_run
    return float(min(max(default, lag), max(i_dep - i_start, default)))


# ---------------------------------------------------------------------------------- rebound
def rebound(p: Prepared, pl: Pilot, ap: Approach, on: Onset, s: AnalysisSettings,
            lim: AnalysisLimits = LIMITS) -> Rebound:
    """The free run after the rebound (curvature = the friction) and the separation, where
    the trace departs from it (backward in time); its velocity there is v_final."""
    t, x, ok, dt = p.t, p.x, p.ok, p.dt
    pil, a_p, i_pk, kp = pl.smoothed, pl.a, pl.i_peak, pl.window
    n = t.size
    half_p = (kp - 1) // 2
    x_s = on.x_s
    i_sep_r = pl.i_separation
    post_start = i_sep_r + pl.guard
    if post_start >= n - s.min_free_samples:
        raise LabqcError(
            f"trace too short after rebound: {max(n - post_start, 0)} samples of free run "
            f"after separation, at least {s.min_free_samples} are needed to measure v_final"
        )
    v_p = pil.dx
    # a second impact: the sled comes back to the specimen surface after leaving it
    below = np.flatnonzero(pil.x[post_start:] < x_s)
    again = (below[0] + np.flatnonzero(pil.x[post_start + below[0]:] >= x_s)
             if below.size else np.array([], int))
    post_a = a_p[post_start:]
    post_base = float(np.nanmedian(post_a[:lim.free_median_samples]))
    off = np.abs(post_a - post_base) > ap.tol_free
    # a pilot separation a sample or two early leaves the contact's tail at the start of
    # the rebound: the free run starts where the deceleration first settles, and only a
    # departure after that is a disturbance
    settled = int(np.argmin(off)) if (~off).any() else 0
    if settled and post_start + settled < n - s.min_free_samples:
        post_start += settled
        post_a = post_a[settled:]
        off = off[settled:]
    hit = np.flatnonzero(off)
    if again.size:
        j = post_start + int(min(hit[0] if hit.size else n, again[0]))
        raise LabqcError(
            f"second impact after the rebound: the sled is disturbed at t={t[j]:.6g} s and "
            f"hits the specimen again at t={t[post_start + again[0]]:.6g} s; analyse the "
            f"first impact only with t_end={t[max(j - kp, 0)]:.6g}"
        )
    v_reb = -float(np.nanmedian(v_p[post_start:post_start + s.min_free_samples]))
    if not v_reb > 0:
        raise LabqcError(
            "no rebound found: the sled does not move away from the specimen after the "
            "turning point (it stays in contact until the end of the record)"
        )
    warnings: list[str] = []
    post_end = n
    if hit.size:  # another disturbance (a hit far from the specimen): the free run ends
        post_end = max(post_start + int(hit[0]) - half_p, post_start)
        warnings.append(f"the sled is disturbed at t={t[post_start + hit[0]]:.6g} s after "
                        f"the rebound; the free run after rebound ends there")
    slow = np.flatnonzero(-v_p[post_start:post_end] < lim.rebound_stop_fraction * v_reb)
    if slow.size:
        post_end = post_start + int(slow[0])
        warnings.append(f"the sled nearly stops at t={t[post_end - 1]:.6g} s; "
                        f"the free run after rebound ends there")
    post_idx = post_start + np.flatnonzero(ok[post_start:post_end])
    if post_idx.size < s.min_free_samples:
        raise LabqcError(
            f"trace too short after rebound: {post_idx.size} valid samples of free run, at "
            f"least {s.min_free_samples} are needed to measure v_final"
        )
    post_accel = ap.friction  # friction opposes the (negative) rebound motion: d²x/dt² = +d
    post = fit_free_run(t[post_idx], x[post_idx], t_ref=float(t[post_idx[0]]),
                        acceleration=post_accel)
    for _ in range(lim.refit_passes):
        i_dep = _first_departure(t, x, ok, post, int(post_idx[0]) - 1, i_pk, -1, lim)
        if i_dep is None:
            break
        i_sep_r = i_dep
        first = i_dep + lim.departure_exclude_after
        new_idx = first + np.flatnonzero(ok[first:post_end])
        if new_idx.size < s.min_free_samples or np.array_equal(new_idx, post_idx):
            break
        post_idx = new_idx
        post = fit_free_run(t[post_idx], x[post_idx], t_ref=float(t[post_idx[0]]),
                            acceleration=post_accel)
    friction_after = None
    if post_idx.size >= lim.friction_measure_factor * s.min_free_samples:
        post_free = fit_free_run(t[post_idx], x[post_idx], t_ref=float(t[post_idx[0]]))
        friction_after = float(post_free.acceleration)

    # separation: where the trace departs (backward in time) from the rebound free run
    x_pk = float(pil.x[i_pk])
    x_sep_r = float(pil.x[i_sep_r])
    level = x_sep_r + s.separation_fraction * (x_pk - x_sep_r)
    i_w = i_sep_r
    while i_w > i_pk and pil.x[i_w] < level:
        i_w -= 1
    sel = i_w + np.flatnonzero(ok[i_w:post_end])
    t_sep = float(t[i_sep_r])
    t_sep_std = float(lim.separation_pilot_error * dt)
    try:
        dep_sep = fit_departure(t[sel], x[sel], float(t[i_sep_r]), -1,
                                t_ref=float(t[post_idx[0]]), acceleration=post_accel,
                                n_terms=lim.separation_terms,
                                p_bounds=lim.separation_p_bounds,
                                p_std=lim.separation_p_std)
        if t[i_pk] < dep_sep.t_dep < t[post_idx[-1]]:
            # fit statistics plus the model error of the power-law departure at
            # separation (synthetic viscoelastic traces)
            t_sep = dep_sep.t_dep
            t_sep_std = math.sqrt(dep_sep.t_dep_std ** 2
                                  + (lim.separation_model_error * dt) ** 2
                                  + (lim.separation_model_error_rel * (t_sep - on.t0)) ** 2)
            post_model = dep_sep.free
        else:
            dep_sep = None
            warnings.append("separation fit outside the rebound; pilot estimate used")
    except LabqcError:
        dep_sep = None
        warnings.append("separation could not be fitted; pilot estimate used")
    if dep_sep is None:
        post_model = post
    v_final = float(-post_model.velocity(t_sep))
    v_final_std = math.hypot(post.velocity_std(t_sep), abs(post_accel) * t_sep_std)
    if not ap.friction_fixed and np.isfinite(ap.friction_std):
        v_final_std = math.hypot(v_final_std, ap.friction_std * abs(post.t_ref - t_sep))
    return Rebound(fit=post, model=post_model, idx=post_idx, end=post_end, t_sep=t_sep,
                   t_sep_std=t_sep_std, v_final=v_final, v_final_std=v_final_std,
                   friction_after=friction_after, warnings=tuple(warnings))


def _first_departure(t, x, ok, fit: FreeRunFit, start: int, stop: int, direction: int,
                     lim: AnalysisLimits = LIMITS) -> int | None:
    """First sample, walking from ``start`` toward ``stop``, where the trace stays below the
    free-run model by more than ``lim.departure_sigma`` σ for ``lim.departure_run`` valid
    samples (the contact side of a departure)."""
    step = 1 if direction > 0 else -1
    limit = lim.departure_sigma * fit.sigma
    run = 0
    i = start
    while (i <= stop) if step > 0 else (i >= stop):
        if ok[i]:
            r = x[i] - float(fit.position(t[i]))
            run = run + 1 if r < -limit else 0
            if run == lim.departure_run:
                # the departure starts at the first of the samples
                j, cnt = i, 0
                while cnt < lim.departure_run - 1:
                    j -= step
                    if ok[j]:
                        cnt += 1
                return j
        i += step
    return None


def _crossing(fit: FreeRunFit, level: float, t_guess: float, t_max: float) -> float | None:
    """Time where the free-run quadratic reaches ``level`` (the root nearest ``t_guess``)."""
    b0, b1, b2 = fit.coef
    c = b0 - level
    if abs(b2) < 1e-300:  # a straight line (the root formula would divide by zero)
        roots = [-c / b1] if b1 != 0 else []
    else:
        disc = b1 * b1 - 4 * b2 * c
        if disc < 0:
            return None
        sq = math.sqrt(disc)
        roots = [(-b1 + sq) / (2 * b2), (-b1 - sq) / (2 * b2)]
    roots = [fit.t_ref + r for r in roots]
    # only crossings while approaching (positive velocity) and before the turning point
    roots = [r for r in roots if fit.velocity(r) > 0 and r <= t_max]
    if not roots:
        return None
    return min(roots, key=lambda r: abs(r - t_guess))


# -------------------------------------------------------------------------- smoothing window
def smoothing_window(p: Prepared, ap: Approach, on: Onset, rb: Rebound, s: AnalysisSettings,
                     lim: AnalysisLimits = LIMITS, features=None) -> Window:
    """The smoothing window: the user's, else the automatic choice on the a_max of every
    candidate window (:func:`labqc.signal.window.choose_window`). ``features``: the
    feature evaluator (default :func:`_features`; the tests record its calls)."""
    features = features or _features
    t, x, ok, dt = p.t, p.x, p.ok, p.dt
    t0, t_sep = on.t0, rb.t_sep
    k_max = odd_window(min(max((t_sep - t0) / dt * lim.window_contact_fraction,
                               lim.window_max_floor), lim.window_trace_fraction * ok.sum()),
                       lim.min_window)
    k_min = odd_window(s.order + lim.window_order_margin, lim.min_window)
    if s.window is not None:
        if s.window > ok.sum():
            raise LabqcError(
                f"window {s.window} is longer than the trace ({int(ok.sum())} valid samples)"
            )
        return Window(k=int(s.window), choice=None, rule="user")
    cand = candidate_windows(k_min, max(k_max, k_min))
    feats = [features(t, x, ok, k, s, t0, t_sep, on.x_s, lim=lim) for k in cand]
    sig = [ap.sigma_x * noise_gain(k, s.order, 2) / dt ** 2 for k in cand]
    choice = choose_window(cand, [f["a_max"] for f in feats], sig, s.order)
    return Window(k=choice.window, choice=choice, rule=choice.rule)


# -------------------------------------------------------------------------------- features
def window_features(p: Prepared, ap: Approach, on: Onset, rb: Rebound, w: Window,
                    s: AnalysisSettings, lim: AnalysisLimits = LIMITS,
                    features=None) -> WindowFeatures:
    """Features at the chosen window (with the arrays) and at the sensitivity windows k/f
    and k·f (odd, at least order + margin samples); ``features`` as in
    :func:`smoothing_window`."""
    features = features or _features
    t, x, ok = p.t, p.x, p.ok
    t0, t_sep, x_s, k_star = on.t0, rb.t_sep, on.x_s, w.k
    f0 = features(t, x, ok, k_star, s, t0, t_sep, x_s, ap.friction, arrays=True, lim=lim)
    k_lo = odd_window(k_star / s.sensitivity_factor, s.order + lim.window_order_margin)
    k_hi = min(odd_window(k_star * s.sensitivity_factor, lim.window_sensitivity_min),
               int(ok.sum()) // 2 * 2 - 1)
    sens: dict[str, dict[str, float]] = {}
    others = {}
    for kk in sorted({k_lo, k_hi} - {k_star}):
        try:
            others[kk] = features(t, x, ok, kk, s, t0, t_sep, x_s, lim=lim)
        except LabqcError:
            continue
    for key in ("u_max", "t_u", "a_max", "t_a"):
        sens[key] = {str(kk): float(ff[key]) for kk, ff in others.items()}
        sens[key][str(k_star)] = float(f0[key])
    return WindowFeatures(at=f0, others=others, sensitivity=sens)


def _features(t, x, ok, k, s: AnalysisSettings, t0, t_sep, x_s, friction=0.0,
              arrays=False, lim: AnalysisLimits = LIMITS) -> dict:
    """Window-dependent features from the smoothing at window ``k``."""
    sm = smooth(t, x, k, s.order, valid=ok, max_gap=s.max_gap)
    xs, v, a = sm.x, sm.dx, -sm.d2x
    inside = np.flatnonzero((t >= t0) & (t <= t_sep))
    if inside.size < lim.min_feature_samples:
        raise LabqcError(
            f"contact lasts {inside.size} samples: too short to analyse (sample faster)"
        )
    i0, i1 = int(inside[0]), int(inside[-1])
    seg = xs[i0:i1 + 1]
    i_u = i0 + int(np.nanargmax(seg))
    # t_u: zero crossing of the smoothed velocity next to the largest smoothed position
    t_u = float(t[i_u])
    j = None
    if i_u + 1 < t.size and v[i_u] > 0 >= v[i_u + 1]:
        j = i_u
    elif i_u > 0 and v[i_u - 1] > 0 >= v[i_u]:
        j = i_u - 1
    if j is not None:
        t_u = float(t[j] + v[j] * (t[j + 1] - t[j]) / (v[j] - v[j + 1]))
    i_n = j if j is not None and abs(t[j] - t_u) <= abs(t[j + 1] - t_u) else (
        j + 1 if j is not None else i_u)
    dtu = t_u - t[i_n]
    u_max = float(xs[i_n] + v[i_n] * dtu + 0.5 * sm.d2x[i_n] * dtu * dtu - x_s)
    i_a = i0 + int(np.nanargmax(a[i0:i1 + 1]))
    t_a, a_max = peak_parabola(t, a, i_a)
    out = {"u_max": u_max, "t_u": t_u - t0, "a_max": a_max, "t_a": t_a - t0}
    if arrays:  # the chosen window only: the candidate/sensitivity windows never report these
        # contact force per mass: the deceleration less the friction (which opposes v)
        fpm = a[i0:i1 + 1] - friction * np.sign(v[i0:i1 + 1])
        out["force_peak"] = float(np.nanmax(fpm))
        # HIC over the contact (deceleration with friction removed is not needed: a is what
        # an accelerometer on the sled would read)
        out["hic"] = hic(t[i0:i1 + 1], a[i0:i1 + 1])[0]
        m = max(k, lim.array_margin)
        lo, hi = max(i0 - m, 0), min(i1 + m + 1, t.size)
        out["t"] = t[lo:hi] - t0
        out["u"] = xs[lo:hi] - x_s
        out["v"] = v[lo:hi]
        out["a"] = a[lo:hi]
    return out


# --------------------------------------------------------------------------- uncertainties
def _a_max_bias(w: Window, spread: float) -> float:
    """The smoothing bias of a_max at the chosen window: the automatic choice's estimate
    beta * m_q(k) (the bias-noise balance it minimised), else the spread of a_max over the
    windows k/f and k*f (a user window, or the noise-target rule). The spread is the bias
    change over a factor f in window: about (f^q - 1) = 4 times the bias itself for q = 4
    at f = 1.5, which made the stated a_max uncertainty twice its actual scatter."""
    ch = w.choice
    if ch is None or ch.rule != "min-rmse" or not math.isfinite(ch.beta):
        return spread
    for k, _a, _s, bias, _r in ch.table:
        if k == w.k and math.isfinite(bias):
            return abs(bias)
    return spread


def _bias_order(order: int, deriv: int) -> int:
    """Power of the window length with which the smoothing bias of the ``deriv``-th
    derivative of a centred local polynomial of ``order`` grows: order + 1 − deriv when
    order − deriv is odd, order + 2 − deriv when even (the symmetric window cancels the next
    odd term); 4 for the value and the velocity of the default cubic."""
    return order + 1 - deriv if (order - deriv) % 2 else order + 2 - deriv


def _kernel_difference(k1: int, k2: int, order: int, deriv: int) -> float:
    """‖g(k1) − g(k2)‖ of the centred Savitzky–Golay coefficients of two windows (the
    shorter padded with zeros): the noise gain of the difference of the two estimates."""
    a, b = _savgol_unit(k1, order, deriv), _savgol_unit(k2, order, deriv)
    n = max(a.size, b.size)
    d = np.zeros(n)
    d[(n - a.size) // 2:(n - a.size) // 2 + a.size] += a
    d[(n - b.size) // 2:(n - b.size) // 2 + b.size] -= b
    return float(np.linalg.norm(d))


def _window_bias(f0: dict, others: dict, key: str, k: int, order: int, deriv: int,
                 noise_scale: float) -> float:
    """The smoothing bias of feature ``key`` at window k from its changes at the
    sensitivity windows k': each change less what the noise alone gives it (the same noise
    is already in the feature's noise term: σ·‖g(k') − g(k)‖·``noise_scale`` in the
    feature's unit), divided by |(k'/k)^q − 1|, the change of a bias growing as k^q
    (:func:`_bias_order`); the largest over k'. The raw largest change counted the noise
    twice and the bias up to (1.5^4 − 1) = 4 times: t_u and u_max with a surface reference
    rms z 0.61-0.80 on the coverage benchmark's tuning sets."""
    q = _bias_order(order, deriv)
    out = 0.0
    for kk, ff in others.items():
        v = ff.get(key, math.nan)
        if not np.isfinite(v) or kk == k:
            continue
        d = float(v - f0[key])
        nv = (noise_scale * _kernel_difference(int(kk), int(k), order, deriv)) ** 2
        out = max(out, math.sqrt(max(d * d - nv, 0.0)) / abs((kk / k) ** q - 1.0))
    return out


def uncertainties(p: Prepared, ap: Approach, on: Onset, rb: Rebound, w: Window,
                  wf: WindowFeatures, s: AnalysisSettings,
                  lim: AnalysisLimits = LIMITS) -> Uncertainties:
    """Standard uncertainties: noise propagated through the smoothing, sensitivity to the
    window, onset and separation uncertainty, time resolution."""
    dt, f0, others = p.dt, wf.at, wf.others

    def spread(key):
        vals = [ff[key] for ff in others.values() if np.isfinite(ff[key])]
        return max((abs(v - f0[key]) for v in vals), default=0.0)

    sig_a = ap.sigma_x * noise_gain(w.k, s.order, 2) / dt ** 2
    sig_u0 = ap.sigma_x * noise_gain(w.k, s.order, 0)
    # t_u is the zero crossing of the smoothed velocity: its noise is the velocity's noise
    # over the slope there (the deceleration at t_u). A flat 0.1-sample resolution term
    # instead was 3x the actual t_u error with a surface reference at 1.2 kHz (0.04
    # samples rms; the window spread covers it): rms z 0.32 there, now 0.70.
    a_tu = float(np.interp(f0["t_u"], f0["t"], f0["a"])) if "a" in f0 else math.nan
    slope_tu = math.isfinite(a_tu) and a_tu > 0  # a zero crossing with a slope
    sig_v = ap.sigma_x * noise_gain(w.k, s.order, 1) / dt
    sig_tu = sig_v / a_tu if slope_tu else lim.t_u_resolution * dt
    # the smoothing bias of u_max and t_u from their window sensitivity (_window_bias)
    bias_u = _window_bias(f0, others, "u_max", w.k, s.order, 0, ap.sigma_x)
    bias_tu = _window_bias(f0, others, "t_u", w.k, s.order, 1,
                           ap.sigma_x / (dt * a_tu) if slope_tu else 0.0)
    t0_std, x_s_std = on.t0_std, 0.0
    if on.method == "departure fit":  # the departure law's model error at the contact's scale
        t0_std = math.hypot(t0_std, lim.onset_model_error_rel * (rb.t_sep - on.t0))
        x_s_std = abs(on.V) * t0_std
    unc = {
        "V": on.V_std,
        "friction_decel": ap.friction_std,
        "u_max": math.sqrt(bias_u ** 2 + sig_u0 ** 2 + x_s_std ** 2),
        "t_u": math.sqrt(bias_tu ** 2 + t0_std ** 2 + sig_tu ** 2),
        "a_max": math.sqrt(_a_max_bias(w, spread("a_max")) ** 2 + sig_a ** 2),
        "t_a": math.sqrt(spread("t_a") ** 2 + t0_std ** 2
                         + (lim.t_a_resolution * dt) ** 2),
        "v_final": rb.v_final_std,
        "t_contact": math.hypot(t0_std, rb.t_sep_std),
    }
    # the onset's share, shared by the features measured from it (signed: a late onset
    # shortens every time from it and, without a surface reference, moves the surface
    # position x_s = x(t0) toward the specimen by V·δt0, lowering u_max by as much)
    onset = {"t_u": -t0_std, "t_a": -t0_std, "t_contact": -t0_std}
    if x_s_std > 0:
        onset["u_max"] = -x_s_std
    e = rb.v_final / on.V
    unc["restitution"] = abs(e) * math.hypot(unc["v_final"] / rb.v_final, on.V_std / on.V)
    unc["energy_return"] = 200.0 * abs(e) * unc["restitution"]  # d(100 e²) = 200 e de
    unc["peak_g"] = unc["a_max"] / STANDARD_GRAVITY
    return Uncertainties(values=unc, restitution=e, onset=onset)


def energies(ap: Approach, on: Onset, rb: Rebound, wf: WindowFeatures, un: Uncertainties,
             rig: RigParams) -> Energies:
    """Energies in, out, absorbed (rail friction work removed) and at the peak, and the peak
    contact force; they need the sled mass."""
    u_sep = float(rb.model.position(rb.t_sep) - on.x_s)
    M = rig.M
    if M is None:
        return Energies(None, None, None, None, None, u_separation=u_sep, uncertainty={},
                        warnings=("sled mass unknown (give the rig or M): energies and force "
                                  "not computed",))
    V, v_final, u_max = on.V, rb.v_final, float(wf.at["u_max"])
    e_in = 0.5 * M * V ** 2
    e_out = 0.5 * M * v_final ** 2
    f_fric = M * ap.friction
    return Energies(
        energy_in=e_in, energy_out=e_out,
        energy_absorbed=e_in - e_out - f_fric * (2.0 * u_max - u_sep),
        energy_at_peak=e_in - f_fric * u_max, force_max=M * float(wf.at["force_peak"]),
        u_separation=u_sep,
        uncertainty={"energy_absorbed": M * math.hypot(V * on.V_std,
                                                        v_final * un.values["v_final"]),
                     "force_max": M * un.values["a_max"]},
        warnings=())


# ------------------------------------------------------------------------------ checks
def validity_checks(p: Prepared, ap: Approach, on: Onset, rb: Rebound, wf: WindowFeatures,
                    rig: RigParams, lim: AnalysisLimits = LIMITS) -> Checks:
    """Checks of the result's validity (friction, Hertz range, rebound, resolution) and of
    its scales: wrong time/position units give a self-consistent but absurd result, so the
    scales no sled impact rig can produce are flagged."""
    dt, friction, t0, t_sep, V = p.dt, ap.friction, on.t0, rb.t_sep, on.V
    u_max, a_max = float(wf.at["u_max"]), float(wf.at["a_max"])
    checks: dict[str, bool] = {}
    warnings: list[str] = []
    checks["friction_small"] = bool(abs(friction) <= lim.friction_fraction * a_max)
    if not checks["friction_small"]:
        warnings.append(f"rail friction ({friction:.3g} m/s²) exceeds "
                        f"{100 * lim.friction_fraction:g} % of the peak deceleration: raise V")
    if rig.R:
        checks["small_penetration"] = bool(u_max / rig.R <= lim.max_penetration_ratio)
        if not checks["small_penetration"]:
            # the exact sphere holds beyond the Hertz range; small strain does not
            why = ("large penetration, outside small-strain linear viscoelasticity"
                   if rig.profile == "sphere" else "outside the Hertz range")
            warnings.append(f"u_max/R = {u_max / rig.R:.3g} > {lim.max_penetration_ratio:g}: "
                            f"{why}")
    checks["rebound"] = bool(rb.v_final > 0)
    checks["contact_resolved"] = bool((t_sep - t0) / dt >= lim.min_contact_samples)
    if not checks["contact_resolved"]:
        warnings.append(f"contact lasts only {(t_sep - t0) / dt:.1f} samples: sample faster")
    scale_notes = []
    if 1.0 / dt < lim.min_sample_rate:
        scale_notes.append(f"sample rate {1.0 / dt:.3g} Hz is implausibly low for an impact "
                           f"record (< {lim.min_sample_rate:g} Hz): are the times in ms "
                           f"(time_ms header or --time-unit ms)?")
    v_lo, v_hi = lim.v_plausible
    if not v_lo <= V <= v_hi:
        scale_notes.append(f"impact velocity {V:.3g} m/s is outside the plausible "
                           f"{v_lo:g}..{v_hi:g} m/s of a sled impact: "
                           f"check the time and position units")
    if t_sep - t0 > lim.max_contact_time:
        scale_notes.append(f"contact time {t_sep - t0:.3g} s exceeds "
                           f"{lim.max_contact_time:g} s: check the time unit")
    checks["plausible_scales"] = not scale_notes
    warnings.extend(scale_notes)
    return Checks(checks=checks, warnings=tuple(warnings))
