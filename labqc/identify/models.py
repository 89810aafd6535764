"""Parameterisation of the five creep laws for identification.

Each model is identified in the coordinates ``q = (ln E_ref, c, ln tau)``: the logarithm of
the reference modulus (``material.E_ref``: E for MX, E0 for SLS/PL/LOG, E_inf for SRKV), the
shape parameter in the interpolation coordinate of the master curves (``c``; none for MX) and
the logarithm of the characteristic time. The shape coordinates are those of
:data:`labqc.library.grid.SHAPE_COORDINATE`: ``-ln(1 - s)`` for SLS alpha and SRKV gamma,
``log10`` for LOG lam, linear for PL beta. Every coordinate maps the admissible range onto an
interval, so box bounds keep parameters physical.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from labqc.errors import LabqcError
from labqc.library.grid import SHAPE_COORDINATE, from_coord, to_coord
from labqc.library.groups import MODELS, MODULUS_KEYS, SHAPE_KEYS

__all__ = ["ModelSpec", "model_spec", "IDENTIFIABLE_MODELS"]

#: Models the identification handles (the master-curve models).
IDENTIFIABLE_MODELS = MODELS

#: Admissible shape ranges used as bounds by refinement (a little inside the constructors').
_SHAPE_BOUNDS = {"SLS": (1e-4, 0.9999), "PL": (0.01, 1.0), "SRKV": (0.0, 0.9999),
                 "LOG": (1e-3, 1e4)}


@dataclass(frozen=True)
class ModelSpec:
    """Names, coordinates and bounds of one model.

    Attributes
    ----------
    name : str
        MX, SLS, PL, SRKV or LOG.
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
    """

    name: str
    modulus_key: str
    shape_key: str | None
    coordinate: str | None
    shape_bounds: tuple[float, float] | None
    fluid: bool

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
        """q -> parameter dict (constructor names, without nu)."""
        q = np.asarray(q, float)
        with np.errstate(over="ignore"):  # e^q beyond the float range is inf, not an error
            out = {self.modulus_key: float(np.exp(q[0]))}
            if self.shape_key is not None:
                out[self.shape_key] = float(self.from_c(q[1]))
            out["tau"] = float(np.exp(q[-1]))
        return out

    def material(self, params: dict, nu: float = 0.0):
        """The labqc material of these parameters."""
        from labqc.materials import material

        kw = {k: float(v) for k, v in params.items() if k != "nu"}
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


def model_spec(model: str) -> ModelSpec:
    """The :class:`ModelSpec` of a model name (case-insensitive)."""
    key = str(model).strip().upper()
    if key not in IDENTIFIABLE_MODELS:
        raise LabqcError(f"unknown model {model!r} for identification; allowed: "
                         f"{', '.join(IDENTIFIABLE_MODELS)}")
    shape_key = SHAPE_KEYS[key]
    return ModelSpec(name=key, modulus_key=MODULUS_KEYS[key], shape_key=shape_key,
                     coordinate=SHAPE_COORDINATE.get(key), shape_bounds=_SHAPE_BOUNDS.get(key),
                     fluid=key in ("MX", "PL", "LOG"))
