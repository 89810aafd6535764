"""Impact kinematics from one laser trace: V, contact, u_ve, t_u, a_ve, t_a, v_final, measures.

The method is described in ``docs/analysis.md``. In short:

1. *Prepare*: crop, mark spikes and out-of-range samples invalid, refuse saturation, long
   gaps (NaN runs, sensor errors) and traces too short for the analysis.
2. *Locate*: a pilot local-quadratic smoothing finds the turning point (maximum position)
   and the contact as the samples where the deceleration exceeds the friction level.
3. *Free run before contact*: a least-squares quadratic gives the rail-friction
   deceleration, the position noise and V (the velocity at contact onset).
4. *Contact onset*: where the free run crosses the surface reference (calibration or
   argument), else a joint fit of the free run and a power-law departure.
5. *Free run after rebound* (curvature = friction): its velocity extrapolated back to the
   separation time (where the trace departs from it) is v_final.
6. *Features* from the local-polynomial smoothing at the automatic (or user) window, and
   their sensitivity to the window as uncertainty.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from labqc.errors import LabqcError
from labqc.signal.features import (
    STANDARD_GRAVITY,
    FreeRunFit,
    fit_departure,
    fit_free_run,
    hic,
    peak_parabola,
)
from labqc.signal.smoothing import find_gaps, noise_gain, smooth
from labqc.signal.window import candidate_windows, choose_window, odd_window

#: Plausibility limits of an impact record (outside them: ``checks["plausible_scales"]``
#: false and a warning naming the likely unit error).
MIN_SAMPLE_RATE = 100.0  # Hz
V_PLAUSIBLE = (1e-3, 20.0)  # m/s
MAX_CONTACT_TIME = 5.0  # s

__all__ = ["RigParams", "AnalysisSettings", "ImpactKinematics", "analyse_impact",
           "apply_sensor_calibration"]

#: Running-median length [samples] of the spike / sensor-error filter.
_SPIKE_FILTER = 15
#: Threshold of the small-spike filter, in robust noise deviations of the second difference.
_SPIKE_SIGMA = 12.0

#: Feature keys of the contract (``labqc analyse --json``), in print order.
CONTRACT_KEYS = ("V", "u_max", "t_u", "a_max", "t_a", "v_final", "t_contact", "restitution",
                 "energy_return", "peak_g")


@dataclass(frozen=True)
class RigParams:
    """The rig values the analysis uses (all optional).

    Attributes
    ----------
    M : float or None
        Sled mass [kg] (energies, forces).
    R : float or None
        Impactor radius [m] (validity check u/R).
    friction_force : float or None
        Calibrated rail friction [N]; used only when the free run is too short to measure it.
    surface_position : float or None
        Calibrated position of the specimen surface [m] (sets the contact onset).
    position_range : (float, float) or None
        Calibrated positions [m] of the two ends of the sensor's output (measuring range
        with its reserve); samples outside are sensor errors, samples at the ends saturation.
    source : str or None
        Where the values come from (calibration file, options).
    """

    M: float | None = None
    R: float | None = None
    friction_force: float | None = None
    surface_position: float | None = None
    position_range: tuple[float, float] | None = None
    source: str | None = None

    @classmethod
    def from_calibration(cls, cal, source: str | None = None) -> RigParams:
        """Take M, R, friction, surface position and range from a ``RigCalibration``.

        The calibration object is read by attribute (``M``, ``R``, ``friction_force``,
        ``sensor.surface_position``, ``sensor.measuring_range``, ``sensor.to_position``);
        missing attributes are left None.
        """
        sensor = getattr(cal, "sensor", None)
        rng = None
        mr = getattr(sensor, "measuring_range", None)
        to_pos = getattr(sensor, "to_position", None)
        if mr is not None and callable(to_pos):
            try:
                # the range with the sensor's reserve on both sides (ILD: -1 %..101 % of MR)
                ends = sorted((float(to_pos(-0.01 * float(mr))),
                               float(to_pos(1.01 * float(mr)))))
                rng = (ends[0], ends[1])
            except Exception:  # calibration semantics we do not know: no range check
                rng = None
        return cls(M=_opt_float(getattr(cal, "M", None)), R=_opt_float(getattr(cal, "R", None)),
                   friction_force=_opt_float(getattr(cal, "friction_force", None)),
                   surface_position=_opt_float(getattr(sensor, "surface_position", None)),
                   position_range=rng,
                   source=source or str(getattr(cal, "source", None) or "calibration"))


def _opt_float(v):
    return None if v is None else float(v)


@dataclass(frozen=True)
class AnalysisSettings:
    """Settings of :func:`analyse_impact` (recorded in the provenance).

    Attributes
    ----------
    window : int or None
        Smoothing window [samples, odd]; None chooses it automatically. A user window wins.
    order : int
        Polynomial order of the local fits (default 3).
    max_gap : int
        Longest bridgeable gap [samples].
    surface_position : float or None
        Surface reference [m]; overrides the rig's.
    t_start, t_end : float or None
        Crop the trace to this time span [s] before analysis.
    spike_threshold : float
        A sample further than this [m] from the median of its 5 neighbours is a sensor
        error (marked invalid).
    saturation_run : int
        The maximum position held for this many samples means saturation.
    onset_fraction : float
        The onset fit (free run + two-term power-law departure) uses the loading up to
        this fraction of the maximum penetration.
    separation_fraction : float
        The separation fit (one-term departure from the rebound free run) uses the
        unloading from this fraction of the penetration range down to separation.
    min_free_samples : int
        Fewest samples of free run before contact and after rebound.
    sensitivity_factor : float
        Windows k/f and k·f around the chosen k give each feature's smoothing sensitivity.
    """

    window: int | None = None
    order: int = 3
    max_gap: int = 3
    surface_position: float | None = None
    t_start: float | None = None
    t_end: float | None = None
    spike_threshold: float = 1e-3
    saturation_run: int = 4
    onset_fraction: float = 0.9
    separation_fraction: float = 0.7
    min_free_samples: int = 10
    sensitivity_factor: float = 1.5


@dataclass(frozen=True, eq=False)
class ImpactKinematics:
    """Kinematics and measures of one impact. SI units; times from contact onset.

    Scalars (value; its standard uncertainty in ``uncertainty[name]``):

    * ``V`` [m/s] impact velocity at onset; ``friction_decel`` [m/s²] rail friction.
    * ``u_max`` [m] maximum penetration u_ve at ``t_u`` [s].
    * ``a_max`` [m/s²] maximum deceleration a_ve (sled, friction included) at ``t_a`` [s].
    * ``v_final`` [m/s] rebound speed at separation, friction-corrected (positive).
    * ``t_contact`` [s] contact (dwell) time; ``u_separation`` [m] penetration at
      separation (residual indentation of a viscoelastic specimen).
    * ``restitution`` = Π_rest = v_final/V; ``energy_return`` [%] = 100·restitution²;
      ``peak_g`` [g] = a_max/g₀; ``rebound_height`` [m] = v_final²/(2g₀) (ISO 8307).
    * ``energy_in``, ``energy_out``, ``energy_absorbed``, ``energy_at_peak`` [J] and
      ``force_max`` [N]: need the mass (None without it).
    * ``hic`` head injury criterion of the deceleration (ASTM F355).

    Arrays ``t, u, v, a`` hold the smoothed penetration history over the contact with a
    margin (times from onset; u [m], v = du/dt [m/s], a = −d²u/dt² [m/s²]).
    """

    V: float
    friction_decel: float
    u_max: float
    t_u: float
    a_max: float
    t_a: float
    v_final: float
    t_contact: float
    u_separation: float
    restitution: float
    energy_return: float
    peak_g: float
    rebound_height: float
    hic: float
    energy_in: float | None
    energy_out: float | None
    energy_absorbed: float | None
    energy_at_peak: float | None
    force_max: float | None
    uncertainty: dict[str, float]
    t_onset: float
    t_separation: float
    surface_position: float
    onset_method: str
    friction_decel_after: float | None
    noise: float
    window: int
    order: int
    window_auto: bool
    window_rule: str
    window_table: tuple
    sensitivity: dict[str, dict[str, float]]
    t: np.ndarray
    u: np.ndarray
    v: np.ndarray
    a: np.ndarray
    checks: dict[str, bool]
    warnings: tuple[str, ...]
    provenance: dict[str, Any] = field(default_factory=dict)

    @property
    def pi_rest(self) -> float:
        """Π_rest = v_final / V."""
        return self.restitution

    def summary(self) -> dict[str, Any]:
        """JSON-able dict: the contract keys, ``uncertainty``, ``smoothing`` and extras."""
        out: dict[str, Any] = {k: getattr(self, k) for k in CONTRACT_KEYS}
        out["uncertainty"] = {k: self.uncertainty.get(k) for k in CONTRACT_KEYS}
        extras = ("friction_decel", "u_separation", "rebound_height", "hic", "energy_in",
                  "energy_out", "energy_absorbed", "energy_at_peak", "force_max")
        for k in extras:
            out[k] = getattr(self, k)
            if k in self.uncertainty:
                out["uncertainty"][k] = self.uncertainty[k]
        out["pi"] = {"Pi_rest": self.restitution}
        out["smoothing"] = {"window": self.window, "order": self.order,
                            "window_s": self.window * self.provenance.get("dt", float("nan")),
                            "auto": self.window_auto, "rule": self.window_rule}
        out["contact"] = {"t_onset": self.t_onset, "t_separation": self.t_separation,
                          "surface_position": self.surface_position,
                          "onset_method": self.onset_method}
        out["noise"] = self.noise
        out["friction_decel_after"] = self.friction_decel_after
        out["checks"] = dict(self.checks)
        out["warnings"] = list(self.warnings)
        out["provenance"] = dict(self.provenance)
        return out


# ---------------------------------------------------------------------------- preparation

@dataclass
class _Prepared:
    t: np.ndarray
    x: np.ndarray
    ok: np.ndarray
    dt: float
    n_spikes: int
    n_out_of_range: int
    gaps: list


def _prepare(trace, s: AnalysisSettings, rig: RigParams) -> _Prepared:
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
    if idx.size >= _SPIKE_FILTER:
        from scipy.ndimage import median_filter

        # sensor error values and spikes: far from the running median of the valid samples
        # (runs of up to 7 bad samples; longer runs are caught as jumps below)
        xv = x[idx]
        med = median_filter(xv, size=_SPIKE_FILTER, mode="nearest")
        spk = np.abs(xv - med) > s.spike_threshold
        n_spk = int(spk.sum())
        ok[idx[spk]] = False
        cause[idx[spk]] = 2
        idx = np.flatnonzero(ok)
        # bursts of 1-3 samples below spike_threshold but far above the noise (a 0.2 mm
        # spike at the peak moved a_max by 15 %, one before the onset cut the free run)
        small = idx[_small_spikes(t[idx], x[idx])]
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
    speed_ref = float(np.percentile(speed, 95)) if speed.size else 0.0
    for which, xe in (("maximum", float(np.max(xv))), ("minimum", float(np.min(xv)))):
        at = np.isclose(xv, xe, rtol=0.0, atol=1e-12 * max(1.0, abs(xe)))
        run, j0 = _longest_run(at)
        if run >= s.saturation_run and _moving_into(tv, xv, j0, which == "maximum",
                                                    speed_ref):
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
        tol = 1e-3 * (hi - lo)
        xmax, xmin = float(np.max(xv)), float(np.min(xv))
        if xmax >= hi - tol or xmin <= lo + tol:
            raise LabqcError(
                f"saturation: the position reaches the end of the sensor's range "
                f"({xmin:.6g}..{xmax:.6g} m vs range {lo:.6g}..{hi:.6g} m incl. reserve)"
            )
    return _Prepared(t=t, x=x, ok=ok, dt=dt, n_spikes=n_spk, n_out_of_range=n_oor,
                     gaps=gaps)


def _small_spikes(tv: np.ndarray, xv: np.ndarray) -> np.ndarray:
    """Indices of short outlier bursts (1 to 3 samples) among the valid samples ``(tv, xv)``.

    The second divided difference of the samples (an acceleration, scaled to a position by
    the median step squared) is compared with its running median of 9, which follows the
    motion, steps of the acceleration at contact onset and separation included (a median
    keeps monotone runs and steps exactly). A burst of L samples offset by h leaves the
    residual template (h, -2h, h) for L = 1, (h, -h, -h, h) for L = 2 and
    (h, -h, 0, -h, h) for L = 3; a real motion does not alternate in sign like that. A burst
    is flagged where the least-squares template amplitude exceeds ``_SPIKE_SIGMA`` robust
    noise deviations of the residual and half the largest |median| (the peak deceleration:
    this floor keeps noise-free traces safe), the template explains at least 80 % of the
    residual's energy in its window, and the samples just outside it are quiet.
    """
    n = xv.size
    out = np.zeros(0, dtype=np.intp)
    if n < 13:
        return out
    from numpy.lib.stride_tricks import sliding_window_view
    from scipy.ndimage import median_filter

    h = np.diff(tv)
    slope = np.diff(xv) / h
    d2 = 2.0 * np.diff(slope) / (tv[2:] - tv[:-2]) * float(np.median(h)) ** 2
    med = median_filter(d2, size=9, mode="nearest")
    r = d2 - med
    sig = 1.4826 * float(np.median(np.abs(r - np.median(r))))
    thr = max(_SPIKE_SIGMA * sig, 0.5 * float(np.max(np.abs(med))))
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
        k = np.flatnonzero((fit > thr) & (res <= 0.2 * energy))
        k = k[(k >= 1) & (k + w < r.size)]
        quiet = (np.abs(r[k - 1]) < 0.5 * np.abs(amp[k])) & (
            np.abs(r[k + w]) < 0.5 * np.abs(amp[k]))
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


def _moving_into(tv: np.ndarray, xv: np.ndarray, j0: int, upward: bool,
                 speed_ref: float) -> bool:
    """True if the trace runs into the flat run at ``j0`` at speed (clipping: more than 5 %
    of the trace's typical high speed), False if it arrives at rest (a sled stopped by
    friction is not saturation)."""
    if j0 < 3:
        return True  # flat from the start: the sled was outside the range when recording began
    v_in = (xv[j0] - xv[j0 - 3]) / (tv[j0] - tv[j0 - 3])
    return bool((v_in if upward else -v_in) > 0.05 * speed_ref)


def _mad_sigma(v: np.ndarray) -> float:
    v = v[np.isfinite(v)]
    if v.size == 0:
        return float("nan")
    return float(1.4826 * np.median(np.abs(v - np.median(v))))


# ---------------------------------------------------------------------------- analysis

def analyse_impact(trace, rig=None, settings: AnalysisSettings | None = None,
                   **options) -> ImpactKinematics:
    """Analyse one impact trace.

    Parameters
    ----------
    trace : labqc.trace.Trace
        Calibrated sled position [m] (increasing toward the specimen) against time [s].
    rig : RigParams or RigCalibration, optional
        Rig values (mass, radius, friction, surface reference, measuring range). A
        ``RigCalibration`` is converted with :meth:`RigParams.from_calibration`.
    settings : AnalysisSettings, optional
        Analysis settings; keyword ``options`` override single fields (e.g. ``window=17``,
        ``surface_position=0.03``, ``M=6.28`` and ``R=0.025`` override the rig).

    Returns
    -------
    ImpactKinematics

    Raises
    ------
    LabqcError
        A trace that cannot be analysed, with the reason: too short, no contact, no
        rebound, sensor out of range / error codes, long gaps, saturation, second impact,
        wrong orientation, bad settings.
    """
    from labqc import __version__

    if rig is None:
        rig = RigParams()
    elif not isinstance(rig, RigParams):
        rig = RigParams.from_calibration(rig)
    rig_over = {k: options.pop(k) for k in ("M", "R", "friction_force") if k in options}
    rig_over = {k: v for k, v in rig_over.items() if v is not None}
    if rig_over:
        rig = RigParams(**{**asdict(rig), **rig_over})
    s = settings or AnalysisSettings()
    if options:
        unknown = set(options) - set(AnalysisSettings.__dataclass_fields__)
        if unknown:
            raise LabqcError(
                f"unknown analysis option(s) {sorted(unknown)}; allowed: "
                f"{sorted(AnalysisSettings.__dataclass_fields__)} and M, R, friction_force"
            )
        s = AnalysisSettings(**{**asdict(s), **options})
    _check_settings(s)
    warnings: list[str] = []
    checks: dict[str, bool] = {}

    p = _prepare(trace, s, rig)
    t, x, ok, dt = p.t, p.x, p.ok, p.dt
    if p.gaps:
        warnings.append(f"{len(p.gaps)} short gap(s) bridged (at most {s.max_gap} samples)")
    if p.n_spikes:
        warnings.append(f"{p.n_spikes} sensor error value(s)/spike(s) removed")
    if p.n_out_of_range:
        warnings.append(f"{p.n_out_of_range} sample(s) outside the measuring range removed")

    # --- pilot smoothing: locate turning point and contact
    kp = odd_window(max(7, 0.010 / dt), 5)
    if int(ok.sum()) < 3 * kp:
        raise LabqcError(
            f"trace too short: {int(ok.sum())} valid samples; at least {3 * kp} are needed"
        )
    pil = smooth(t, x, kp, 2, valid=ok, max_gap=s.max_gap)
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
    g0 = noise_gain(kp, 2, 0)
    sig_x0 = _mad_sigma((x - pil.x)[ok]) / math.sqrt(1.0 - g0 * g0)
    sig_ap = max(sig_x0 * noise_gain(kp, 2, 2) / dt ** 2, 1e-12)
    peak_a = float(a_p[i_pk])
    if not peak_a > 8.0 * sig_ap:
        raise LabqcError(
            "no contact found: the deceleration at the turning point "
            f"({peak_a:.3g} m/s²) is less than 8x its noise ({sig_ap:.2g} m/s²): either "
            f"the sled stopped without an impact, or the impact is too weak to be resolved "
            f"(a slow impact where rail friction dominates: raise V)"
        )
    thr = max(6.0 * sig_ap, 0.02 * peak_a)
    i_on_r = i_pk
    while i_on_r > 0 and a_p[i_on_r - 1] > thr:
        i_on_r -= 1
    i_sep_r = i_pk
    while i_sep_r < n - 1 and a_p[i_sep_r + 1] > thr:
        i_sep_r += 1
    guard = (kp - 1) // 2 + 2
    if i_on_r - guard < 1:
        raise LabqcError(
            "trace too short before contact: the contact starts at the beginning of the "
            "record; a free run before contact is needed to measure V"
        )

    # --- free run before contact: back from the contact while the pilot deceleration
    # stays at the friction level and the sled keeps its speed (a launch phase or the
    # sled at rest before it are excluded)
    half_p = (kp - 1) // 2
    tol_free = max(6.0 * sig_ap, 0.02 * peak_a)
    i_end = i_on_r - guard
    seg = a_p[max(i_end - 24, 0):i_end + 1]
    base_free = float(np.nanmedian(seg))
    if not peak_a - base_free > 8.0 * sig_ap:
        raise LabqcError(
            "no contact found: the deceleration at the turning point "
            f"({peak_a:.3g} m/s²) is within the noise of the free-run level "
            f"({base_free:.3g} ± {sig_ap:.2g} m/s²)"
        )
    v_end = float(pil.dx[i_end])
    i_fr0 = i_end
    while (i_fr0 > 0 and abs(a_p[i_fr0 - 1] - base_free) <= tol_free
           and pil.dx[i_fr0 - 1] >= 0.5 * v_end):
        i_fr0 -= 1
    if i_fr0 > 0:  # skip the samples the pilot window mixes with the launch
        i_fr0 = min(i_fr0 + half_p, i_end)
    pre_idx = i_fr0 + np.flatnonzero(ok[i_fr0: i_end + 1])
    if pre_idx.size < s.min_free_samples:
        raise LabqcError(
            f"trace too short before contact: {pre_idx.size} valid samples of free run, "
            f"at least {s.min_free_samples} are needed to measure V and the friction"
        )
    friction_fixed = pre_idx.size < 2 * s.min_free_samples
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
    # the contact starts where the trace falls below the free run for good (3 samples
    # beyond 4σ); the free run is refitted without the samples near it
    for _ in range(2):
        i_dep = _first_departure(t, x, ok, pre, int(pre_idx[-1]) + 1, i_pk, +1)
        if i_dep is None:
            break
        i_on_r = i_dep
        new_idx = i_fr0 + np.flatnonzero(ok[i_fr0: max(i_dep - 2, i_fr0)])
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
    sigma_x = max(pre.sigma, 1e-12)
    # a constant-deceleration run leaves only the noise (measured locally by the pilot)
    checks["free_run_quadratic"] = bool(pre.sigma <= 2.0 * sig_x0 + 1e-9)
    if not checks["free_run_quadratic"]:
        warnings.append(
            f"the free run before contact is not a constant-deceleration motion (residual "
            f"{pre.sigma:.2g} m vs noise {sig_x0:.2g} m): launch phase included? crop with "
            f"t_start"
        )
    friction = -pre.acceleration
    friction_std = pre.acceleration_std if not pre.fixed_curvature else float("nan")

    # --- contact onset and surface
    x_pk = float(pil.x[i_pk])
    surface = s.surface_position if s.surface_position is not None else rig.surface_position
    dep_on = None
    x_s_r = float(pil.x[i_on_r])
    frac_level = x_s_r + s.onset_fraction * (x_pk - x_s_r)
    i_win = i_on_r
    while i_win < i_pk and pil.x[i_win] < frac_level:
        i_win += 1
    sel = i_fr0 + np.flatnonzero(ok[i_fr0: i_win + 1])
    try:
        dep_on = fit_departure(t[sel], x[sel], float(t[i_on_r]), 1, t_ref=float(t[i_on_r]),
                               acceleration=accel_prior, n_terms=2)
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
        onset_method = "surface reference"
        t0_std = float(abs(pre.position_std(t0) / max(pre.velocity(t0), 1e-12)))
        if dep_on is not None:
            tol = 3.0 * dep_on.t_dep_std + 2.0 * dt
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
        # statistical part from the fit, plus the model error of the power-law departure
        # measured on synthetic Hertz / Hunt–Crossley traces (about half a sample)
        t0_std = math.hypot(dep_on.t_dep_std, 0.5 * dt)
        x_s = float(pre.position(t0))
        onset_method = "departure fit"
        if t0_std > 0.5 * dt:
            warnings.append(
                f"contact onset uncertain by {t0_std / dt:.2g} samples without a surface "
                f"reference (u_max uncertain by about {pre.velocity(t0) * t0_std:.2g} m); "
                f"give the surface position for the calibrated accuracy"
            )
    V = float(pre.velocity(t0))
    V_std = pre.velocity_std(t0)

    # --- rebound and free run after it
    post_start = i_sep_r + guard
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
    post_base = float(np.nanmedian(post_a[:24]))
    hit = np.flatnonzero(np.abs(post_a - post_base) > tol_free)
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
    post_end = n
    if hit.size:  # another disturbance (a hit far from the specimen): the free run ends
        post_end = max(post_start + int(hit[0]) - half_p, post_start)
        warnings.append(f"the sled is disturbed at t={t[post_start + hit[0]]:.6g} s after "
                        f"the rebound; the free run after rebound ends there")
    slow = np.flatnonzero(-v_p[post_start:post_end] < 0.2 * v_reb)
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
    post_accel = friction  # friction opposes the (negative) rebound motion: d²x/dt² = +d
    post = fit_free_run(t[post_idx], x[post_idx], t_ref=float(t[post_idx[0]]),
                        acceleration=post_accel)
    for _ in range(2):
        i_dep = _first_departure(t, x, ok, post, int(post_idx[0]) - 1, i_pk, -1)
        if i_dep is None:
            break
        i_sep_r = i_dep
        new_idx = (i_dep + 3) + np.flatnonzero(ok[i_dep + 3:post_end])
        if new_idx.size < s.min_free_samples or np.array_equal(new_idx, post_idx):
            break
        post_idx = new_idx
        post = fit_free_run(t[post_idx], x[post_idx], t_ref=float(t[post_idx[0]]),
                            acceleration=post_accel)
    friction_after = None
    if post_idx.size >= 2 * s.min_free_samples:
        post_free = fit_free_run(t[post_idx], x[post_idx], t_ref=float(t[post_idx[0]]))
        friction_after = float(post_free.acceleration)

    # separation: where the trace departs (backward in time) from the rebound free run
    x_sep_r = float(pil.x[i_sep_r])
    level = x_sep_r + s.separation_fraction * (x_pk - x_sep_r)
    i_w = i_sep_r
    while i_w > i_pk and pil.x[i_w] < level:
        i_w -= 1
    sel = i_w + np.flatnonzero(ok[i_w:post_end])
    t_sep = float(t[i_sep_r])
    t_sep_std = float(4.0 * dt)
    try:
        dep_sep = fit_departure(t[sel], x[sel], float(t[i_sep_r]), -1,
                                t_ref=float(t[post_idx[0]]), acceleration=post_accel,
                                n_terms=1)
        if t[i_pk] < dep_sep.t_dep < t[post_idx[-1]]:
            # fit statistics plus the model error of the power-law departure at
            # separation, about two samples on synthetic viscoelastic traces
            t_sep, t_sep_std = dep_sep.t_dep, math.hypot(dep_sep.t_dep_std, 2.0 * dt)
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
    if not friction_fixed and np.isfinite(friction_std):
        v_final_std = math.hypot(v_final_std, friction_std * abs(post.t_ref - t_sep))

    # --- smoothing window
    k_max = odd_window(min(max((t_sep - t0) / dt * 0.8, 7), 0.5 * ok.sum()), 5)
    k_min = odd_window(s.order + 2, 5)
    if s.window is not None:
        if s.window > ok.sum():
            raise LabqcError(
                f"window {s.window} is longer than the trace ({int(ok.sum())} valid samples)"
            )
        k_star = int(s.window)
        choice = None
        rule = "user"
    else:
        cand = candidate_windows(k_min, max(k_max, k_min))
        feats = [_features(t, x, ok, k, s, t0, t_sep, x_s) for k in cand]
        sig = [sigma_x * noise_gain(k, s.order, 2) / dt ** 2 for k in cand]
        choice = choose_window(cand, [f["a_max"] for f in feats], sig, s.order)
        k_star = choice.window
        rule = choice.rule

    f0 = _features(t, x, ok, k_star, s, t0, t_sep, x_s, friction, arrays=True)
    # sensitivity windows k/f and k·f (odd, smoothing: at least order + 2 samples)
    k_lo = odd_window(k_star / s.sensitivity_factor, s.order + 2)
    k_hi = min(odd_window(k_star * s.sensitivity_factor, 3), int(ok.sum()) // 2 * 2 - 1)
    sens: dict[str, dict[str, float]] = {}
    others = {}
    for kk in sorted({k_lo, k_hi} - {k_star}):
        try:
            others[kk] = _features(t, x, ok, kk, s, t0, t_sep, x_s)
        except LabqcError:
            continue
    for key in ("u_max", "t_u", "a_max", "t_a"):
        sens[key] = {str(kk): float(ff[key]) for kk, ff in others.items()}
        sens[key][str(k_star)] = float(f0[key])

    def spread(key):
        vals = [ff[key] for ff in others.values() if np.isfinite(ff[key])]
        return max((abs(v - f0[key]) for v in vals), default=0.0)

    sig_a = sigma_x * noise_gain(k_star, s.order, 2) / dt ** 2
    sig_u0 = sigma_x * noise_gain(k_star, s.order, 0)
    u_max = float(f0["u_max"])
    a_max = float(f0["a_max"])
    x_s_std = abs(V) * t0_std if onset_method == "departure fit" else 0.0
    unc = {
        "V": V_std,
        "friction_decel": friction_std,
        "u_max": math.sqrt(spread("u_max") ** 2 + sig_u0 ** 2 + x_s_std ** 2),
        "t_u": math.sqrt(spread("t_u") ** 2 + t0_std ** 2 + (0.1 * dt) ** 2),
        "a_max": math.sqrt(spread("a_max") ** 2 + sig_a ** 2),
        "t_a": math.sqrt(spread("t_a") ** 2 + t0_std ** 2 + (0.5 * dt) ** 2),
        "v_final": v_final_std,
        "t_contact": math.hypot(t0_std, t_sep_std),
    }
    e = v_final / V
    unc["restitution"] = abs(e) * math.hypot(unc["v_final"] / v_final, V_std / V)
    unc["energy_return"] = 200.0 * abs(e) * unc["restitution"]
    unc["peak_g"] = unc["a_max"] / STANDARD_GRAVITY

    u_sep = float(post_model.position(t_sep) - x_s)
    M = rig.M
    if M is not None:
        e_in = 0.5 * M * V ** 2
        e_out = 0.5 * M * v_final ** 2
        f_fric = M * friction
        e_abs = e_in - e_out - f_fric * (2.0 * u_max - u_sep)
        e_peak = e_in - f_fric * u_max
        force_max = M * float(f0["force_peak"])
        unc["energy_absorbed"] = M * math.hypot(V * V_std, v_final * unc["v_final"])
        unc["force_max"] = M * unc["a_max"]
    else:
        e_in = e_out = e_abs = e_peak = force_max = None
        warnings.append("sled mass unknown (give the rig or M): energies and force not computed")
    hic_val = float(f0["hic"])

    # --- validity checks
    checks["friction_small"] = bool(abs(friction) <= 0.05 * a_max)
    if not checks["friction_small"]:
        warnings.append(f"rail friction ({friction:.3g} m/s²) exceeds 5 % of the peak "
                        f"deceleration: raise V")
    if rig.R:
        checks["small_penetration"] = bool(u_max / rig.R <= 0.2)
        if not checks["small_penetration"]:
            warnings.append(f"u_max/R = {u_max / rig.R:.2f} > 0.2: outside the Hertz range")
    checks["rebound"] = bool(v_final > 0)
    checks["contact_resolved"] = bool((t_sep - t0) / dt >= 10)
    if not checks["contact_resolved"]:
        warnings.append(f"contact lasts only {(t_sep - t0) / dt:.1f} samples: sample faster")
    # wrong time/position units give a self-consistent but absurd result: flag the scales
    # no sled impact rig can produce
    scale_notes = []
    if 1.0 / dt < MIN_SAMPLE_RATE:
        scale_notes.append(f"sample rate {1.0 / dt:.3g} Hz is implausibly low for an impact "
                           f"record (< {MIN_SAMPLE_RATE:g} Hz): are the times in ms (time_ms "
                           f"header or --time-unit ms)?")
    if not V_PLAUSIBLE[0] <= V <= V_PLAUSIBLE[1]:
        scale_notes.append(f"impact velocity {V:.3g} m/s is outside the plausible "
                           f"{V_PLAUSIBLE[0]:g}..{V_PLAUSIBLE[1]:g} m/s of a sled impact: "
                           f"check the time and position units")
    if t_sep - t0 > MAX_CONTACT_TIME:
        scale_notes.append(f"contact time {t_sep - t0:.3g} s exceeds {MAX_CONTACT_TIME:g} s: "
                           f"check the time unit")
    checks["plausible_scales"] = not scale_notes
    warnings.extend(scale_notes)

    prov = {"software": "labqc", "version": __version__, "settings": asdict(s),
            "rig": asdict(rig), "dt": dt, "sample_rate": 1.0 / dt, "n_samples": int(t.size),
            "pilot_window": kp,
            "free_run_before": (float(t[pre_idx[0]]), float(t[pre_idx[-1]])),
            "free_run_after": (float(t[post_idx[0]]), float(t[post_idx[-1]])),
            "onset_fit": None if dep_on is None else {
                "t_onset": dep_on.t_dep, "t_onset_std": dep_on.t_dep_std, "p": dep_on.p},
            "trace_meta": _jsonable_meta(getattr(trace, "meta", {}))}
    if choice is not None:
        prov["window_beta"] = choice.beta

    return ImpactKinematics(
        V=V, friction_decel=float(friction), u_max=u_max, t_u=float(f0["t_u"]),
        a_max=a_max, t_a=float(f0["t_a"]), v_final=v_final, t_contact=float(t_sep - t0),
        u_separation=u_sep, restitution=float(e), energy_return=float(100.0 * e * e),
        peak_g=a_max / STANDARD_GRAVITY, rebound_height=v_final ** 2 / (2 * STANDARD_GRAVITY),
        hic=hic_val, energy_in=e_in, energy_out=e_out, energy_absorbed=e_abs,
        energy_at_peak=e_peak, force_max=force_max, uncertainty=unc, t_onset=float(t0),
        t_separation=float(t_sep), surface_position=x_s, onset_method=onset_method,
        friction_decel_after=friction_after, noise=float(sigma_x), window=int(k_star),
        order=int(s.order), window_auto=s.window is None, window_rule=rule,
        window_table=() if choice is None else choice.table, sensitivity=sens,
        t=f0["t"], u=f0["u"], v=f0["v"], a=f0["a"], checks=checks,
        warnings=tuple(warnings), provenance=prov,
    )


def _check_settings(s: AnalysisSettings) -> None:
    if s.window is not None and (int(s.window) != s.window or s.window < 3
                                 or s.window % 2 == 0):
        raise LabqcError(f"window must be an odd number of samples >= 3, got {s.window!r}")
    if not (isinstance(s.order, int) and 2 <= s.order <= 6):
        raise LabqcError(f"order must be an integer 2..6 (accelerations need order >= 2), "
                         f"got {s.order!r}")
    if s.window is not None and s.window <= s.order:
        raise LabqcError(f"window {s.window} must exceed the order {s.order}")
    for name in ("onset_fraction", "separation_fraction"):
        if not 0.3 <= getattr(s, name) <= 0.95:
            raise LabqcError(f"{name} must be within 0.3..0.95, got {getattr(s, name)}")
    if s.sensitivity_factor <= 1.0:
        raise LabqcError("sensitivity_factor must be > 1")
    if s.min_free_samples < 5:
        raise LabqcError("min_free_samples must be >= 5")
    if s.saturation_run < 2:
        raise LabqcError("saturation_run must be >= 2")


def _jsonable_meta(meta: dict) -> dict:
    """The trace's scalar provenance (source, sha256, specimen, lot, status...); nested
    groups (calibration text, events, raw fields) stay in the trace file."""
    return {str(k): v for k, v in (meta or {}).items()
            if isinstance(v, str | int | float | bool) or v is None}


def _first_departure(t, x, ok, fit: FreeRunFit, start: int, stop: int,
                     direction: int) -> int | None:
    """First sample, walking from ``start`` toward ``stop``, where the trace stays below the
    free-run model by more than 4σ for 3 valid samples (the contact side of a departure)."""
    step = 1 if direction > 0 else -1
    lim = 4.0 * fit.sigma
    run = 0
    i = start
    while (i <= stop) if step > 0 else (i >= stop):
        if ok[i]:
            r = x[i] - float(fit.position(t[i]))
            run = run + 1 if r < -lim else 0
            if run == 3:
                # the departure starts at the first of the three samples
                j, cnt = i, 0
                while cnt < 2:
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
    if abs(b2) < 1e-300:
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


def _features(t, x, ok, k, s: AnalysisSettings, t0, t_sep, x_s, friction=0.0,
              arrays=False) -> dict:
    """Window-dependent features from the smoothing at window ``k``."""
    sm = smooth(t, x, k, s.order, valid=ok, max_gap=s.max_gap)
    xs, v, a = sm.x, sm.dx, -sm.d2x
    inside = np.flatnonzero((t >= t0) & (t <= t_sep))
    if inside.size < 3:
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
        m = max(k, 5)
        lo, hi = max(i0 - m, 0), min(i1 + m + 1, t.size)
        out["t"] = t[lo:hi] - t0
        out["u"] = xs[lo:hi] - x_s
        out["v"] = v[lo:hi]
        out["a"] = a[lo:hi]
    return out


def apply_sensor_calibration(trace, sensor):
    """Trace of sensor readings [m] → calibrated positions ``x = sign·scale·d + offset``.

    Parameters
    ----------
    trace : labqc.trace.Trace
        ``x`` holds the sensor's readings [m] (after the maker's scaling).
    sensor : SensorCalibration-like
        Has ``to_position(reading_m)`` (``labqc.calibration.SensorCalibration``).

    Returns
    -------
    labqc.trace.Trace
        Same times and validity, calibrated positions, ``meta["calibrated_from_readings"]``.
    """
    from labqc.trace import Trace

    to_pos = getattr(sensor, "to_position", None)
    if not callable(to_pos):
        raise LabqcError("the rig calibration has no sensor calibration (sign, scale, offset)")
    meta = dict(trace.meta)
    meta["calibrated_from_readings"] = True
    return Trace.from_arrays(trace.t, to_pos(np.asarray(trace.x, float)), valid=trace.valid,
                             meta=meta)
