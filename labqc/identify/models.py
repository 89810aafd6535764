"""Parameterisation of the creep laws for identification.

Each model is identified in the coordinates ``q = (ln E_ref, c, ln tau)``: the logarithm of
the reference modulus (``material.E_ref``: E for MX, E0 for SLS/PL/LOG, E_inf for SRKV), the
shape parameter in the interpolation coordinate of the master curves (``c``; none for MX) and
the logarithm of the characteristic time. The shape coordinates are the registry's
(``ModelInfo.shape_coordinate``): ``-ln(1 - s)`` for SLS alpha and SRKV gamma, ``log10`` for
LOG lam, linear for PL beta. Every coordinate maps the admissible range onto an interval, so
box bounds keep parameters physical.

A model's *fixed* parameters (``ModelInfo.fixed``, e.g. the fractional order q of FZ) are not
identified: an impact does not determine them. They are given (``model_spec("FZ",
fixed={"q": 0.5})``) and carried through as known values: every parameter dict the
identification returns holds them, with zero uncertainty.

Every fact comes from the model registry (:mod:`labqc.materials.registry`), so a newly
registered model with master curves is identifiable without a change here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from labqc.errors import LabqcError
from labqc.library.grid import from_coord, to_coord
from labqc.library.groups import check_model
from labqc.materials.registry import master_curve_models, model_info
from labqc.materials import material

__all__ = ["ModelSpec", "model_spec", "IDENTIFIABLE_MODELS", "identifiable_models"]


def identifiable_models() -> tuple[str, ...]:
    """Models the identification handles: the registered models with master curves."""
    return master_curve_models()


def __getattr__(name: str):
    # IDENTIFIABLE_MODELS follows the registry (computed at each access)
    if name == "IDENTIFIABLE_MODELS":
        return identifiable_models()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@dataclass(frozen=True)
class ModelSpec:
    """Names, coordinates and bounds of one model.

    Attributes
    ----------
    name : str
        The model key (MX, SLS, PL, SRKV, LOG, ...: a registered model with master curves).
    modulus_key : str
        Constructor keyword of the reference modulus (E, E0 or E_inf).
    shape_key : str or None
        Constructor keyword of the shape parameter (alpha, beta, gamma, lam; None for MX).
    coordinate : str or None
        Interpolation coordinate of the shape parameter (``log1m``, ``log10``, ``linear``).
    shape_bounds : (float, float) or None
        Admissible shape range used as bounds.
    fluid : bool
        True for the fluids (MX, PL, LOG: no equilibrium modulus).
    fixed : tuple of (str, float)
        The given values of the model's fixed parameters (``ModelInfo.fixed``), in order;
        empty for models without (and for a spec made without them, which can describe but
        not identify such a model: :meth:`require_fixed`).
    """

    name: str
    modulus_key: str
    shape_key: str | None
    coordinate: str | None
    shape_bounds: tuple[float, float] | None
    fluid: bool
    fixed: tuple[tuple[str, float], ...] = ()

    @property
    def fixed_names(self) -> tuple[str, ...]:
        """Names of the model's fixed parameters (given or not), from the registry."""
        return model_info(self.name).fixed

    @property
    def fixed_values(self) -> dict[str, float]:
        """The fixed parameters' values by name (e.g. ``{"q": 0.5}``)."""
        return dict(self.fixed)

    def require_fixed(self) -> ModelSpec:
        """This spec, or a LabqcError naming the fixed parameters that must be given."""
        model_info(self.name).check_fixed(self.fixed_values)
        return self

    @property
    def n_params(self) -> int:
        """Number of material parameters identified (2 for MX, 3 otherwise)."""
        return 2 if self.shape_key is None else 3

    @property
    def param_names(self) -> tuple[str, ...]:
        """Constructor names of the identified parameters, in q order."""
        if self.shape_key is None:
            return (self.modulus_key, "tau")
        return (self.modulus_key, self.shape_key, "tau")

    def to_c(self, shape):
        """Shape value(s) -> coordinate c."""
        return to_coord(shape, self.coordinate)

    def from_c(self, c):
        """Coordinate c -> shape value(s)."""
        return from_coord(c, self.coordinate)

    def dshape_dc(self, c):
        """d(shape)/dc at c (for the delta method)."""
        c = np.asarray(c, float)
        if self.coordinate == "log1m":
            return np.exp(-c)
        if self.coordinate == "log10":
            return math.log(10.0) * 10.0**c
        return np.ones_like(c)

    def q_from_params(self, params: dict) -> np.ndarray:
        """Parameter dict (constructor names) -> q = (ln E, [c], ln tau)."""
        E = float(params[self.modulus_key])
        tau = float(params["tau"])
        if self.shape_key is None:
            return np.array([math.log(E), math.log(tau)])
        return np.array([math.log(E), float(self.to_c(params[self.shape_key])), math.log(tau)])

    def params_from_q(self, q) -> dict[str, float]:
        """q -> parameter dict (constructor names, without nu; the fixed parameters'
        given values after the identified ones)."""
        q = np.asarray(q, float)
        with np.errstate(over="ignore"):  # e^q beyond the float range is inf, not an error
            out = {self.modulus_key: float(np.exp(q[0]))}
            if self.shape_key is not None:
                out[self.shape_key] = float(self.from_c(q[1]))
            out["tau"] = float(np.exp(q[-1]))
        out.update(self.fixed)
        return out

    def material(self, params: dict, nu: float = 0.0):
        """The labqc material of these parameters (fixed parameters missing from ``params``
        are taken from the spec)."""

        kw = {**self.fixed_values, **{k: float(v) for k, v in params.items() if k != "nu"}}
        return material(self.name, nu=float(nu), **kw)

    def shape_c_bounds(self) -> tuple[float, float] | None:
        """Bounds of c from the admissible shape range."""
        if self.shape_bounds is None:
            return None
        lo, hi = self.shape_bounds
        c = self.to_c(np.array([lo, hi]))
        return float(c[0]), float(c[1])

    def jacobian_params(self, q) -> np.ndarray:
        """d(params)/dq (diagonal: E = e^q0, shape = from_c(q1), tau = e^q2)."""
        q = np.asarray(q, float)
        d = [math.exp(q[0])]
        if self.shape_key is not None:
            d.append(float(self.dshape_dc(q[1])))
        d.append(math.exp(q[-1]))
        return np.diag(d)


def model_spec(model, fixed=None) -> ModelSpec:
    """The :class:`ModelSpec` of a model name (case-insensitive), from its registry entry.

    Parameters
    ----------
    model : str or ModelSpec
        A registered model with master curves; a ModelSpec is returned as it is (with
        ``fixed`` merged in when given).
    fixed : dict, optional
        Values of the model's fixed parameters (e.g. ``{"q": 0.5}`` for FZ), checked against
        their admissible ranges; a model without fixed parameters refuses any.
    """
    if isinstance(model, ModelSpec):
        if not fixed:
            return model
        key, fixed = model.name, {**model.fixed_values, **dict(fixed)}
    else:
        key = str(model).strip().upper()
        if key not in identifiable_models():
            raise LabqcError(f"unknown model {model!r} for identification; allowed: "
                             f"{', '.join(identifiable_models())}")
    key = check_model(key)
    info = model_info(key)
    given = dict(fixed or {})
    values = info.check_fixed(given) if (given or not info.fixed) else {}
    return ModelSpec(name=key, modulus_key=info.modulus, shape_key=info.shape,
                     coordinate=info.shape_coordinate, shape_bounds=info.shape_bounds,
                     fluid=info.fluid, fixed=tuple(values.items()))
