"""Verification: re-simulate the identified material under the recorded test conditions.

Every impact is simulated with its own V, the rig's R, M and profile, the measured rail
friction and the specimen (``labqc.solvers.simulate`` picks the FE model when the specimen's
finite size matters). Metrics per impact (signed relative errors, simulated vs measured):
* ``nrmse_u`` -- RMS of u_sim(t) − u_meas(t) over the measured contact [onset, separation],
  divided by the measured u_max (raw trace samples when the trace is available, else the
  analysis' smoothed history);
* ``err_u_max``, ``err_t_u``, ``err_v_final``, ``err_a_max``.

The verdict ``passed`` holds when every metric is within its threshold
(:class:`VerificationThresholds`); with several impacts the worst impact counts.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from labqc._version import __version__
from labqc.errors import LabqcError, SimulationError
from labqc.identify.conditions import ImpactData, RigSetup
from labqc.solvers import simulate

__all__ = ["VerificationThresholds", "Verification", "verify", "METRICS",
           "measured_history", "simulated_position"]

#: Verification metrics, in report order.
METRICS = ("nrmse_u", "err_u_max", "err_t_u", "err_v_final", "err_a_max")


@dataclass(frozen=True)
class VerificationThresholds:
    """Largest admissible |metric| (relative). The acceleration is the fragile feature
    (thesis Fig. 4.2), hence its wide default."""

    nrmse_u: float = 0.03
    err_u_max: float = 0.03
    err_t_u: float = 0.05
    err_v_final: float = 0.05
    err_a_max: float = 0.20

    def __post_init__(self):
        for k in METRICS:
            v = getattr(self, k)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise LabqcError(f"verification threshold {k} must be a number > 0, got {v!r}")

    @classmethod
    def from_dict(cls, d: dict[str, float] | None) -> VerificationThresholds:
        d = dict(d or {})
        bad = sorted(set(d) - set(METRICS))
        if bad:
            raise LabqcError(f"unknown verification threshold {bad[0]!r}; allowed: "
                             f"{', '.join(METRICS)}")
        return cls(**{k: float(v) for k, v in d.items()})


@dataclass(frozen=True)
class Verification:
    """Outcome of :func:`verify` (the worst impact's metrics at the top level)."""

    nrmse_u: float | None
    err_u_max: float
    err_t_u: float
    err_v_final: float
    err_a_max: float | None
    passed: bool
    failed: tuple[str, ...]
    thresholds: VerificationThresholds
    impacts: list[dict[str, Any]]
    provenance: dict[str, Any] = field(default_factory=dict)
    #: The re-simulations behind ``impacts``, in impact order: ``(result, conditions)`` with
    #: ``result`` a ``labqc.solvers.ImpactResult`` (None where the simulation failed) and
    #: ``conditions = (material, impactor, specimen, tol)``. A caller that needs the same
    #: simulations (the QC report's overlays) reuses them instead of running them again.
    #: Not part of :meth:`summary`.
    simulations: tuple = field(default=(), repr=False, compare=False)

    def summary(self) -> dict[str, Any]:
        return {"nrmse_u": self.nrmse_u, "err_u_max": self.err_u_max,
                "err_t_u": self.err_t_u, "err_v_final": self.err_v_final,
                "err_a_max": self.err_a_max, "passed": self.passed,
                "failed": list(self.failed), "thresholds": asdict(self.thresholds),
                "impacts": [dict(i) for i in self.impacts], "provenance": dict(self.provenance)}


def measured_history(imp: ImpactData):
    """(t from onset [s], u [m], sigma_u [m] or None, source) over the measured contact."""
    kin = imp.kinematics
    if imp.trace is not None and kin is not None:
        tr = imp.trace
        t = np.asarray(tr.t, float) - kin.t_onset
        ok = np.asarray(tr.valid, bool) & (t >= 0) & (t <= kin.t_contact)
        return t[ok], np.asarray(tr.x, float)[ok] - kin.surface_position, kin.noise, "trace"
    if kin is not None:
        t = np.asarray(kin.t, float)
        ok = (t >= 0) & (t <= kin.t_contact)
        return t[ok], np.asarray(kin.u, float)[ok], None, "smoothed"
    return None, None, None, "features only"


def simulated_position(res, t, friction_decel: float) -> np.ndarray:
    """Penetration u(t) [m] of a simulated impact at times ``t`` [s] from onset, continued
    after the simulated separation by the free rebound under rail friction."""
    t = np.asarray(t, float)
    out = np.empty_like(t)
    tc = float(res.t_contact)
    inside = (t >= 0) & (t <= min(tc, float(res.t[-1])))
    if np.any(inside):
        out[inside] = res.interpolate(t[inside])[0]
    before = t < 0
    out[before] = res.impactor.V * t[before] - 0.5 * friction_decel * t[before] ** 2
    after = ~(inside | before)
    if np.any(after):
        u_sep = float(res.interpolate(np.array([tc]))[0][0])
        v = float(res.v_final)
        s = t[after] - tc
        if friction_decel > 0:
            s = np.minimum(s, v / friction_decel)  # the sled stops; friction does not reverse
        out[after] = u_sep - v * s + 0.5 * friction_decel * s * s
    return out


def _rel(a: float, b: float) -> float:
    return float(a / b - 1.0) if (math.isfinite(a) and math.isfinite(b) and b != 0) else math.nan


def verify(material, impacts, setup: RigSetup | None = None, *,
           thresholds: VerificationThresholds | None = None, tol: float = 1e-3
           ) -> Verification:
    """Re-simulate ``material`` for every impact and compare with the measurement.

    Parameters
    ----------
    material : labqc.materials.Material
    impacts : ImpactData or sequence
    setup : RigSetup
        Impactor and specimen of the tests.
    thresholds : VerificationThresholds, optional
    tol : float
        Solver tolerance.
    """
    setup = setup or RigSetup()
    th = thresholds or VerificationThresholds()
    imps = [impacts] if isinstance(impacts, ImpactData) else list(impacts)
    if not imps:
        raise LabqcError("verification needs at least one impact")

    rows = []
    sims = []
    for k, imp in enumerate(imps):
        label = imp.label or f"impact {k + 1}"
        fric = imp.friction_force(setup)
        conditions = (material, setup.impactor(imp.V, fric), setup.specimen(), tol)
        try:
            res = simulate(*conditions[:3], tol=tol)
        except SimulationError as exc:
            rows.append({"label": label, "error": str(exc), "passed": False,
                         **{m: math.nan for m in METRICS}})
            sims.append((None, conditions))
            continue
        sims.append((res, conditions))
        d = fric / setup.M
        t, u, _, src = measured_history(imp)
        if t is not None and t.size >= 3:
            us = simulated_position(res, t, d)
            nrmse = float(np.sqrt(np.mean((us - u) ** 2)) / imp.u_max)
        else:
            nrmse = math.nan
        row = {"label": label, "nrmse_u": nrmse, "err_u_max": _rel(res.u_max, imp.u_max),
               "err_t_u": _rel(res.t_u, imp.t_u), "err_v_final": _rel(res.v_final, imp.v_final),
               "err_a_max": _rel(res.a_max, imp.a_max), "history": src,
               "solver": res.solver, "simulated": {"u_max": res.u_max, "t_u": res.t_u,
                                                   "v_final": res.v_final, "a_max": res.a_max,
                                                   "t_contact": res.t_contact},
               "validity": list(res.validity)}
        fails = [m for m in METRICS if math.isfinite(row[m]) and abs(row[m]) > getattr(th, m)]
        row["failed"] = fails
        row["passed"] = not fails
        rows.append(row)

    def worst(m):
        vals = [r[m] for r in rows if math.isfinite(r.get(m, math.nan))]
        return max(vals, key=abs) if vals else math.nan

    top = {m: worst(m) for m in METRICS}
    failed = sorted({f for r in rows for f in r.get("failed", [])} |
                    ({"simulation"} if any("error" in r for r in rows) else set()))
    return Verification(
        nrmse_u=None if math.isnan(top["nrmse_u"]) else top["nrmse_u"],
        err_u_max=top["err_u_max"], err_t_u=top["err_t_u"], err_v_final=top["err_v_final"],
        err_a_max=None if math.isnan(top["err_a_max"]) else top["err_a_max"],
        passed=not failed, failed=tuple(failed), thresholds=th, impacts=rows,
        provenance={"software": "labqc", "version": __version__, "tol": tol,
                    "material": {"model": material.name, **material.params},
                    "setup": setup.as_dict()},
        simulations=tuple(sims))
