"""Master curves Pi_tau_theta -> (Pi_u, Pi_a, Pi_rest) for the design, from two providers.

* :class:`LibraryCurves`: interpolation in the bundled master-curve library
  (:func:`labqc.library.load_library`), instant;
* :class:`SimulatedCurves`: direct simulation with :func:`labqc.solvers.simulate` on the
  reference rig (the half-space master curves do not depend on R, M, V, E), always available
  and the oracle of the tests; results are cached per Pi_tau_theta.

Both return NaN where the impactor is not ejected ("no rebound"). :func:`master_curves` picks
the library when it holds the needed table and falls back to simulation otherwise, saying which
in ``provenance``. The design objectives (thesis Eqs. 4.5-4.6) are

    f_u = 1 - u_el/u_ve = 1 - 1/Pi_u,        f_a = a_ve/a_el - 1 = Pi_a - 1,

with the scales of :mod:`labqc.library.groups` (E0, or E_inf for the SRKV).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from labqc._version import __version__
from labqc.errors import LabqcError, NoReboundError, SimulationError
from labqc.library.groups import (
    REFERENCE_RIG,
    check_model,
    elastic_scales,
    material_for,
    thickness_for_chi,
)
from labqc.materials.registry import model_info
from labqc.library import load_library
from labqc.solvers import Impactor, Specimen, simulate

__all__ = [
    "SOURCES",
    "CURVE_RANGE",
    "MasterCurves",
    "LibraryCurves",
    "SimulatedCurves",
    "ElasticLimits",
    "elastic_limits",
    "master_curves",
    "objectives_from_responses",
    "check_shape",
    "check_fixed",
]

#: Where the curves come from: the library if it has them (auto), only the library, or only
#: direct simulation.
SOURCES = ("auto", "library", "simulate")

#: Default Pi_tau_theta range of the design (the range of the bundled library).
CURVE_RANGE = (1e-3, 1e3)

_BASES = ("bonded", "frictionless")


def check_shape(model: str, shape) -> float | None:
    """Validate the shape parameter of ``model`` (None for MX), naming what is allowed (the
    admissible range of its registry declaration, ``Param.range_text``)."""
    model = check_model(model)
    info = model_info(model)
    p = info.shape_param
    if p is None:
        if shape is not None:
            raise LabqcError(f"{model} ({info.title}) has no shape parameter; omit "
                             "--shape-param (Python: shape=)")
        return None
    if shape is None:
        raise LabqcError(f"model {model} needs its shape parameter {p.name} (range "
                         f"{p.range_text()}); give --shape-param (Python: shape=)")
    try:
        s = float(shape)
    except (TypeError, ValueError):
        raise LabqcError(f"shape parameter {p.name} must be a number, got {shape!r}") from None
    if not p.admits(s):
        raise LabqcError(f"{model} shape parameter {p.name} must lie in {p.range_text()}, "
                         f"got {shape!r}")
    return s


def check_fixed(model: str, fixed) -> dict[str, float]:
    """Validate the fixed parameters of ``model`` (e.g. q of FZ): all of them, in range;
    {} for a model without any (which refuses them)."""
    info = model_info(check_model(model))
    return info.check_fixed(fixed) if (fixed or info.fixed) else {}


def objectives_from_responses(Pi_u, Pi_a) -> np.ndarray:
    """(m, 2) array of f_u = 1 - 1/Pi_u and f_a = Pi_a - 1 (thesis Eqs. 4.5-4.6)."""
    Pi_u = np.asarray(Pi_u, dtype=float)
    Pi_a = np.asarray(Pi_a, dtype=float)
    with np.errstate(divide="ignore"):
        f_u = 1.0 - 1.0 / Pi_u
    return np.stack([f_u.reshape(-1), (Pi_a - 1.0).reshape(-1)], axis=1)


@dataclass(frozen=True)
class ElasticLimits:
    """Responses of a half-space in the two elastic limits of Pi_tau_theta.

    ``zero``: Pi_tau_theta -> 0, the material fully relaxed (modulus E_relaxed, 0 for fluids,
    whose impactor is then not ejected); ``inf``: Pi_tau_theta -> inf, the instantaneous
    modulus E_inst. Hertz: Pi_u = (E/E_ref)^-0.4, Pi_a = (E/E_ref)^0.4, Pi_rest = 1 (0 for
    a fluid). Dicts with keys Pi_u, Pi_a, Pi_rest, f_u, f_a.
    """

    zero: dict[str, float]
    inf: dict[str, float]
    relaxed_ratio: float
    instantaneous_ratio: float


def _limit(ratio: float) -> dict[str, float]:
    if ratio <= 0.0:
        return {"Pi_u": math.inf, "Pi_a": 0.0, "Pi_rest": 0.0, "f_u": 1.0, "f_a": -1.0}
    pu, pa = ratio ** -0.4, ratio ** 0.4
    return {"Pi_u": pu, "Pi_a": pa, "Pi_rest": 1.0, "f_u": 1.0 - 1.0 / pu, "f_a": pa - 1.0}


def elastic_limits(model: str, shape=None, fixed=None) -> ElasticLimits:
    """Elastic limits of the half-space master curves of ``model`` (see :class:`ElasticLimits`).

    The moduli come from the material's creep compliance: E_inst = 1/J(0+),
    E_relaxed = 1/J(inf) (0 for the fluids MX, PL, LOG), both relative to the scaling modulus
    E_ref (E0, or E_inf for the SRKV): MX, PL, LOG (1, 0); SLS (1, 1-alpha);
    SRKV (1/(1-gamma), 1).
    """
    model = check_model(model)
    s = check_shape(model, shape)
    m = material_for(model, s, 1.0, R=REFERENCE_RIG["R"], M=REFERENCE_RIG["M"],
                     V=REFERENCE_RIG["V"], E_ref=1.0, fixed=check_fixed(model, fixed))
    inst = 1.0 / float(m.J0)
    if m.is_fluid:
        relaxed = 0.0
    else:  # J has converged long before 1e8 tau for SLS (alpha <= 1-1e-6) and SRKV
        relaxed = 1.0 / float(np.asarray(m.J(np.array([1e8 * m.tau])))[0])
    return ElasticLimits(zero=_limit(relaxed), inf=_limit(inst), relaxed_ratio=relaxed,
                         instantaneous_ratio=inst)


class MasterCurves:
    """Master curves of one model, shape parameter and specimen (half-space: chi = 0).

    Subclasses implement :meth:`_responses`. Attributes: ``model``, ``shape``, ``chi``, ``nu``,
    ``base``, ``source`` ("library" or "simulation"), ``domain`` (Pi_tau_theta range that may
    be asked), ``nodes`` (tabulated Pi_tau_theta of an interpolated provider, else None),
    ``provenance``.
    """

    source = ""
    nodes: np.ndarray | None = None

    def __init__(self, model: str, shape=None, *, chi: float = 0.0, nu: float = 0.0,
                 base: str = "bonded", fixed=None):
        self.model = check_model(model)
        self.shape = check_shape(self.model, shape)
        #: Values of the model's fixed parameters (e.g. ``{"q": 0.5}`` for FZ; {} for most).
        self.fixed = check_fixed(self.model, fixed)
        try:
            chi = float(chi)
            nu = float(nu)
        except (TypeError, ValueError):
            raise LabqcError("chi and nu must be numbers") from None
        if not (math.isfinite(chi) and chi >= 0):
            raise LabqcError(f"chi = sqrt(R*u_el)/H must be a finite number >= 0, got {chi!r}")
        if not (0.0 <= nu < 0.5):
            raise LabqcError(f"Poisson ratio nu must lie in [0, 0.5), got {nu!r}")
        if base not in _BASES:
            raise LabqcError(f"base must be one of {', '.join(_BASES)}, got {base!r}")
        self.chi, self.nu, self.base = chi, nu, base
        self.domain: tuple[float, float] = CURVE_RANGE
        self.n_evaluations = 0

    @property
    def is_halfspace(self) -> bool:
        return self.chi == 0.0

    def responses(self, Pi_tau_theta) -> dict[str, np.ndarray]:
        """Pi_u, Pi_a, Pi_rest at Pi_tau_theta (array), NaN where the impactor is not ejected.

        Raises :class:`~labqc.errors.LabqcError` for values outside :attr:`domain`.
        """
        x = np.asarray(Pi_tau_theta, dtype=float).reshape(-1)
        lo, hi = self.domain
        if not np.all(np.isfinite(x)) or np.any(x < lo * (1 - 1e-12)) or np.any(
                x > hi * (1 + 1e-12)):
            raise LabqcError(f"Pi_tau_theta must lie in [{lo:g}, {hi:g}] for these curves "
                             f"({self.describe()})")
        x = np.clip(x, lo, hi)
        self.n_evaluations += x.size
        return self._responses(x)

    def rebounds(self, Pi_tau_theta: float) -> bool:
        """True if the impactor is ejected at this Pi_tau_theta (a finite response)."""
        return bool(np.isfinite(self.responses(np.array([float(Pi_tau_theta)]))["Pi_u"][0]))

    #: The search starts this much (relative) above a located no-rebound limit.
    limit_margin = 0.0

    def objectives(self, Pi_tau_theta) -> np.ndarray:
        """(m, 2): f_u, f_a at Pi_tau_theta."""
        r = self.responses(Pi_tau_theta)
        return objectives_from_responses(r["Pi_u"], r["Pi_a"])

    def _responses(self, x: np.ndarray) -> dict[str, np.ndarray]:  # pragma: no cover
        raise NotImplementedError

    def describe(self) -> str:
        key = model_info(self.model).shape
        s = f"{self.model}" + (f" {key}={self.shape:g}" if key else "")
        s += "".join(f" {k}={v:g}" for k, v in self.fixed.items())
        if self.is_halfspace:
            return s + ", half-space"
        return s + f", chi={self.chi:g}, nu={self.nu:g}, {self.base} base"

    @property
    def provenance(self) -> dict[str, Any]:
        return {"source": self.source, "labqc": __version__, "curves": self.describe(),
                "evaluations": self.n_evaluations}


class SimulatedCurves(MasterCurves):
    """Master curves by direct simulation (cached per Pi_tau_theta).

    The impact of the reference rig (R = 25 mm, M = 6.28 kg, V = 0.285 m/s, E_ref = 165 kPa,
    :data:`labqc.library.groups.REFERENCE_RIG`, or ``rig``) on a material with
    tau = Pi_tau_theta * theta; a finite specimen gets H = sqrt(R*u_el)/chi and uses the FE
    layer solver (about a second per impact). ``tol`` is the solver's relative tolerance.
    """

    source = "simulation"
    #: Why the library was not used (set by :func:`master_curves` in ``auto`` mode).
    fallback_reason: str | None = None

    def __init__(self, model: str, shape=None, *, chi: float = 0.0, nu: float = 0.0,
                 base: str = "bonded", tol: float = 1e-4, rig: dict[str, float] | None = None,
                 fixed=None):
        super().__init__(model, shape, chi=chi, nu=nu, base=base, fixed=fixed)
        if not (isinstance(tol, (int, float)) and 1e-7 <= tol <= 0.1):
            raise LabqcError(f"solver tol must lie in [1e-7, 0.1], got {tol!r}")
        self.tol = float(tol)
        self.rig = dict(REFERENCE_RIG if rig is None else rig)
        sc = elastic_scales(self.rig["R"], self.rig["M"], self.rig["V"],
                            E_ref=self.rig["E_ref"], nu=self.nu)
        self._thickness = thickness_for_chi(self.rig["R"], sc.u_el, self.chi)
        self._cache: dict[float, tuple[float, float, float]] = {}
        self._probe: dict[float, bool] = {}
        self.reasons: dict[float, str] = {}
        self._budget: tuple[float | None, float, Any] = (None, 0.0, None)
        self.n_simulated = 0

    def set_budget(self, time_limit: float | None = None, progress=None) -> None:
        """Bound the work: refuse to start a simulation once ``time_limit`` seconds have
        passed since this call (LabqcError naming the limit and what lifts it), and call
        ``progress(n_done, Pi_tau_theta, elapsed_s)`` after each simulation."""
        if time_limit is not None and not (math.isfinite(time_limit) and time_limit > 0):
            raise LabqcError(f"time limit must be a number of seconds > 0, got {time_limit!r}")
        self._budget = (time_limit, time.monotonic(), progress)

    def _one(self, x: float) -> tuple[float, float, float]:
        key = float(f"{x:.13g}")
        if key not in self._cache:
            self._cache[key] = self._simulate(key, self.tol)
        return self._cache[key]

    def _simulate(self, x: float, tol: float) -> tuple[float, float, float]:
        limit, t0, progress = self._budget
        if limit is not None and time.monotonic() - t0 > limit:
            raise LabqcError(
                f"design by simulation stopped at the time limit of {limit:g} s after "
                f"{self.n_simulated} simulations at tol {self.tol:g}; raise --time-limit, "
                f"loosen --tol (default 1e-4) or use the library (--source library)")
        try:
            return self._simulate_one(x, tol)
        finally:
            self.n_simulated += 1
            if progress is not None:
                progress(self.n_simulated, x, time.monotonic() - t0)

    def _simulate_one(self, x: float, tol: float) -> tuple[float, float, float]:
        r = self.rig
        mat = material_for(self.model, self.shape, x, R=r["R"], M=r["M"], V=r["V"],
                           E_ref=r["E_ref"], nu=self.nu, fixed=self.fixed)
        spec = Specimen(thickness=self._thickness, base=self.base)
        try:
            res = simulate(mat, Impactor(R=r["R"], M=r["M"], V=r["V"]), spec, tol=tol)
        except SimulationError as exc:
            if not isinstance(exc, NoReboundError):  # a failure, not "not ejected"
                raise SimulationError(f"{self.describe()}, Pi_tau_theta = {x:g}: {exc}") from exc
            self.reasons[x] = str(exc)
            return (math.nan, math.nan, math.nan)
        p = res.pi
        return (float(p["Pi_u"]), float(p["Pi_a"]), float(p["Pi_rest"]))

    #: Relative margin above the no-rebound limit located by :meth:`rebounds` (the limit
    #: moves by ~0.1 % with the solver tolerance, and just below it the solver needs very many
    #: steps to decide that the impactor has come to rest; the restitution there is ~1e-9).
    limit_margin = 2e-3

    def rebounds(self, Pi_tau_theta: float) -> bool:
        """Whether the impactor is ejected, from a quick simulation at tol = max(tol, 1e-3)."""
        key = float(f"{float(Pi_tau_theta):.13g}")
        if key in self._cache and self.tol >= 1e-3:
            return bool(np.isfinite(self._cache[key][0]))
        if key not in self._probe:
            self._probe[key] = bool(np.isfinite(self._simulate(key, max(self.tol, 1e-3))[0]))
        return self._probe[key]

    def _responses(self, x):
        vals = np.array([self._one(float(v)) for v in x], dtype=float).reshape(-1, 3)
        return {"Pi_u": vals[:, 0], "Pi_a": vals[:, 1], "Pi_rest": vals[:, 2]}

    @property
    def provenance(self) -> dict[str, Any]:
        out = super().provenance
        out.update({"solver": "mdr" if self.is_halfspace else "fe", "tol": self.tol,
                    "rig": {k: float(v) for k, v in self.rig.items()},
                    "simulations": len(self._cache)})
        if self.fallback_reason:
            out["library_not_used"] = self.fallback_reason
        if not self.is_halfspace:
            out["thickness"] = self._thickness
        return out


class LibraryCurves(MasterCurves):
    """Master curves interpolated in a :class:`labqc.library.MasterCurveLibrary`.

    Raises :class:`~labqc.errors.LabqcError` if the library lacks the table (the message lists
    what it holds) or the shape/chi/nu lie outside its ranges.
    """

    source = "library"

    def __init__(self, library, model: str, shape=None, *, chi: float = 0.0, nu: float = 0.0,
                 base: str = "bonded", fixed=None):
        super().__init__(model, shape, chi=chi, nu=nu, base=base, fixed=fixed)
        self.library = library
        ranges = library.ranges(self.model, chi=self.chi, base=self.base)
        for name, value in (("shape", self.shape), ("chi", self.chi), ("nu", self.nu),
                            *self.fixed.items()):
            if name in ranges and value is not None:
                lo, hi = ranges[name]
                if not (lo * (1 - 1e-9) - 1e-12 <= value <= hi * (1 + 1e-9) + 1e-12):
                    label = model_info(self.model).shape if name == "shape" else name
                    raise LabqcError(f"{self.model}: {label} = {value:g} is outside the "
                                     f"library's range [{lo:g}, {hi:g}]")
        self.domain = tuple(float(v) for v in ranges["Pi_tau_theta"])
        table = library.table(self.model, chi=self.chi, base=self.base)
        #: The tabulated Pi_tau_theta nodes (the interpolation is exact there).
        self.nodes = np.asarray(table.spec.axes[-1].values, dtype=float)

    def rebounds(self, Pi_tau_theta: float) -> bool:
        """Whether the library has a rebound here; a missing value for another reason (the
        solver failed at a neighbouring node) raises instead of passing for "no rebound"."""
        x = float(Pi_tau_theta)
        r = self.library.lookup(self.model, shape=self.shape, Pi_tau_theta=np.array([x]),
                                chi=self.chi, nu=self.nu, base=self.base,
                                fixed=self.fixed or None)
        self.n_evaluations += 1
        if np.isfinite(np.asarray(r["Pi_u"], dtype=float).reshape(-1)[0]):
            return True
        status = str(np.asarray(r.get("status", ["no rebound"])).reshape(-1)[0])
        if "rebound" not in status:
            raise LabqcError(f"the library has no value for {self.describe()} at "
                             f"Pi_tau_theta = {x:g} (status: {status})")
        return False

    def _responses(self, x):
        r = self.library.lookup(self.model, shape=self.shape, Pi_tau_theta=x, chi=self.chi,
                                nu=self.nu, base=self.base, fixed=self.fixed or None)
        return {k: np.asarray(r[k], dtype=float).reshape(-1) for k in ("Pi_u", "Pi_a", "Pi_rest")}

    @property
    def provenance(self) -> dict[str, Any]:
        out = super().provenance
        a = self.library.provenance
        out.update({"library": str(self.library.path),
                    "library_labqc_version": str(a.get("labqc_version", "")),
                    "library_created_utc": str(a.get("created_utc", "")),
                    "library_grid": str(a.get("grid_name", ""))})
        return out


def master_curves(model: str, shape=None, *, chi: float = 0.0, nu: float = 0.0,
                  base: str = "bonded", source: str = "auto", library=None,
                  tol: float = 1e-4, fixed=None) -> MasterCurves:
    """The master curves for a design, from the library or by direct simulation.

    Parameters
    ----------
    model : str
        A model with master curves (MX, SLS, PL, SRKV, LOG, ...: the registry's).
    shape : float, optional
        The model's shape parameter: alpha (SLS), beta (PL), gamma (SRKV), lam (LOG); none
        for MX.
    chi, nu, base
        Finite specimen: chi = sqrt(R*u_el)/H (0: half-space), Poisson ratio, base condition.
    source : {"auto", "library", "simulate"}
        ``auto``: the library if it holds the table, else direct simulation for a half-space
        (fast); a finite specimen without library curves needs ``simulate`` explicitly (the FE
        solver takes about a second per point). ``library``: the library or a clear error.
    library : MasterCurveLibrary or path, optional
        Default: the bundled library.
    tol : float
        Solver tolerance of direct simulation.
    fixed : dict, optional
        Values of the model's fixed parameters (e.g. ``{"q": 0.5}`` for FZ).
    """
    model = check_model(model)
    if source not in SOURCES:
        raise LabqcError(f"source must be one of {', '.join(SOURCES)}, got {source!r}")
    if source == "simulate":
        return SimulatedCurves(model, shape, chi=chi, nu=nu, base=base, tol=tol, fixed=fixed)
    try:
        lib = library if hasattr(library, "lookup") else load_library(library)
        curves = LibraryCurves(lib, model, shape, chi=chi, nu=nu, base=base, fixed=fixed)
    except (LabqcError, ImportError, OSError) as exc:
        if source == "library":
            raise
        reason = str(exc)
        if chi != 0.0:
            raise LabqcError(f"no finite-specimen master curves for {model} in the library "
                             f"({reason}); use source 'simulate' (--source simulate: the FE "
                             f"solver, about a second per point)") from None
        curves = SimulatedCurves(model, shape, chi=chi, nu=nu, base=base, tol=tol,
                                 fixed=fixed)
        curves.fallback_reason = reason
    return curves

