"""One description of the test: impactor, specimen, sensor and the rig that holds them.

Every stage reads the test from these types -- acquisition and the simulated rig,
analysis, identification, QC, the library's reference conditions -- so a fact about the rig
is stated once, in its calibration file, and nowhere else. The reference rig is the shipped
``calibration/rig-reference.toml`` (:func:`reference_rig`); no module restates its numbers.

* :class:`Impactor` -- rigid impactor on its sled: radius R [m], moving mass M [kg], profile
  (``"sphere"``: the hemispherical impactor as it is; ``"paraboloid"``: Hertz's approximation
  z = r²/(2R)), rail friction force [N], and an impact velocity V [m/s] (for a rig: the
  nominal one; for a simulation: the one simulated);
* :class:`Specimen` -- thickness H [m], lateral radius [m], Poisson ratio, base condition;
  ``thickness = inf`` is a half-space (the one rule: an infinitely thick specimen has an
  infinite radius; :meth:`Specimen.with_changes` applies it when options change one of them);
* :class:`Sensor` -- the laser sensor's model, measuring range, rate and mounting calibration
  (sign, scale, offset) and the calibrated specimen-surface position;
* :class:`Rig` -- name, impactor, sensor, specimen and provenance (file, SHA-256, text).

Rig file layout (TOML; every key carries its unit in its name; values SI after loading)::

    [rig]
    name = "reference"           # free text
    M_kg = 6.28                  # sled + impactor mass, (0, 1000] kg
    R_m = 0.025                  # impactor radius, (0, 1] m
    friction_N = 0.42076         # nominal rail friction force, [0, 1000] N
    profile = "sphere"           # optional: "sphere" (default) | "paraboloid"
    V_m_s = 0.285                # optional: nominal impact velocity, (0, 100] m/s

    [sensor]                     # or: sensor_file = "sensor-xyz.toml" in [rig]
    model = "ILD1420-50"         # maker's model; a "-NN" suffix must match the range in mm
    measuring_range_m = 0.05     # (0, 10] m
    sign = 1                     # +1: reading increases toward the specimen, -1: decreases
    offset_m = 0.0               # optional, default 0; [-10, 10] m
    scale = 1.0                  # optional, default 1; [0.5, 2]
    sample_rate_Hz = 1000.0      # optional, default 1000 (an ILD1420 rate); (0, 1e6] Hz
    surface_position_m = 0.0312  # optional; calibrated position of first touch, [-10, 10] m

    [specimen]                   # optional; defaults below
    thickness_m = 0.1            # (0, 10] m or inf (half-space); default inf
    radius_m = 0.2               # (0, 10] m or inf; default inf (ignored for a half-space)
    nu = 0.0                     # [0, 0.5); default 0
    base = "bonded"              # "bonded" | "frictionless"; default "bonded"

A standalone sensor calibration file holds the ``[sensor]`` table alone; it is read by
:func:`load_sensor` and can be referenced from a rig file by ``sensor_file`` (a path relative
to the rig file). Keys given in the rig's own ``[sensor]`` table override the referenced file.

Calibration formula (sensor reading ``d`` [m] as the sensor reports it, after the maker's
scaling, to the calibrated sled position ``x`` [m], increasing toward the specimen)::

    x = sign * scale * d + offset
"""

from __future__ import annotations

import functools
import hashlib
import math
import re
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from labqc._toml import MAX_TOML_BYTES, TomlTable, read_limited
from labqc.errors import LabqcError

__all__ = [
    "impactor_warnings",
    "Impactor",
    "Specimen",
    "Sensor",
    "Rig",
    "PROFILES",
    "BASES",
    "load_rig",
    "load_sensor",
    "parse_rig",
    "reference_rig",
    "reference_rig_path",
    "stored_rig",
]

#: Impactor profiles: the exact sphere (Sneddon) and Hertz's paraboloid.
PROFILES = ("paraboloid", "sphere")
#: Base conditions of a finite specimen on its backing plate.
BASES = ("bonded", "frictionless")

_RIG_KEYS = {"name", "M_kg", "R_m", "friction_N", "sensor_file", "profile", "V_m_s"}
_SENSOR_KEYS = {
    "model",
    "measuring_range_m",
    "sign",
    "offset_m",
    "scale",
    "sample_rate_Hz",
    "surface_position_m",
}
_SPECIMEN_KEYS = {"thickness_m", "radius_m", "nu", "base"}


def _finite_positive(name: str, value: Any, unit: str) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise LabqcError(f"{name} must be a number in {unit}, got {value!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise LabqcError(f"{name} must be a finite number > 0 {unit}, got {value!r}")
    return value


# ----------------------------------------------------------------------------- the reference
def reference_rig_path() -> Path:
    """Path of the reference-rig file: ``calibration/rig-reference.toml`` in a source checkout,
    else the copy installed with the package (``labqc/data/rig-reference.toml``; a test keeps
    the two identical)."""
    here = Path(__file__).resolve().parent
    repo = here.parent / "calibration" / "rig-reference.toml"
    return repo if repo.is_file() else here / "data" / "rig-reference.toml"


@functools.cache
def reference_rig() -> Rig:
    """The reference rig, loaded (once) from its shipped calibration file."""
    return load_rig(reference_rig_path())


def _ref_R() -> float:
    return reference_rig().impactor.R


def _ref_M() -> float:
    return reference_rig().impactor.M


def _ref_V() -> float:
    return reference_rig().impactor.V


# ----------------------------------------------------------------------------- the types
@dataclass(frozen=True)
class Impactor:
    """The rigid impactor on its sled.

    Parameters
    ----------
    R : float
        Radius of the hemispherical impactor [m] (default: the reference rig's).
    M : float
        Moving mass (sled + impactor) [kg] (default: the reference rig's).
    V : float
        Velocity at contact onset [m/s] (default: the reference rig's nominal velocity).
    friction : float
        Constant rail-friction force opposing the motion [N] (0 for none); the rig file and
        JSON call it ``friction_N``.
    shape : {"paraboloid", "sphere"}
        Profile: Hertz's paraboloid z = r²/(2R) or the exact sphere (Sneddon); also
        readable as :attr:`profile`.
    """

    R: float = field(default_factory=_ref_R)
    M: float = field(default_factory=_ref_M)
    V: float = field(default_factory=_ref_V)
    friction: float = 0.0
    shape: str = "paraboloid"

    def __post_init__(self):
        object.__setattr__(self, "R", _finite_positive("impactor radius R", self.R, "m"))
        object.__setattr__(self, "M", _finite_positive("impactor mass M", self.M, "kg"))
        object.__setattr__(self, "V", _finite_positive("impact velocity V", self.V, "m/s"))
        try:
            f = float(self.friction)
        except (TypeError, ValueError):
            raise LabqcError(f"friction must be a force in N, got {self.friction!r}") from None
        if not (math.isfinite(f) and f >= 0):
            raise LabqcError(f"friction must be a finite force >= 0 N, got {self.friction!r}")
        object.__setattr__(self, "friction", f)
        if self.shape not in PROFILES:
            raise LabqcError(f"shape (impactor profile) must be one of {', '.join(PROFILES)}; "
                             f"got {self.shape!r}")

    @property
    def profile(self) -> str:
        """The impactor profile (``"sphere"`` or ``"paraboloid"``), the same as ``shape``."""
        return self.shape

    @property
    def friction_N(self) -> float:
        """Rail friction force [N] (the same as ``friction``)."""
        return self.friction

    def at(self, V: float) -> Impactor:
        """The same impactor arriving at velocity ``V`` [m/s]."""
        return replace(self, V=V)

    def as_dict(self) -> dict[str, Any]:
        """JSON-style dictionary (keys as in ``ImpactResult.summary()``)."""
        return {"R": self.R, "M": self.M, "V": self.V, "friction": self.friction,
                "shape": self.shape}


@dataclass(frozen=True)
class Specimen:
    """The foam specimen.

    Parameters
    ----------
    thickness : float
        Thickness H [m]; ``inf`` for a half-space.
    radius : float
        Lateral radius of the (cylindrical) specimen [m]; ``inf`` for unbounded. A specimen
        of infinite thickness must have an infinite radius (a half-space).
    base : {"bonded", "frictionless"}
        Condition at the specimen's base (finite thickness only).
    nu : float
        Poisson ratio of the foam, [0, 0.5). Identification builds its materials with it;
        the solvers take the material's own ``nu``.
    """

    thickness: float = math.inf
    radius: float = math.inf
    base: str = "bonded"
    nu: float = 0.0

    def __post_init__(self):
        for name in ("thickness", "radius"):
            value = getattr(self, name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise LabqcError(f"specimen {name} must be a number in m, got {value!r}") from None
            if math.isnan(value) or value <= 0:
                raise LabqcError(f"specimen {name} must be > 0 m (inf allowed), got {value!r}")
            object.__setattr__(self, name, value)
        if self.base not in BASES:
            raise LabqcError(f"base must be one of {', '.join(BASES)}; got {self.base!r}")
        if math.isinf(self.thickness) and not math.isinf(self.radius):
            raise LabqcError("a specimen of infinite thickness must also have an infinite "
                             f"radius (a half-space); got radius {self.radius!r} m")
        try:
            nu = float(self.nu)
        except (TypeError, ValueError):
            raise LabqcError(f"Poisson ratio nu must be a number, got {self.nu!r}") from None
        if not 0.0 <= nu < 0.5:
            raise LabqcError(f"Poisson ratio nu must lie in [0, 0.5), got {self.nu!r}")
        object.__setattr__(self, "nu", nu)

    @property
    def is_halfspace(self) -> bool:
        """True for an infinitely thick, unbounded specimen."""
        return math.isinf(self.thickness)

    def with_changes(self, *, thickness: float | None = None, radius: float | None = None,
                     nu: float | None = None, base: str | None = None) -> Specimen:
        """A copy with the given values changed (``None``: keep).

        An infinite ``thickness`` given without a ``radius`` makes a half-space (the radius
        becomes infinite): ``--thickness inf`` on a rig with a finite block means "treat it
        as a half-space".
        """
        t = self.thickness if thickness is None else float(thickness)
        r = self.radius if radius is None else float(radius)
        if thickness is not None and radius is None and math.isinf(t):
            r = math.inf
        return Specimen(thickness=t, radius=r, base=self.base if base is None else base,
                        nu=self.nu if nu is None else nu)

    def describe(self) -> str:
        """In words, e.g. ``"half-space"`` or ``"100 mm x 400 mm block, bonded"``."""
        if self.is_halfspace:
            return "half-space"
        lateral = "unbounded layer" if math.isinf(self.radius) else \
            f"{2e3 * self.radius:g} mm wide block"
        return f"{1e3 * self.thickness:g} mm thick {lateral}, {self.base} base"

    def as_dict(self) -> dict[str, Any]:
        """TOML-style dictionary (keys with units)."""
        return {
            "thickness_m": self.thickness,
            "radius_m": self.radius,
            "nu": self.nu,
            "base": self.base,
        }


@dataclass(frozen=True)
class Sensor:
    """Laser displacement sensor: model, range, rate and mounting calibration.

    Attributes
    ----------
    model : str
        Maker's model name, e.g. ``"ILD1420-50"``.
    measuring_range : float
        Measuring range MR [m] (0.05 for an ILD1420-50).
    sign : int
        +1 if the sensor reading increases as the sled moves toward the specimen, else -1.
    offset : float
        Position offset [m] added after sign and scale (see :meth:`to_position`).
    scale : float
        Dimensionless gain correction (1 for the maker's calibration).
    sample_rate : float
        Nominal measuring rate [Hz].
    surface_position : float or None
        Calibrated position [m] at which the impactor touches the specimen surface, if known.
    """

    model: str
    measuring_range: float
    sign: int = 1
    offset: float = 0.0
    scale: float = 1.0
    sample_rate: float = 1000.0
    surface_position: float | None = None

    def to_position(self, reading_m):
        """Calibrated sled position [m] from a sensor reading [m].

        ``x = sign * scale * reading_m + offset``; works element-wise on arrays (NaN stays NaN).
        """
        return self.sign * self.scale * np.asarray(reading_m, dtype=float) + self.offset

    def to_reading(self, position_m):
        """Inverse of :meth:`to_position`: the sensor reading [m] for a position [m]."""
        return (np.asarray(position_m, dtype=float) - self.offset) / (self.sign * self.scale)

    def as_dict(self) -> dict[str, Any]:
        """TOML-style dictionary (keys with units), e.g. for HDF5 attributes."""
        out: dict[str, Any] = {
            "model": self.model,
            "measuring_range_m": self.measuring_range,
            "sign": self.sign,
            "offset_m": self.offset,
            "scale": self.scale,
            "sample_rate_Hz": self.sample_rate,
        }
        if self.surface_position is not None:
            out["surface_position_m"] = self.surface_position
        return out


@dataclass(frozen=True)
class Rig:
    """One impact rig as described by its calibration file.

    Attributes
    ----------
    name : str
        Rig name.
    impactor : Impactor
        The impactor (R, M, profile, nominal rail friction, nominal impact velocity).
    sensor : Sensor
    specimen : Specimen
        The specimen normally tested on the rig.
    source : str
        Path of the file it was loaded from ("" if built in code).
    sha256 : str
        SHA-256 of the file's bytes (hex), for provenance.
    text : str
        The file's text (stored in trace files).
    """

    name: str
    impactor: Impactor
    sensor: Sensor
    specimen: Specimen = Specimen()
    source: str = ""
    sha256: str = ""
    text: str = field(default="", repr=False, compare=False)

    # the rig's scalars under the names the older RigCalibration used
    @property
    def M(self) -> float:
        """Moving mass [kg]."""
        return self.impactor.M

    @property
    def R(self) -> float:
        """Impactor radius [m]."""
        return self.impactor.R

    @property
    def friction_force(self) -> float:
        """Nominal rail friction force [N]."""
        return self.impactor.friction

    @property
    def profile(self) -> str:
        """Impactor profile."""
        return self.impactor.shape

    def with_changes(self, *, R: float | None = None, M: float | None = None,
                     friction: float | None = None, profile: str | None = None,
                     specimen: Specimen | None = None, source: str | None = None) -> Rig:
        """A copy with impactor values or the specimen changed (``None``: keep)."""
        imp = self.impactor
        kw = {k: v for k, v in (("R", R), ("M", M), ("friction", friction),
                                ("shape", profile)) if v is not None}
        return replace(self, impactor=replace(imp, **kw) if kw else imp,
                       specimen=self.specimen if specimen is None else specimen,
                       source=self.source if source is None else source)

    def as_dict(self) -> dict[str, Any]:
        """Nested TOML-style dictionary plus provenance (``source``, ``sha256``)."""
        return {
            "rig": {
                "name": self.name,
                "M_kg": self.M,
                "R_m": self.R,
                "friction_N": self.friction_force,
                "profile": self.profile,
                "V_m_s": self.impactor.V,
            },
            "sensor": self.sensor.as_dict(),
            "specimen": self.specimen.as_dict(),
            "source": self.source,
            "sha256": self.sha256,
        }


# ----------------------------------------------------------------------------- loading
#: Largest sensor file a rig text stored in a data file may name (beside that file) [bytes].
MAX_STORED_SENSOR_BYTES = 64_000


def _read_toml(path: Path, limit: int = MAX_TOML_BYTES) -> tuple[dict[str, Any], str, str]:
    raw = read_limited(path, "calibration file", limit)
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise LabqcError(f"{path}: not valid TOML ({exc})") from None
    return data, str(path), hashlib.sha256(raw).hexdigest()


def _sensor_from_table(table: dict[str, Any], file: str) -> Sensor:
    r = TomlTable(table, file, "sensor", _SENSOR_KEYS)
    model = r.string("model")
    mr = r.number("measuring_range_m", 0.0, 10.0, lo_open=True)
    m = re.search(r"-(\d+(?:\.\d+)?)$", model)
    if m is not None and not math.isclose(float(m.group(1)) * 1e-3, mr, rel_tol=1e-9):
        raise LabqcError(
            f"{file}: sensor.measuring_range_m = {mr!r} does not match the model {model!r} "
            f"({float(m.group(1)):g} mm = {float(m.group(1)) * 1e-3:g} m)"
        )
    if "sign" not in table:
        raise LabqcError(f"{file}: sensor.sign is missing; allowed: 1 | -1")
    sign = table["sign"]
    if isinstance(sign, bool) or sign not in (1, -1):
        raise LabqcError(f"{file}: sensor.sign = {sign!r} is not allowed; allowed: 1 | -1")
    return Sensor(
        model=model,
        measuring_range=mr,
        sign=int(sign),
        offset=r.number("offset_m", -10.0, 10.0, default=0.0),
        scale=r.number("scale", 0.5, 2.0, default=1.0),
        sample_rate=r.number("sample_rate_Hz", 0.0, 1e6, lo_open=True, default=1000.0),
        surface_position=r.number("surface_position_m", -10.0, 10.0, required=False),
    )


def load_sensor(path: str | Path) -> Sensor:
    """Load and validate a standalone sensor calibration file (a ``[sensor]`` table).

    Raises
    ------
    LabqcError
        File missing or not TOML, or a key missing, unknown or out of its allowed range; the
        message names the file, the key and the allowed range.
    """
    path = Path(path)
    data, file, _ = _read_toml(path)
    extra = sorted(set(data) - {"sensor"})
    if extra:
        raise LabqcError(f"{file}: unknown table [{extra[0]}]; a sensor file holds [sensor] only")
    if "sensor" not in data:
        raise LabqcError(f"{file}: the [sensor] table is missing")
    return _sensor_from_table(data["sensor"], file)


def load_rig(path: str | Path) -> Rig:
    """Load and validate a rig calibration file (see the module docstring for its layout).

    Parameters
    ----------
    path : str or Path
        The TOML file, e.g. ``calibration/rig-reference.toml``.

    Returns
    -------
    Rig
        SI values, with the file's path and SHA-256 for provenance.

    Raises
    ------
    LabqcError
        File missing or not TOML, or a key missing, unknown or out of its allowed range; the
        message names the file, the key and the allowed range.
    """
    path = Path(path)
    data, file, sha = _read_toml(path)
    return _rig_from_data(data, file, sha, path.parent, path.read_text(encoding="utf-8"))


def parse_rig(text: str, source: str = "<rig text>", base_dir: str | Path | None = None
              ) -> Rig:
    """Validate rig calibration TOML given as text (e.g. the copy stored in a trace file).

    ``sha256`` is that of the UTF-8 text, so it equals the original file's when the text is
    the file's content. The text is untrusted: a ``rig.sensor_file`` in it is refused, unless
    ``base_dir`` (the folder of the data file the text came from) is given; then it is read
    only when it names a regular file inside that folder of at most
    :data:`MAX_STORED_SENSOR_BYTES` bytes.
    """
    if not isinstance(text, str):
        raise LabqcError(f"{source}: the rig calibration is not TOML text (a "
                         f"{type(text).__name__})")
    raw = text.encode("utf-8")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise LabqcError(f"{source}: not valid TOML ({exc})") from None
    return _rig_from_data(data, source, hashlib.sha256(raw).hexdigest(),
                          None if base_dir is None else Path(base_dir), text, untrusted=True)


def _sensor_path(ref: str, file: str, base_dir: Path | None, untrusted: bool) -> Path:
    """Where ``rig.sensor_file = ref`` points; for an untrusted (stored) rig text only a file
    inside ``base_dir``, else refused."""
    if not untrusted:
        return (base_dir / ref) if not Path(ref).is_absolute() else Path(ref)
    if base_dir is None:
        raise LabqcError(
            f"{file}: rig.sensor_file = {ref!r} names a file, and a rig text stored in a data "
            f"file may not open files; give the rig calibration with --rig")
    base = base_dir.resolve()
    target = (base / ref).resolve()
    if Path(ref).is_absolute() or not target.is_relative_to(base):
        raise LabqcError(
            f"{file}: rig.sensor_file = {ref!r} is outside the data file's folder {base}; a "
            f"stored rig text may name only a sensor file beside it; give --rig")
    return target


def stored_rig(meta: dict[str, Any] | None, name: str) -> tuple[Rig, str] | tuple[None, None]:
    """The rig file stored in an acquired trace (its ``/calibration`` ``rig_toml``) and the
    source label ``"<name> (stored)"``, or ``(None, None)`` when the trace holds none
    (a CSV trace)."""
    cal = (meta or {}).get("calibration")
    if isinstance(cal, dict) and cal.get("rig_toml"):
        src = f"{name} (stored)"
        return parse_rig(cal["rig_toml"], source=src), src
    return None, None


def _rig_from_data(data: dict[str, Any], file: str, sha: str, base_dir: Path | None,
                   text: str, untrusted: bool = False) -> Rig:
    extra = sorted(set(data) - {"rig", "sensor", "specimen"})
    if extra:
        raise LabqcError(
            f"{file}: unknown table [{extra[0]}]; allowed tables: [rig], [sensor], [specimen]"
        )
    if "rig" not in data:
        raise LabqcError(f"{file}: the [rig] table is missing")
    r = TomlTable(data["rig"], file, "rig", _RIG_KEYS)
    name = r.string("name")
    M = r.number("M_kg", 0.0, 1000.0, lo_open=True)
    R = r.number("R_m", 0.0, 1.0, lo_open=True)
    friction = r.number("friction_N", 0.0, 1000.0)
    profile = r.string("profile", choices=PROFILES, default="sphere")
    V = r.number("V_m_s", 0.0, 100.0, lo_open=True, required=False)

    sensor_table: dict[str, Any] = {}
    sensor_file = file
    if r.has("sensor_file"):
        ref = r.string("sensor_file")
        ref_path = _sensor_path(ref, file, base_dir, untrusted)
        sdata, sensor_file, _ = _read_toml(
            ref_path, MAX_STORED_SENSOR_BYTES if untrusted else MAX_TOML_BYTES)
        if "sensor" not in sdata:
            raise LabqcError(f"{sensor_file}: the [sensor] table is missing "
                             f"(referenced by {file}: rig.sensor_file)")
        sensor_table.update(sdata["sensor"])
    if "sensor" in data:
        if not isinstance(data["sensor"], dict):
            raise LabqcError(f"{file}: [sensor] must be a table")
        sensor_table.update(data["sensor"])
        sensor_file = file if not r.has("sensor_file") else f"{file} (+ {sensor_file})"
    if not sensor_table:
        raise LabqcError(f"{file}: the [sensor] table is missing (or give rig.sensor_file)")
    sensor = _sensor_from_table(sensor_table, sensor_file)

    s = TomlTable(data.get("specimen", {}), file, "specimen", _SPECIMEN_KEYS)
    thickness = s.number("thickness_m", 0.0, 10.0, lo_open=True, allow_inf=True,
                         default=math.inf)
    radius = s.number("radius_m", 0.0, 10.0, lo_open=True, allow_inf=True, default=math.inf)
    specimen = Specimen(
        nu=s.number("nu", 0.0, 0.5, hi_open=True, default=0.0),
        base=s.string("base", choices=BASES, default="bonded"),
    ).with_changes(thickness=thickness, radius=None if math.isinf(thickness) else radius)
    if V is None:  # nominal velocity not stated: the middle of the rig's usual range
        V = reference_rig().impactor.V if file != str(reference_rig_path()) else math.nan
    try:
        impactor = Impactor(R=R, M=M, V=V, friction=friction, shape=profile)
    except LabqcError as exc:
        raise LabqcError(f"{file}: {exc}") from None
    return Rig(name=name, impactor=impactor, sensor=sensor, specimen=specimen, source=file,
               sha256=sha, text=text)


def _rel_differs(a, b, rtol: float = 1e-6) -> bool:
    try:
        a, b = float(a), float(b)
    except (TypeError, ValueError):
        return False
    if math.isinf(a) or math.isinf(b):
        return a != b
    return abs(a - b) > rtol * max(abs(a), abs(b))


def impactor_warnings(meta: dict | None, *, M: float | None, R: float | None,
                      what: str = "identification") -> list[str]:
    """Where the assumed sled mass ``M`` [kg] or impactor radius ``R`` [m] differ (by more
    than 1e-4) from those a simulated trace (``/simulation``) was made with."""
    sim = (meta or {}).get("simulation")
    imp = sim.get("impactor") if isinstance(sim, dict) else None
    if not isinstance(imp, dict):
        return []
    out = []
    for key, unit, name, mine in (("M", "kg", "mass", M), ("R", "m", "radius", R)):
        if mine is not None and key in imp and _rel_differs(imp[key], mine, 1e-4):
            out.append(f"the trace was simulated with an impactor {name} {key} = "
                       f"{float(imp[key]):.6g} {unit}; {what} assumes {float(mine):.6g} {unit}")
    return out
