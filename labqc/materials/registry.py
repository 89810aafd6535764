"""The model registry: one declaration per creep law, from which every stage derives its facts.

A :class:`ModelInfo` states what labqc needs to know about a creep law beyond its formulas:
its parameters with units and admissible ranges, the modulus the Hertz scales use, the shape
parameter of the master curves and its interpolation coordinate, whether it is a fluid, the
convolution kernel of the half-space solver, the auxiliary data identification can use and
the nodes of its library tables. Materials, the solvers' kernel dispatch, library grids,
identification parameters and bounds, spec parameters, design, report labels and CLI help
read it from here (:func:`model_info`, :func:`master_curve_models`); adding a model is one
material class plus one :func:`register` call in the materials package.

The declarations of the built-in laws stand beside their classes in
:mod:`labqc.materials.models`; this module holds only the types and the registry itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from labqc.errors import LabqcError

__all__ = [
    "Param",
    "ShapeNodes",
    "ModelInfo",
    "register",
    "model_info",
    "registered_models",
    "master_curve_models",
    "COORDINATES",
    "AUX_QUANTITIES",
]

#: Interpolation coordinates of a shape parameter: ``log10`` (log10 s), ``log1m``
#: (-ln(1 - s)) and ``linear`` (s).
COORDINATES = ("log10", "log1m", "linear")

#: Auxiliary quantities a model can declare in ``ModelInfo.aux`` (see
#: :mod:`labqc.identify.priors`).
AUX_QUANTITIES = ("Y_eq", "lambda_over_E0", "beta")


@dataclass(frozen=True)
class Param:
    """One constructor parameter of a material: name, unit, admissible range, meaning.

    Attributes
    ----------
    name : str
        Constructor keyword (``E_inf``, ``gamma``, ``tau`` ...).
    unit : str
        SI unit (``"Pa"``, ``"s"``, ``""`` for dimensionless).
    lo, hi : float
        Bounds of the admissible range (``math.inf`` for none above).
    lo_closed, hi_closed : bool
        Whether the bound itself is admissible.
    doc : str
        Meaning in words (used by help texts and reports).
    symbol : str
        Printable symbol (``"γ"``, ``"τ"``); the name when empty.
    """

    name: str
    unit: str
    lo: float = 0.0
    hi: float = math.inf
    lo_closed: bool = False
    hi_closed: bool = False
    doc: str = ""
    symbol: str = ""

    @property
    def label(self) -> str:
        """Symbol for plots and reports (the name if no symbol is declared)."""
        return self.symbol or self.name

    def range_text(self) -> str:
        """The admissible range as text, e.g. ``[0, 1)`` or ``> 0 Pa``."""
        u = f" {self.unit}" if self.unit else ""
        if math.isinf(self.hi):
            return f"{'>=' if self.lo_closed else '>'} {self.lo:g}{u}"
        lb = "[" if self.lo_closed else "("
        rb = "]" if self.hi_closed else ")"
        return f"{lb}{self.lo:g}, {self.hi:g}{rb}{u}"

    def admits(self, value: float) -> bool:
        """True when ``value`` lies in the admissible range."""
        v = float(value)
        if not math.isfinite(v):
            return False
        ok_lo = v >= self.lo if self.lo_closed else v > self.lo
        ok_hi = v <= self.hi if self.hi_closed else v < self.hi
        return ok_lo and ok_hi


@dataclass(frozen=True)
class ShapeNodes:
    """Nodes of a library shape axis: ``n`` nodes uniform in the parameter's interpolation
    coordinate from ``lo`` to ``hi`` (values rounded to ``digits`` significant digits), plus
    ``extra`` nodes; or the explicit ``values`` when given."""

    lo: float = math.nan
    hi: float = math.nan
    n: int = 0
    extra: tuple[float, ...] = ()
    digits: int = 10
    values: tuple[float, ...] = ()
    #: Interpolation coordinate of the axis (one of :data:`COORDINATES`); None: the model's
    #: shape coordinate for a shape axis, ``linear`` for the axis of a fixed parameter.
    coordinate: str | None = None
    #: The table's Pi_tau_theta axis: ``pi_range`` = (log10 lo, log10 hi) instead of the
    #: grid's default range, ``pi_extra`` = extra Pi_tau_theta nodes (e.g. near a no-rebound
    #: limit, where the look-up cannot interpolate).
    pi_range: tuple[float, float] | None = None
    pi_extra: tuple[float, ...] = ()

    def __post_init__(self):
        if self.coordinate is not None and self.coordinate not in COORDINATES:
            raise LabqcError(f"library nodes: unknown coordinate {self.coordinate!r}; "
                             f"allowed: {', '.join(COORDINATES)}")
        if not self.values and self.n and not (math.isfinite(self.lo) and math.isfinite(self.hi)
                                               and self.lo < self.hi and self.n >= 2):
            raise LabqcError(f"library nodes need lo < hi (finite) and n >= 2, got lo={self.lo}, "
                             f"hi={self.hi}, n={self.n}")

    @property
    def has_nodes(self) -> bool:
        """True when the declaration gives node values (explicit or lo/hi/n)."""
        return bool(self.values) or self.n > 0


@dataclass(frozen=True)
class ModelInfo:
    """Everything labqc derives about one creep law.

    Attributes
    ----------
    key : str
        Model name (``"SRKV"``), as ``material(key, ...)`` and the CLI accept it.
    cls : type
        The material class.
    title : str
        Name in words (``"square-root Kelvin-Voigt solid"``).
    params : tuple of Param
        Constructor parameters in order, without ``nu``.
    modulus : str
        Parameter the Hertz scales use (``material.E_ref``): E, E0 or E_inf.
    modulus_doc : str
        Which modulus that is, in words.
    shape : str or None
        The dimensionless shape parameter of the master curves (None: MX has none).
    shape_coordinate : str or None
        Its interpolation coordinate (one of :data:`COORDINATES`).
    shape_bounds : (float, float) or None
        Range identification may search (a little inside the constructor's range).
    curve_shape_range : (float, float) or None
        Shape range of on-demand master curves (direct simulation).
    plot_shapes : tuple of float
        Shape values drawn by ``labqc library plot``.
    fixed : tuple of str
        Parameters an impact cannot determine and identification takes as given (extra
        library axes), e.g. the fractional order ``q`` of FZ.
    fluid : bool
        True when J grows without bound (no equilibrium modulus).
    kernel : str or None
        Closed-form ∫J kernel of the half-space convolution path (``"SRKV"`` ...); None: the
        model is simulated through its Dirichlet series only.
    dimless_J : callable or None
        E_ref·J(τ·x) as a function ``(x, shape_values) -> array`` for the Dirichlet fit
        (None for models with exact series).
    dimless_J0 : callable or None
        E_ref·J(0+) as a function of the shape values.
    lam_top : float
        Retardation times of the Dirichlet fit reach at least x = lam_top.
    dimless_lam : callable or None
        Retardation times x = lam/tau the Dirichlet fit always includes, as a function of the
        shape values (a narrow creep spectrum the log-spaced times would miss: FZ near q = 1).
    aux : dict of str -> callable
        Auxiliary quantities identification can use as priors, see
        :mod:`labqc.identify.priors`, each as a vectorised function ``(E_ref, shape) ->
        value`` of the reference modulus [Pa] and the shape value: ``Y_eq`` gives the
        *equilibrium modulus* E_eq [Pa] (linear in E_ref; the prior divides by 1 - nu²),
        ``lambda_over_E0`` [1/Pa], ``beta`` [-]. ``tau`` and ``E_ref`` apply to every model
        and are not listed.
    aux_advice : str
        What to give instead when an auxiliary quantity does not apply (for messages).
    library : dict
        Library shape nodes: ``{"halfspace": ShapeNodes, "layer": ShapeNodes,
        "quick": ShapeNodes}``; the master-curve tables of this model (a kind left out has no
        table in that grid: ``quick`` is the small smoke-test grid).
    fixed_nodes : dict
        Nodes of the extra library axis of every fixed parameter: name -> ShapeNodes (the
        same nodes for every table kind) or name -> ``{kind: ShapeNodes}`` (kinds as in
        ``library``). Every parameter of ``fixed`` of a model with master curves needs them.
    color : str
        Matplotlib colour of the model in comparison plots.
    """

    key: str
    cls: type
    title: str
    params: tuple[Param, ...]
    modulus: str
    modulus_doc: str
    shape: str | None = None
    shape_coordinate: str | None = None
    shape_bounds: tuple[float, float] | None = None
    curve_shape_range: tuple[float, float] | None = None
    plot_shapes: tuple[float, ...] = ()
    fixed: tuple[str, ...] = ()
    fluid: bool = False
    kernel: str | None = None
    dimless_J: Any = None
    dimless_J0: Any = None
    lam_top: float = 0.0
    dimless_lam: Any = None
    aux: dict[str, Any] = field(default_factory=dict)
    aux_advice: str = ""
    library: dict[str, ShapeNodes] = field(default_factory=dict)
    fixed_nodes: dict[str, Any] = field(default_factory=dict)
    color: str = "k"

    def __post_init__(self):
        names = [p.name for p in self.params]
        if self.modulus not in names:
            raise LabqcError(f"model {self.key}: modulus {self.modulus!r} is not a parameter")
        if self.shape is not None and self.shape not in names:
            raise LabqcError(f"model {self.key}: shape {self.shape!r} is not a parameter")
        if (self.shape is None) != (self.shape_coordinate is None):
            raise LabqcError(f"model {self.key}: a shape parameter needs a coordinate")
        if self.shape_coordinate is not None and self.shape_coordinate not in COORDINATES:
            raise LabqcError(f"model {self.key}: unknown coordinate {self.shape_coordinate!r}")
        for f in self.fixed:
            if f not in names:
                raise LabqcError(f"model {self.key}: fixed parameter {f!r} is not a parameter")
            if f in (self.modulus, self.shape, "tau"):
                raise LabqcError(f"model {self.key}: {f} is identified, it cannot be fixed")
        for f in self.fixed_nodes:
            if f not in self.fixed:
                raise LabqcError(f"model {self.key}: fixed_nodes names {f!r}, which is not a "
                                 f"fixed parameter ({', '.join(self.fixed) or 'none'})")
        if self.library:
            missing = [f for f in self.fixed if f not in self.fixed_nodes]
            if missing:
                raise LabqcError(f"model {self.key}: the library tables need fixed_nodes for "
                                 f"{', '.join(missing)}")
        bad = sorted(set(self.aux) - set(AUX_QUANTITIES))
        if bad:
            raise LabqcError(f"model {self.key}: unknown auxiliary quantity {bad}; allowed: "
                             f"{', '.join(AUX_QUANTITIES)}")

    # -- derived facts ---------------------------------------------------------------------------
    @property
    def param_names(self) -> tuple[str, ...]:
        """Constructor parameter names in order (without ``nu``)."""
        return tuple(p.name for p in self.params)

    def param(self, name: str) -> Param:
        """The :class:`Param` called ``name``."""
        for p in self.params:
            if p.name == name:
                return p
        raise LabqcError(f"model {self.key} has no parameter {name!r}; it has "
                         f"{', '.join(self.param_names)}")

    @property
    def units(self) -> dict[str, str]:
        """Unit of every parameter (``""`` -> ``"1"`` for dimensionless, as specs write it)."""
        return {p.name: (p.unit or "1") for p in self.params}

    @property
    def shape_param(self) -> Param | None:
        """The shape parameter's declaration (None for models without one)."""
        return None if self.shape is None else self.param(self.shape)

    @property
    def shape_range(self) -> tuple[float, float] | None:
        """The constructor's admissible shape range (bounds), or None."""
        p = self.shape_param
        return None if p is None else (p.lo, p.hi)

    @property
    def has_master_curves(self) -> bool:
        """True when the library holds tables of this model."""
        return bool(self.library)

    @property
    def fixed_params(self) -> tuple[Param, ...]:
        """Declarations of the fixed parameters, in ``fixed`` order."""
        return tuple(self.param(f) for f in self.fixed)

    @property
    def identified(self) -> tuple[str, ...]:
        """Parameters identification determines, in its order: modulus, [shape], tau."""
        if self.shape is None:
            return (self.modulus, "tau")
        return (self.modulus, self.shape, "tau")

    def fixed_axis_nodes(self, name: str, kind: str) -> ShapeNodes:
        """The nodes of fixed parameter ``name`` in the tables of ``kind`` (a ``library``
        key: halfspace, layer, quick)."""
        if name not in self.fixed_nodes:
            raise LabqcError(f"model {self.key} declares no library nodes for {name!r}")
        d = self.fixed_nodes[name]
        if isinstance(d, ShapeNodes):
            return d
        if kind not in d:
            raise LabqcError(f"model {self.key} declares no {kind} library nodes for {name!r}")
        return d[kind]

    def check_fixed(self, fixed) -> dict[str, float]:
        """Validate values of the fixed parameters: every one given, in its range, no other.

        Returns the values as floats in ``fixed`` order; raises a LabqcError naming what is
        missing, unknown or out of range.
        """
        fixed = dict(fixed or {})
        unknown = sorted(set(fixed) - set(self.fixed))
        if unknown:
            allowed = ", ".join(self.fixed) if self.fixed else "none (it has no fixed parameter)"
            raise LabqcError(f"model {self.key}: {', '.join(unknown)} cannot be given as a "
                             f"fixed parameter; allowed: {allowed}")
        missing = [f for f in self.fixed if f not in fixed]
        if missing:
            raise LabqcError(
                f"model {self.key} needs the fixed parameter(s) "
                + ", ".join(f"{f} {self.param(f).range_text()}" for f in missing)
                + ": impacts do not determine them; give e.g. "
                + " ".join(f"{f}=VALUE" for f in missing))
        out = {}
        for p in self.fixed_params:
            v = fixed[p.name]
            try:
                v = float(v)
            except (TypeError, ValueError):
                raise LabqcError(f"model {self.key}: {p.name} must be a number, got "
                                 f"{v!r}") from None
            if not p.admits(v):
                raise LabqcError(f"model {self.key}: {p.name} must lie in {p.range_text()}, "
                                 f"got {v!r}")
            out[p.name] = v
        return out


_REGISTRY: dict[str, ModelInfo] = {}


def register(info: ModelInfo) -> ModelInfo:
    """Add a model to the registry (its key must be new) and return it."""
    if not isinstance(info, ModelInfo):
        raise LabqcError(f"register() takes a ModelInfo, got {type(info).__name__}")
    if getattr(info.cls, "name", info.key) != info.key:
        raise LabqcError(f"model {info.key}: its class {info.cls.__name__} is called "
                         f"{info.cls.name!r}")
    if info.key in _REGISTRY and _REGISTRY[info.key] is not info:
        raise LabqcError(f"model {info.key} is registered already")
    _REGISTRY[info.key] = info
    return info


def registered_models() -> tuple[str, ...]:
    """Keys of every registered model, in registration order."""
    return tuple(_REGISTRY)


def master_curve_models() -> tuple[str, ...]:
    """Keys of the models with master-curve tables (the identifiable ones), in order."""
    return tuple(k for k, m in _REGISTRY.items() if m.has_master_curves)


def model_info(key: str) -> ModelInfo:
    """The declaration of model ``key`` (case-insensitive; class names accepted)."""
    k = str(key).strip().upper()
    if k in _REGISTRY:
        return _REGISTRY[k]
    for m in _REGISTRY.values():
        if m.cls.__name__.upper() == k:
            return m
    raise LabqcError(f"unknown material model {key!r}; allowed: "
                     f"{', '.join(registered_models())}")
