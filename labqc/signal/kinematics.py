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

Each step is a function of :mod:`labqc.signal.steps` returning a small frozen result; every
threshold is a field of :class:`labqc.signal.limits.AnalysisLimits`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from labqc._version import __version__
from labqc.errors import LabqcError
from labqc.signal import steps
from labqc.signal.bounded import bound_trace
from labqc.signal.features import STANDARD_GRAVITY
from labqc.signal.limits import LIMITS
from labqc.signal.steps import _features
from labqc.signal.steps import _small_spikes  # noqa: F401  (kept for existing imports)
from labqc.trace import Trace

#: Plausibility limits of an impact record (outside them: ``checks["plausible_scales"]``
#: false and a warning naming the likely unit error); see :class:`AnalysisLimits`.
MIN_SAMPLE_RATE = LIMITS.min_sample_rate  # Hz
V_PLAUSIBLE = LIMITS.v_plausible  # m/s
MAX_CONTACT_TIME = LIMITS.max_contact_time  # s

__all__ = ["RigParams", "AnalysisSettings", "ImpactKinematics", "analyse_impact",
           "apply_sensor_calibration"]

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
    profile : {"sphere", "paraboloid"} or None
        Impactor profile (the validity check names the Hertz range only for a paraboloid
        or an unknown profile).
    """

    M: float | None = None
    R: float | None = None
    friction_force: float | None = None
    surface_position: float | None = None
    position_range: tuple[float, float] | None = None
    source: str | None = None
    profile: str | None = None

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
                r = LIMITS.sensor_reserve
                ends = sorted((float(to_pos(-r * float(mr))),
                               float(to_pos((1.0 + r) * float(mr)))))
                rng = (ends[0], ends[1])
            except Exception:  # calibration semantics we do not know: no range check
                rng = None
        return cls(M=_opt_float(getattr(cal, "M", None)), R=_opt_float(getattr(cal, "R", None)),
                   friction_force=_opt_float(getattr(cal, "friction_force", None)),
                   surface_position=_opt_float(getattr(sensor, "surface_position", None)),
                   position_range=rng,
                   source=source or str(getattr(cal, "source", None) or "calibration"),
                   profile=getattr(getattr(cal, "impactor", None), "shape", None))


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

    ``uncertainty_onset`` holds the signed part of a feature's uncertainty that comes from
    the contact onset (same unit as the feature; the change of the feature for an onset one
    standard uncertainty late): the features it names are fully correlated through it
    (without a surface reference u_max, t_u, t_a and t_contact; with one t_u, t_a and
    t_contact, by the onset's small error). Their covariance is ``c_i·c_j`` off the diagonal,
    ``uncertainty[i]²`` on it; identification weighs them with it.

    ``complete`` is False when the trace file says its recording did not finish normally
    (disconnect, killed recorder; ``end_reason`` says why): the values are then those of a
    possibly cut impact and ``warnings`` says so.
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
    complete: bool = True
    end_reason: str = ""
    uncertainty_onset: dict[str, float] = field(default_factory=dict)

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
        out["uncertainty_onset"] = dict(self.uncertainty_onset)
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
        out["complete"] = bool(self.complete)
        out["end_reason"] = self.end_reason
        out["warnings"] = list(self.warnings)
        out["provenance"] = dict(self.provenance)
        return out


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
        ``surface_position=0.03``; ``M``, ``R`` and ``friction_force`` override the rig).

    Returns
    -------
    ImpactKinematics

    Raises
    ------
    LabqcError
        A trace that cannot be analysed, with the reason: too short, no contact, no
        rebound, sensor out of range / error codes, long gaps, saturation, second impact,
        wrong orientation, bad settings; for an incomplete recording the message ends with
        "(the recording is incomplete: <end reason>)".
    """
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
    lim = LIMITS
    rec = steps.recording(trace)
    trace, bounded = bound_trace(trace, s.t_start, s.t_end)  # faster/longer than needed
    try:
        p = steps.prepare(trace, s, rig, lim)
        pl = steps.locate_contact(p, s, lim)
        ap = steps.free_run_before(p, pl, s, rig, lim)
        on = steps.contact_onset(p, pl, ap, s, rig, lim)
        rb = steps.rebound(p, pl, ap, on, s, lim)
        # _features looked up here at each call, so that it can be wrapped (test_skips.py)
        w = steps.smoothing_window(p, ap, on, rb, s, lim, features=_features)
        wf = steps.window_features(p, ap, on, rb, w, s, lim, features=_features)
        un = steps.uncertainties(p, ap, on, rb, w, wf, s, lim)
        en = steps.energies(ap, on, rb, wf, un, rig)
        ck = steps.validity_checks(p, ap, on, rb, wf, rig, lim)
    except LabqcError as exc:
        if rec.complete:
            raise
        raise LabqcError(rec.annotate(str(exc))) from None

    t, dt, f0, V, v_final, e = p.t, p.dt, wf.at, on.V, rb.v_final, un.restitution
    a_max = float(f0["a_max"])
    prov = {"software": "labqc", "version": __version__, "settings": asdict(s),
            "rig": asdict(rig), "dt": dt, "sample_rate": 1.0 / dt, "n_samples": int(t.size),
            "pilot_window": pl.window,
            "free_run_before": (float(t[ap.idx[0]]), float(t[ap.idx[-1]])),
            "free_run_after": (float(t[rb.idx[0]]), float(t[rb.idx[-1]])),
            "onset_fit": None if on.fit is None else {
                "t_onset": on.fit.t_dep, "t_onset_std": on.fit.t_dep_std, "p": on.fit.p},
            "trace_meta": _jsonable_meta(getattr(trace, "meta", {}))}
    if w.choice is not None:
        prov["window_beta"] = w.choice.beta

    return ImpactKinematics(
        V=V, friction_decel=float(ap.friction), u_max=float(f0["u_max"]), t_u=float(f0["t_u"]),
        a_max=a_max, t_a=float(f0["t_a"]), v_final=v_final, t_contact=float(rb.t_sep - on.t0),
        u_separation=en.u_separation, restitution=float(e), energy_return=float(100.0 * e * e),
        peak_g=a_max / STANDARD_GRAVITY, rebound_height=v_final ** 2 / (2 * STANDARD_GRAVITY),
        hic=float(f0["hic"]), energy_in=en.energy_in, energy_out=en.energy_out,
        energy_absorbed=en.energy_absorbed, energy_at_peak=en.energy_at_peak,
        force_max=en.force_max, uncertainty={**un.values, **en.uncertainty},
        t_onset=float(on.t0), t_separation=float(rb.t_sep), surface_position=on.x_s,
        onset_method=on.method, friction_decel_after=rb.friction_after,
        noise=float(ap.sigma_x), window=int(w.k), order=int(s.order),
        window_auto=s.window is None, window_rule=w.rule,
        window_table=() if w.choice is None else w.choice.table, sensitivity=wf.sensitivity,
        t=f0["t"], u=f0["u"], v=f0["v"], a=f0["a"],
        checks={**ap.checks, **on.checks, **ck.checks},
        warnings=rec.warnings + bounded + p.warnings + ap.warnings + on.warnings + rb.warnings
        + en.warnings + ck.warnings,
        provenance=prov, complete=rec.complete, end_reason=rec.end_reason,
        uncertainty_onset=dict(un.onset),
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
    to_pos = getattr(sensor, "to_position", None)
    if not callable(to_pos):
        raise LabqcError("the rig calibration has no sensor calibration (sign, scale, offset)")
    meta = dict(trace.meta)
    meta["calibrated_from_readings"] = True
    return Trace.from_arrays(trace.t, to_pos(np.asarray(trace.x, float)), valid=trace.valid,
                             meta=meta)
