"""Test conditions and measured impact features: the inputs of every identification.

* :class:`RigSetup` -- impactor (R, M, profile), nominal rail friction and the specimen
  (thickness, radius, Poisson ratio, base), from a rig calibration or given directly;
* :class:`ImpactData` -- one measured impact: V, u_max, t_u, v_final (and a_max, t_a,
  t_contact) with standard uncertainties, the measured friction deceleration and, for
  refinement and verification, the trace and its analysis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

from labqc.errors import LabqcError
from labqc.rig import (  # noqa: F401  (impactor_warnings: re-exported)
    Impactor,
    Specimen,
    _rel_differs,
    impactor_warnings,
    parse_rig,
    reference_rig,
)

__all__ = ["RigSetup", "ImpactData", "FEATURES"]

#: Impact features identification can use (ImpactKinematics / ImpactResult names).
FEATURES = ("u_max", "t_u", "v_final", "a_max", "t_a", "t_contact")

_UNITS = {"V": "m/s", "u_max": "m", "t_u": "s", "v_final": "m/s", "a_max": "m/s²",
          "t_a": "s", "t_contact": "s"}


def _num(name: str, v, unit: str, *, positive: bool = True, allow_inf: bool = False) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise LabqcError(f"{name} must be a number [{unit}], got {v!r}") from None
    if math.isnan(x) or (math.isinf(x) and not allow_inf):
        raise LabqcError(f"{name} must be a finite number [{unit}], got {v!r}")
    if positive and not x > 0:
        raise LabqcError(f"{name} must be > 0 [{unit}], got {v!r}")
    return x


def _ref_R() -> float:
    return reference_rig().impactor.R


def _ref_M() -> float:
    return reference_rig().impactor.M


@dataclass(frozen=True)
class RigSetup:
    """Impactor and specimen of the tests (SI units): the part of a :class:`labqc.rig.Rig`
    that identification needs, with the impactor and specimen validated by the rig
    description's own types (:class:`~labqc.rig.Impactor`, :class:`~labqc.rig.Specimen`).

    Build it from a rig with :meth:`from_rig` (profile, specimen and friction as the rig file
    says); ``RigSetup()`` is the reference rig's impactor with a paraboloid profile on a
    half-space and no friction (the master curves' own conditions).

    Attributes
    ----------
    R : float
        Impactor radius [m].
    M : float
        Moving mass (sled + impactor) [kg].
    friction_force : float
        Nominal rail friction [N]; used only when an impact does not carry its measured
        friction deceleration.
    shape : {"paraboloid", "sphere"}
        Impactor profile used by the simulations (the master curves are paraboloid; a
        sphere is corrected by simulation).
    thickness : float
        Specimen thickness H [m] (``inf``: half-space).
    radius : float
        Specimen lateral radius [m] (``inf``: unbounded).
    nu : float
        Poisson ratio of the specimen, [0, 0.5).
    base : {"bonded", "frictionless"}
        Base condition of a finite specimen.
    source : str
        Where the values come from.
    """

    R: float = field(default_factory=_ref_R)
    M: float = field(default_factory=_ref_M)
    friction_force: float = 0.0
    shape: str = "paraboloid"
    thickness: float = math.inf
    radius: float = math.inf
    nu: float = 0.0
    base: str = "bonded"
    source: str = "defaults"

    def __post_init__(self):
        imp = Impactor(R=self.R, M=self.M, V=1.0, friction=self.friction_force,
                       shape=self.shape)
        spec = Specimen(nu=self.nu, base=self.base).with_changes(
            thickness=self.thickness, radius=None if _isinf(self.thickness) else self.radius)
        object.__setattr__(self, "R", imp.R)
        object.__setattr__(self, "M", imp.M)
        object.__setattr__(self, "friction_force", imp.friction)
        for k in ("thickness", "radius", "nu"):
            object.__setattr__(self, k, getattr(spec, k))

    @classmethod
    def from_rig(cls, rig, **overrides) -> RigSetup:
        """From a :class:`labqc.rig.Rig` (profile, specimen, friction); keyword overrides win.

        ``None`` overrides are ignored, so CLI options can be passed through directly. An
        infinite ``thickness`` override without a ``radius`` makes a half-space.
        """
        imp = rig.impactor
        spec = rig.specimen
        values: dict[str, Any] = {
            "R": imp.R, "M": imp.M, "friction_force": imp.friction, "shape": imp.shape,
            "thickness": spec.thickness, "radius": spec.radius, "nu": spec.nu,
            "base": spec.base, "source": str(getattr(rig, "source", "") or "calibration"),
        }
        # an infinite thickness drops the rig's radius in __post_init__ (the half-space rule)
        values.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**values)

    #: the earlier name of :meth:`from_rig`
    from_calibration = from_rig

    @property
    def is_halfspace(self) -> bool:
        return math.isinf(self.thickness)

    def specimen(self) -> Specimen:
        """The solver's :class:`~labqc.rig.Specimen`."""
        return Specimen(thickness=self.thickness, radius=self.radius, base=self.base,
                        nu=self.nu)

    def impactor(self, V: float, friction_force: float | None = None) -> Impactor:
        """The solver's :class:`~labqc.rig.Impactor` at velocity ``V`` [m/s]."""
        f = self.friction_force if friction_force is None else friction_force
        return Impactor(R=self.R, M=self.M, V=V, friction=max(float(f), 0.0), shape=self.shape)

    def describe(self) -> str:
        """The assumed test in words, e.g. "sphere R 25 mm on a 100 mm thick ... block"."""
        return f"{self.shape} R {1e3 * self.R:g} mm on a {self.specimen().describe()}"

    def as_dict(self) -> dict[str, Any]:
        return {"R": self.R, "M": self.M, "friction_force": self.friction_force,
                "shape": self.shape, "thickness": self.thickness, "radius": self.radius,
                "nu": self.nu, "base": self.base, "source": self.source}


def _isinf(x) -> bool:
    try:
        return math.isinf(float(x))
    except (TypeError, ValueError):
        return False


@dataclass(frozen=True, eq=False)
class ImpactData:
    """One measured impact (SI units, times from contact onset).

    Attributes
    ----------
    V : float
        Impact velocity [m/s].
    u_max, t_u, v_final : float
        Maximum penetration [m] at t_u [s]; rebound speed [m/s].
    a_max, t_a, t_contact : float
        Maximum deceleration [m/s²] at t_a [s]; contact time [s] (NaN if unknown).
    uncertainty : dict
        Standard uncertainty of each feature (same units); missing ones count as unknown.
    onset_component : dict
        The signed part of a feature's standard uncertainty shared through the contact
        onset (same unit; the change of the feature for an onset one standard uncertainty
        late; :attr:`labqc.signal.ImpactKinematics.uncertainty_onset`). The features named
        are correlated: covariance ``c_i·c_j``. Empty (default): the features are
        independent. Each ``|c|`` must not exceed the feature's ``uncertainty``.
    friction_decel : float or None
        Measured rail-friction deceleration [m/s²] (force / M); None: use the rig's nominal
        friction.
    trace, kinematics : optional
        The :class:`labqc.trace.Trace` and its :class:`labqc.signal.ImpactKinematics`
        (needed by refinement and verification).
    label : str
        Name of the impact (e.g. the trace file).
    """

    V: float
    u_max: float
    t_u: float
    v_final: float
    a_max: float = math.nan
    t_a: float = math.nan
    t_contact: float = math.nan
    uncertainty: dict[str, float] = field(default_factory=dict)
    friction_decel: float | None = None
    trace: Any = None
    kinematics: Any = None
    label: str = ""
    onset_component: dict[str, float] = field(default_factory=dict)

    def __post_init__(self):
        for k in ("V", "u_max", "t_u", "v_final"):
            object.__setattr__(self, k, _num(k, getattr(self, k), _UNITS[k]))
        for k in ("a_max", "t_a", "t_contact"):
            v = getattr(self, k)
            v = math.nan if v is None else float(v)
            object.__setattr__(self, k, v)
        unc = {}
        for k, v in dict(self.uncertainty or {}).items():
            if v is None:
                continue
            v = float(v)
            if not (math.isfinite(v) and v >= 0):
                raise LabqcError(f"uncertainty of {k} must be a finite number >= 0, got {v!r}")
            unc[str(k)] = v
        object.__setattr__(self, "uncertainty", unc)
        comp = {}
        for k, v in dict(self.onset_component or {}).items():
            if v is None:
                continue
            v = float(v)
            if k not in FEATURES:
                raise LabqcError(f"onset_component names {k!r}; allowed: "
                                 f"{', '.join(FEATURES)}")
            if not math.isfinite(v):
                raise LabqcError(f"onset component of {k} must be a finite number, got {v!r}")
            s = unc.get(k)
            if s is None or abs(v) > s * (1.0 + 1e-9):
                raise LabqcError(f"onset component of {k} ({v:.6g}) needs the feature's "
                                 f"uncertainty and must not exceed it (got "
                                 f"{'none' if s is None else f'{s:.6g}'})")
            comp[str(k)] = v
        object.__setattr__(self, "onset_component", comp)
        if self.v_final >= self.V:
            raise LabqcError(f"v_final = {self.v_final:.6g} m/s is not below V = {self.V:.6g} "
                             "m/s: a passive specimen cannot return more energy than it got "
                             "(check the trace analysis)")

    @classmethod
    def from_kinematics(cls, kin, trace=None, label: str = "") -> ImpactData:
        """From the trace analysis (:func:`labqc.signal.analyse_impact`)."""
        if kin is None:
            raise LabqcError("no trace analysis given")
        if not getattr(kin, "checks", {}).get("rebound", True):
            raise LabqcError(f"{label or 'the trace'}: the analysis found no rebound; "
                             "identification needs u_max, t_u and v_final")
        unc = {k: kin.uncertainty.get(k) for k in ("V", *FEATURES)}
        onset = {k: v for k, v in (getattr(kin, "uncertainty_onset", None) or {}).items()
                 if k in FEATURES and unc.get(k) is not None}
        return cls(V=kin.V, u_max=kin.u_max, t_u=kin.t_u, v_final=kin.v_final, a_max=kin.a_max,
                   t_a=kin.t_a, t_contact=kin.t_contact, uncertainty=unc,
                   friction_decel=float(kin.friction_decel), trace=trace, kinematics=kin,
                   label=label, onset_component=onset)

    def value(self, name: str) -> float:
        return float(getattr(self, name))

    def std(self, name: str) -> float:
        """Standard uncertainty of a feature (NaN if unknown)."""
        return float(self.uncertainty.get(name, math.nan))

    def friction_force(self, setup: RigSetup) -> float:
        """Rail friction force [N] for simulations of this impact (measured, else nominal)."""
        if self.friction_decel is not None and math.isfinite(self.friction_decel):
            return max(self.friction_decel, 0.0) * setup.M
        return setup.friction_force

    def with_label(self, label: str) -> ImpactData:
        return replace(self, label=label)

    def summary(self) -> dict[str, Any]:
        out = {k: getattr(self, k) for k in ("V", *FEATURES)}
        out["uncertainty"] = dict(self.uncertainty)
        out["onset_component"] = dict(self.onset_component)
        out["friction_decel"] = self.friction_decel
        out["label"] = self.label
        return out


def _specimen_of(d: dict) -> Specimen | None:
    try:
        return Specimen(nu=float(d.get("nu", 0.0) or 0.0),
                        base=str(d.get("base", "bonded"))).with_changes(
            thickness=float(d.get("thickness", math.inf)),
            radius=None if math.isinf(float(d.get("thickness", math.inf)))
            else float(d.get("radius", math.inf)))
    except (LabqcError, TypeError, ValueError):
        return None


def condition_warnings(setup: RigSetup, meta: dict | None, what: str = "identification"
                       ) -> list[str]:
    """Where the test ``setup`` assumes differs from what a trace records.

    Compares with the trace's ground truth (``/simulation``: a shot of the simulated rig)
    and with the rig file stored in the trace (``/calibration``); one sentence per
    difference, e.g. "the trace was simulated on a half-space; identification assumes a
    100 mm thick 200 mm wide block, bonded base". Empty when they agree or the trace
    records neither.
    """
    meta = meta or {}
    out: list[str] = []
    mine = setup.specimen()
    sim = meta.get("simulation")
    if isinstance(sim, dict):
        spec = _specimen_of(sim.get("specimen") or {}) if isinstance(
            sim.get("specimen"), dict) else None
        if spec is not None and (_rel_differs(spec.thickness, mine.thickness)
                                 or _rel_differs(spec.radius, mine.radius)
                                 or (not spec.is_halfspace and spec.base != mine.base)):
            out.append(f"the trace was simulated on a {spec.describe()}; {what} assumes a "
                       f"{mine.describe()} (give the specimen with --rig or --thickness/"
                       "--radius/--base)")
        imp = sim.get("impactor") if isinstance(sim.get("impactor"), dict) else {}
        if imp.get("shape") and imp["shape"] != setup.shape:
            out.append(f"the trace was simulated with a {imp['shape']} impactor; {what} "
                       f"assumes a {setup.shape} (--profile {imp['shape']}; rig file: profile = "
                       f"\"{imp['shape']}\"; Python: RigSetup(shape='{imp['shape']}'))")
        out.extend(impactor_warnings(meta, M=setup.M, R=setup.R, what=what))
    cal = meta.get("calibration")
    if isinstance(cal, dict) and cal.get("rig_toml") and not isinstance(sim, dict):
        # a recorded (not simulated) trace: its stored rig file is the best account of it
        try:
            stored = parse_rig(cal["rig_toml"], source="stored rig")
        except LabqcError:
            stored = None
        if stored is not None:
            spec = stored.specimen
            if (_rel_differs(spec.thickness, mine.thickness)
                    or _rel_differs(spec.radius, mine.radius)):
                out.append(f"the rig file stored in the trace describes a {spec.describe()}; "
                           f"{what} assumes a {mine.describe()}")
    return out
