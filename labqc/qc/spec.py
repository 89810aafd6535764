"""Product specifications (TOML): test conditions, sampling and acceptance bands, validated on load.

A spec file says what a lot of foam must show to be accepted. Keys carry their units in
their names (``R_m``, ``V_min_m_s``); band limits are in the SI unit of their quantity (see
:data:`MEASURED_QUANTITIES`). Layout (``calibration/specs/sylomer-sr110d.toml`` is the
example)::

    [product]
    name = "Sylomer-like SR-110D"       # free text
    code = "SR110D"                     # optional; short id for file names ([A-Za-z0-9_.-])
    revision = "1"                      # optional

    [conditions]                        # how the lot must be tested
    R_m = 0.025                         # impactor radius, (0, 1] m
    M_kg = 6.28                         # moving mass, (0, 1000] kg
    V_min_m_s = 0.26                    # every impact's measured V must lie in
    V_max_m_s = 0.31                    #   [V_min, V_max], (0, 10] m/s
    thickness_m = 0.1                   # specimen thickness, (0, 10] m or inf
    radius_m = 0.15                     # optional; lateral half-size, (0, 10] m or inf
    nu = 0.0                            # optional; Poisson ratio, [0, 0.5)
    base = "bonded"                     # optional; "bonded" | "frictionless"
    profile = "sphere"                  # optional; impactor profile identification assumes,
                                        # "sphere" | "paraboloid"; default: the rig file's
    rig_tolerance = 0.01                # optional; relative match of the rig's R and M

    [sampling]
    specimens = 3                       # specimens per lot, 1..1000
    impacts_per_specimen = 3            # impacts per specimen, 1..1000
    min_impacts_per_specimen = 3        # optional; analysable impacts needed (default: all)

    [measured]                          # optional; bands on measured quantities
    u_max = { min = 4.6e-3, max = 5.9e-3 }        # [m]; applies to the specimen mean
    restitution = { min = 0.40, max = 0.47, applies_to = "impact" }

    [identification]                    # optional; only if parameters are checked
    model = "SRKV"                      # a model with master curves: MX | SLS | PL | SRKV |
                                        #   LOG | ... (the model registry's)
    refine = false                      # optional; full-trace refinement (slow)
    verify = true                       # optional; re-simulation verification
    Y_Pa = 165e3                        # optional auxiliary data (priors): Y_Pa, Y_rel_std,
    Y_rel_std = 0.02                    #   lambda_over_E0_per_Pa, lambda_over_E0_rel_std,
                                        #   beta, beta_std
    [identification.bands]
    gamma = { min = 0.96, max = 0.98 }  # constructor names of the model's parameters (SI)
    [identification.fixed]              # only for a model with fixed parameters, which
    # q = 0.5                           #   impacts do not determine (e.g. q of FZ): all of them
    [identification.verification]       # optional thresholds (labqc.identify.verify)
    err_u_max = 0.03

A band has ``min`` and/or ``max`` and an optional ``applies_to``: ``"specimen"`` (default:
the mean of the specimen's impacts, or the specimen's identified value), ``"impact"`` (every
impact) or ``"lot"`` (the mean over the lot's specimens).
"""

from __future__ import annotations

import hashlib
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from labqc._toml import TomlTable, read_limited
from labqc.errors import LabqcError
from labqc.materials.registry import master_curve_models, model_info
from labqc.rig import PROFILES

__all__ = [
    "ProductSpec",
    "TestConditions",
    "Sampling",
    "Band",
    "IdentificationSpec",
    "MEASURED_QUANTITIES",
    "MODEL_PARAMETERS",
    "ALIASES",
    "load_spec",
    "parse_spec",
]

#: Measured quantities a band can check: name -> (unit, description). The names are those of
#: :class:`labqc.signal.ImpactKinematics` and of ``labqc analyse --json``.
MEASURED_QUANTITIES: dict[str, tuple[str, str]] = {
    "u_max": ("m", "maximum penetration u_ve"),
    "t_u": ("s", "time of the maximum penetration"),
    "a_max": ("m/s²", "peak deceleration a_ve"),
    "peak_g": ("g", "peak deceleration in g (ASTM F355 Gmax)"),
    "v_final": ("m/s", "rebound speed"),
    "restitution": ("1", "coefficient of restitution Π_rest = v_final/V"),
    "energy_return": ("%", "energy return 100·Π_rest²"),
    "t_contact": ("s", "contact time"),
    "energy_absorbed": ("J", "energy absorbed by the specimen"),
    "force_max": ("N", "peak contact force"),
}

#: Other names accepted in spec files for measured quantities.
ALIASES = {"u_ve": "u_max", "a_ve": "a_max", "Pi_rest": "restitution", "e": "restitution"}



def model_parameters(model: str) -> dict[str, str]:
    """Identifiable parameters of ``model`` (constructor names, CONTRACT.md) and their units,
    from the model registry (``ModelInfo.identified``, ``Param.unit``; ``"1"`` for
    dimensionless)."""
    info = model_info(model)
    return {p: info.units[p] for p in info.identified}


def __getattr__(name: str):
    # MODEL_PARAMETERS: identifiable parameters and units of every model with master curves,
    # from the registry at each access (models registered later included)
    if name == "MODEL_PARAMETERS":
        return {m: model_parameters(m) for m in master_curve_models()}
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


_APPLIES = ("specimen", "impact", "lot")
_PRIOR_KEYS = {"Y_Pa", "Y_rel_std", "lambda_over_E0_per_Pa", "lambda_over_E0_rel_std",
               "beta", "beta_std"}
_CODE_RE = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")


@dataclass(frozen=True)
class Band:
    """An acceptance band on one quantity.

    Attributes
    ----------
    quantity : str
        Measured quantity (:data:`MEASURED_QUANTITIES`) or model parameter name.
    min, max : float or None
        Inclusive limits in the quantity's SI unit (``None``: no limit on that side).
    applies_to : {"specimen", "impact", "lot"}
        What must lie inside: the specimen mean / identified value, every impact, the lot mean.
    unit : str
        Unit of the limits.
    kind : {"measured", "identified"}
    """

    quantity: str
    min: float | None
    max: float | None
    applies_to: str = "specimen"
    unit: str = ""
    kind: str = "measured"

    def contains(self, value: float) -> bool:
        """True if ``value`` lies within [min, max] (a NaN value is never inside)."""
        if value is None or not math.isfinite(value):
            return False
        if self.min is not None and value < self.min:
            return False
        return not (self.max is not None and value > self.max)

    def describe(self) -> str:
        """``[a, b] unit`` / ``>= a unit`` / ``<= b unit``."""
        u = f" {self.unit}" if self.unit and self.unit != "1" else ""
        if self.min is not None and self.max is not None:
            return f"[{self.min:.6g}, {self.max:.6g}]{u}"
        if self.min is not None:
            return f">= {self.min:.6g}{u}"
        return f"<= {self.max:.6g}{u}"

    def as_dict(self) -> dict[str, Any]:
        return {"quantity": self.quantity, "min": self.min, "max": self.max,
                "applies_to": self.applies_to, "unit": self.unit, "kind": self.kind}


@dataclass(frozen=True)
class TestConditions:
    """Conditions under which the lot must be tested (SI units).

    Attributes
    ----------
    R : float
        Impactor radius [m].
    M : float
        Moving mass [kg].
    V_min, V_max : float
        Admissible range of each impact's measured velocity [m/s].
    thickness, radius : float
        Specimen thickness and lateral half-size [m] (``inf`` allowed).
    nu : float
        Poisson ratio of the foam, [0, 0.5).
    base : {"bonded", "frictionless"}
    rig_tolerance : float
        Largest relative difference between the rig's R, M and the spec's.
    profile : {"sphere", "paraboloid"} or None
        Impactor profile identification assumes; None: the rig file's.
    standard : str or None
        The test standard or method the lot is tested to (text; None: not stated).
    conditioning_temperature, conditioning_humidity, conditioning_time : float or None
        Specimen conditioning before the test: temperature [K], relative humidity [1],
        duration [s] (None: not stated). TOML keys ``conditioning_temperature_C``,
        ``conditioning_humidity_percent``, ``conditioning_time_h``.
    density : float or None
        Nominal foam density [kg/m^3] (``density_kg_m3``; None: not stated).
    """

    __test__ = False  # not a pytest class despite its name

    R: float
    M: float
    V_min: float
    V_max: float
    thickness: float = math.inf
    radius: float = math.inf
    nu: float = 0.0
    base: str = "bonded"
    rig_tolerance: float = 0.01
    profile: str | None = None
    standard: str | None = None
    conditioning_temperature: float | None = None
    conditioning_humidity: float | None = None
    conditioning_time: float | None = None
    density: float | None = None

    def as_dict(self) -> dict[str, Any]:
        return {"R_m": self.R, "M_kg": self.M, "V_min_m_s": self.V_min, "V_max_m_s": self.V_max,
                "thickness_m": self.thickness, "radius_m": self.radius, "nu": self.nu,
                "base": self.base, "rig_tolerance": self.rig_tolerance,
                "profile": self.profile, "standard": self.standard,
                "conditioning_temperature_K": self.conditioning_temperature,
                "conditioning_humidity": self.conditioning_humidity,
                "conditioning_time_s": self.conditioning_time, "density_kg_m3": self.density}


@dataclass(frozen=True)
class Sampling:
    """How many specimens and impacts a lot needs.

    Attributes
    ----------
    specimens : int
        Specimens per lot.
    impacts_per_specimen : int
        Impacts per specimen.
    min_impacts_per_specimen : int
        Analysable impacts within the test conditions a specimen needs to be evaluated.
    """

    specimens: int
    impacts_per_specimen: int
    min_impacts_per_specimen: int

    def as_dict(self) -> dict[str, Any]:
        return {"specimens": self.specimens, "impacts_per_specimen": self.impacts_per_specimen,
                "min_impacts_per_specimen": self.min_impacts_per_specimen}


@dataclass(frozen=True)
class IdentificationSpec:
    """What to identify and how (only present when the spec checks parameters).

    Attributes
    ----------
    model : str
        A model with master curves (MX, SLS, PL, SRKV, LOG, ...: the registry's).
    bands : tuple of Band
        Bands on identified parameters (may be empty: identification for the report only).
    refine : bool
        Full-trace refinement after the library identification.
    verify : bool
        Re-simulation verification; a failed verification fails the specimen.
    priors : dict
        Auxiliary data: ``Y_Pa``, ``Y_rel_std``, ``lambda_over_E0_per_Pa``,
        ``lambda_over_E0_rel_std``, ``beta``, ``beta_std``.
    verification : dict
        Verification thresholds (names of :class:`labqc.identify.VerificationThresholds`).
    fixed : dict
        Given values of the model's fixed parameters (``[identification.fixed]``; e.g.
        ``{"q": 0.5}`` for FZ), empty for models without.
    """

    model: str
    bands: tuple[Band, ...] = ()
    refine: bool = False
    verify: bool = True
    priors: dict[str, float] = field(default_factory=dict)
    verification: dict[str, float] = field(default_factory=dict)
    fixed: dict[str, float] = field(default_factory=dict)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(model_parameters(self.model))

    def as_dict(self) -> dict[str, Any]:
        out = {"model": self.model, "refine": self.refine, "verify": self.verify,
               "priors": dict(self.priors), "verification": dict(self.verification),
               "bands": [b.as_dict() for b in self.bands]}
        if self.fixed:
            out["fixed"] = dict(self.fixed)
        return out


@dataclass(frozen=True)
class ProductSpec:
    """A validated product specification.

    Attributes
    ----------
    name : str
        Product name.
    code : str
        Short identifier for file names (from ``product.code`` or derived from the name).
    revision : str
    conditions : TestConditions
    sampling : Sampling
    measured : tuple of Band
        Bands on measured quantities.
    identification : IdentificationSpec or None
        ``None``: the spec checks measured quantities only and nothing is identified.
    source : str
        Path of the file (or a description of the text).
    sha256 : str
        SHA-256 of the file's bytes.
    text : str
        The file's text (kept for provenance).
    """

    name: str
    code: str
    revision: str
    conditions: TestConditions
    sampling: Sampling
    measured: tuple[Band, ...] = ()
    identification: IdentificationSpec | None = None
    source: str = ""
    sha256: str = ""
    text: str = field(default="", repr=False, compare=False)

    @property
    def bands(self) -> tuple[Band, ...]:
        """All bands, measured first."""
        ident = self.identification.bands if self.identification else ()
        return tuple(self.measured) + tuple(ident)

    @property
    def needs_identification(self) -> bool:
        """True if the spec asks for identified parameters (identification section given)."""
        return self.identification is not None

    def as_dict(self) -> dict[str, Any]:
        return {
            "name": self.name, "code": self.code, "revision": self.revision,
            "conditions": self.conditions.as_dict(), "sampling": self.sampling.as_dict(),
            "measured": [b.as_dict() for b in self.measured],
            "identification": self.identification.as_dict() if self.identification else None,
            "source": self.source, "sha256": self.sha256,
        }


# ----------------------------------------------------------------------------- validation


class _Table(TomlTable):
    """Spec tables: a bare number is accepted as text (``revision = 1``)."""

    numbers_as_text = True


def _band(name: str, value: Any, file: str, section: str, unit: str, kind: str,
          applies: tuple[str, ...]) -> Band:
    where = f"{file}: {section}.{name}"
    if not isinstance(value, dict):
        raise LabqcError(f"{where} must be a table like {{ min = ..., max = ... }} in {unit}")
    t = _Table(value, file, f"{section}.{name}", {"min", "max", "applies_to"})
    lo = t.number("min", -1e30, 1e30, required=False)
    hi = t.number("max", -1e30, 1e30, required=False)
    if lo is None and hi is None:
        raise LabqcError(f"{where} needs min and/or max (in {unit})")
    if lo is not None and hi is not None and not lo < hi:
        raise LabqcError(f"{where}: min = {lo!r} must be below max = {hi!r}")
    target = t.string("applies_to", choices=applies, default="specimen")
    return Band(quantity=name, min=lo, max=hi, applies_to=target, unit=unit, kind=kind)


def _opt(v: float | None, offset: float, factor: float) -> float | None:
    """An optional TOML value in SI: ``offset + factor * v`` (None stays None)."""
    return None if v is None else offset + factor * v


def _slug(name: str) -> str:
    s = re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-.")
    return s[:64] or "product"


def parse_spec(text: str, source: str = "<spec text>", sha256: str | None = None) -> ProductSpec:
    """Validate a product spec given as TOML text (see the module docstring for the layout).

    Raises
    ------
    LabqcError
        Not TOML, a table or key missing, unknown or outside its allowed range, a band
        without limits or with min >= max, an unknown quantity or model parameter; the
        message names the file, the key and what is allowed.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise LabqcError(f"{source}: not valid TOML ({exc})") from None
    file = source
    allowed_tables = {"product", "conditions", "sampling", "measured", "identification"}
    extra = sorted(set(data) - allowed_tables)
    if extra:
        raise LabqcError(f"{file}: unknown table [{extra[0]}]; allowed tables: "
                         + ", ".join(f"[{t}]" for t in sorted(allowed_tables)))
    for req in ("product", "conditions", "sampling"):
        if req not in data:
            raise LabqcError(f"{file}: the [{req}] table is missing")

    p = _Table(data["product"], file, "product", {"name", "code", "revision", "description"})
    name = p.string("name")
    code = p.string("code", default=_slug(name))
    if not _CODE_RE.match(code):
        raise LabqcError(f"{p.where('code')} = {code!r}; allowed: 1-64 characters "
                         "A-Z a-z 0-9 _ . -")
    revision = p.string("revision", default="1")

    c = _Table(data["conditions"], file, "conditions",
               {"R_m", "M_kg", "V_min_m_s", "V_max_m_s", "thickness_m", "radius_m", "nu", "base",
                "rig_tolerance", "profile", "standard", "conditioning_temperature_C",
                "conditioning_humidity_percent", "conditioning_time_h", "density_kg_m3"})
    v_min = c.number("V_min_m_s", 0.0, 10.0, lo_open=True)
    v_max = c.number("V_max_m_s", 0.0, 10.0, lo_open=True)
    if not v_min < v_max:
        raise LabqcError(f"{file}: conditions.V_min_m_s = {v_min!r} must be below "
                         f"conditions.V_max_m_s = {v_max!r}")
    thickness = c.number("thickness_m", 0.0, 10.0, lo_open=True, allow_inf=True)
    radius = c.number("radius_m", 0.0, 10.0, lo_open=True, allow_inf=True, default=math.inf)
    if math.isinf(thickness):
        radius = math.inf  # a half-space has no lateral face
    cond = TestConditions(
        R=c.number("R_m", 0.0, 1.0, lo_open=True), M=c.number("M_kg", 0.0, 1000.0, lo_open=True),
        V_min=v_min, V_max=v_max, thickness=thickness, radius=radius,
        nu=c.number("nu", 0.0, 0.5, hi_open=True, default=0.0),
        base=c.string("base", choices=("bonded", "frictionless"), default="bonded"),
        rig_tolerance=c.number("rig_tolerance", 0.0, 0.5, default=0.01),
        profile=c.string("profile", choices=PROFILES) if c.has("profile") else None,
        standard=c.string("standard") if c.has("standard") else None,
        conditioning_temperature=_opt(c.number("conditioning_temperature_C", -100.0, 300.0,
                                               required=False), 273.15, 1.0),
        conditioning_humidity=_opt(c.number("conditioning_humidity_percent", 0.0, 100.0,
                                            required=False), 0.0, 0.01),
        conditioning_time=_opt(c.number("conditioning_time_h", 0.0, 1e5, required=False),
                               0.0, 3600.0),
        density=c.number("density_kg_m3", 0.0, 1e5, lo_open=True, required=False))

    s = _Table(data["sampling"], file, "sampling",
               {"specimens", "impacts_per_specimen", "min_impacts_per_specimen"})
    n_imp = s.integer("impacts_per_specimen", 1, 1000)
    sampling = Sampling(specimens=s.integer("specimens", 1, 1000), impacts_per_specimen=n_imp,
                        min_impacts_per_specimen=s.integer("min_impacts_per_specimen", 1,
                                                           n_imp, default=n_imp))

    measured: list[Band] = []
    if "measured" in data:
        m = _Table(data["measured"], file, "measured", None)
        seen: set[str] = set()
        for key, value in m.t.items():
            q = ALIASES.get(key, key)
            if q not in MEASURED_QUANTITIES:
                raise LabqcError(
                    f"{file}: unknown measured quantity measured.{key}; allowed: "
                    + ", ".join(MEASURED_QUANTITIES) + " (aliases: "
                    + ", ".join(f"{a} = {b}" for a, b in ALIASES.items()) + ")")
            if q in seen:
                raise LabqcError(f"{file}: measured.{key} is given twice (as {q})")
            seen.add(q)
            measured.append(_band(q, value, file, "measured", MEASURED_QUANTITIES[q][0],
                                  "measured", _APPLIES))

    ident = None
    if "identification" in data:
        it = _Table(data["identification"], file, "identification",
                    {"model", "refine", "verify", "bands", "verification", "fixed"}
                    | _PRIOR_KEYS)
        model = it.string("model", choices=master_curve_models()).upper()
        params = model_parameters(model)
        info = model_info(model)
        fixed: dict[str, float] = {}
        if "fixed" in it.t or info.fixed:
            ft = _Table(it.t.get("fixed", {}), file, "identification.fixed", set(info.fixed))
            for p in info.fixed_params:
                fixed[p.name] = ft.number(p.name, p.lo, p.hi, lo_open=not p.lo_closed,
                                          hi_open=not p.hi_closed)
        bands: list[Band] = []
        if "bands" in it.t:
            bt = _Table(it.t["bands"], file, "identification.bands", set(params))
            for key, value in bt.t.items():
                bands.append(_band(key, value, file, "identification.bands", params[key],
                                   "identified", ("specimen", "lot")))
        priors: dict[str, float] = {}
        for key, lo, hi in (("Y_Pa", 0.0, 1e12), ("Y_rel_std", 0.0, 1.0),
                            ("lambda_over_E0_per_Pa", 0.0, 1.0),
                            ("lambda_over_E0_rel_std", 0.0, 1.0), ("beta", 0.0, 1.0),
                            ("beta_std", 0.0, 1.0)):
            v = it.number(key, lo, hi, lo_open=True, required=False)
            if v is not None:
                priors[key] = v
        for std_key, value_key in (("Y_rel_std", "Y_Pa"),
                                   ("lambda_over_E0_rel_std", "lambda_over_E0_per_Pa"),
                                   ("beta_std", "beta")):
            if std_key in priors and value_key not in priors:
                raise LabqcError(f"{file}: identification.{std_key} is given without "
                                 f"identification.{value_key}")
        verification: dict[str, float] = {}
        if "verification" in it.t:
            allowed = {"nrmse_u", "err_u_max", "err_t_u", "err_v_final", "err_a_max"}
            vt = _Table(it.t["verification"], file, "identification.verification", allowed)
            for key in vt.t:
                verification[key] = vt.number(key, 0.0, 10.0, lo_open=True)
        ident = IdentificationSpec(model=model, bands=tuple(bands),
                                   refine=it.boolean("refine", False),
                                   verify=it.boolean("verify", True), priors=priors,
                                   verification=verification, fixed=fixed)

    if not measured and (ident is None or not ident.bands):
        raise LabqcError(f"{file}: the spec has no acceptance band; give [measured] bands "
                         "and/or [identification.bands]")
    digest = sha256 or hashlib.sha256(text.encode("utf-8")).hexdigest()
    return ProductSpec(name=name, code=code, revision=revision, conditions=cond,
                       sampling=sampling, measured=tuple(measured), identification=ident,
                       source=source, sha256=digest, text=text)


def load_spec(path: str | Path) -> ProductSpec:
    """Load and validate a product spec file (TOML; layout in the module docstring).

    Raises
    ------
    LabqcError
        The file is missing, unreadable or not UTF-8 TOML, or fails validation
        (:func:`parse_spec`).
    """
    path = Path(path)
    raw = read_limited(path, "spec file")  # a regular file of at most 1 MB
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise LabqcError(f"{path}: not a UTF-8 text file") from None
    return parse_spec(text, source=str(path), sha256=hashlib.sha256(raw).hexdigest())
