"""Auxiliary information entering an identification as priors (Gaussian, with a std).

* ``Y_eq`` -- equilibrium indentation modulus E_inf/(1 - nu²) [Pa], e.g. from the plateau of
  an indentation relaxation test (thesis Eq. 4.12); SRKV (E_inf) and SLS ((1 - alpha) E0)
  only: the fluids MX, PL and LOG relax to zero and have no equilibrium modulus.
* ``lambda_over_E0`` -- the LOG creep ratio lam/E0 [1/Pa] from a creep test (thesis Eq. 3.5).
* ``beta`` -- the PL exponent from the slope of a creep test (thesis Eq. B.31).
* ``tau`` -- a characteristic time [s] (e.g. from a creep test where the data allow).
* ``E_ref`` -- the model's reference modulus [Pa] (E, E0 or E_inf), e.g. from wave speed.

Which of the first three applies to which model, and how it follows from the model's
parameters, is the model's declaration (``ModelInfo.aux`` of the registry: a function of the
reference modulus and the shape value); ``tau`` and ``E_ref`` apply to every model.

Moduli, ratios and times are compared in logarithms (relative std), beta linearly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from labqc.errors import LabqcError
from labqc.identify.models import ModelSpec
from labqc.materials.registry import AUX_QUANTITIES, master_curve_models, model_info

__all__ = ["Prior", "PRIOR_NAMES", "check_priors"]

PRIOR_NAMES = (*AUX_QUANTITIES, "tau", "E_ref")
_UNITS = {"Y_eq": "Pa", "lambda_over_E0": "1/Pa", "beta": "-", "tau": "s", "E_ref": "Pa"}


@dataclass(frozen=True)
class Prior:
    """One piece of auxiliary information: ``name`` = ``value`` ± ``std`` (SI units).

    Attributes
    ----------
    name : str
        One of :data:`PRIOR_NAMES`.
    value, std : float
        Value and standard uncertainty (same unit; std > 0).
    source : str
        Where it comes from (file, test, option).
    """

    name: str
    value: float
    std: float
    source: str = ""

    def __post_init__(self):
        if self.name not in PRIOR_NAMES:
            raise LabqcError(f"unknown auxiliary quantity {self.name!r}; allowed: "
                             f"{', '.join(PRIOR_NAMES)}")
        for k in ("value", "std"):
            v = getattr(self, k)
            try:
                v = float(v)
            except (TypeError, ValueError):
                raise LabqcError(f"{self.name} {k} must be a number, got {v!r}") from None
            object.__setattr__(self, k, v)
        unit = _UNITS[self.name]
        if not (math.isfinite(self.value) and (self.value > 0 or self.name == "beta")):
            raise LabqcError(f"{self.name} must be a finite number > 0 [{unit}], got "
                             f"{self.value!r}")
        if not (math.isfinite(self.std) and self.std > 0):
            raise LabqcError(f"the uncertainty of {self.name} must be a finite number > 0 "
                             f"[{unit}], got {self.std!r}")

    @property
    def log_scale(self) -> bool:
        return self.name != "beta"

    @property
    def unit(self) -> str:
        return _UNITS[self.name]

    def quantity(self, spec: ModelSpec, Q, nu: float) -> np.ndarray:
        """The prior's quantity for parameter rows ``Q`` (m, n) in the model's q coordinates."""
        Q = np.atleast_2d(np.asarray(Q, float))
        E = np.exp(Q[:, 0])
        tau = np.exp(Q[:, -1])
        shape = spec.from_c(Q[:, 1]) if spec.shape_key is not None else None
        if self.name == "E_ref":
            return E
        if self.name == "tau":
            return tau
        g = np.asarray(_aux_function(spec, self.name)(E, shape), float) * np.ones_like(E)
        if self.name == "Y_eq":  # the declaration gives E_eq; the prior is E_eq/(1 - nu²)
            return g * (1.0 / (1.0 - nu * nu))
        return g

    def residual(self, spec: ModelSpec, Q, nu: float) -> np.ndarray:
        """Normalised residual (quantity − value)/std (in logs for positive quantities)."""
        g = self.quantity(spec, Q, nu)
        if self.log_scale:
            return (np.log(g) - math.log(self.value)) / (self.std / self.value)
        return (g - self.value) / self.std

    def summary(self) -> dict:
        return {"name": self.name, "value": self.value, "std": self.std, "unit": self.unit,
                "source": self.source}


def check_priors(spec: ModelSpec, priors) -> tuple[Prior, ...]:
    """Validate that every prior applies to the model (clear message otherwise)."""
    priors = tuple(priors or ())
    seen = set()
    for p in priors:
        if not isinstance(p, Prior):
            raise LabqcError(f"auxiliary data must be Prior objects, got {type(p).__name__}")
        if p.name in seen:
            raise LabqcError(f"auxiliary quantity {p.name} given twice")
        seen.add(p.name)
        if p.name in AUX_QUANTITIES and p.name not in model_info(spec.name).aux:
            raise LabqcError(_not_applicable(spec.name, p.name))
    return priors


def models_with(name: str) -> tuple[str, ...]:
    """The models with master curves that declare auxiliary quantity ``name``."""
    return tuple(m for m in master_curve_models() if name in model_info(m).aux)


def _aux_function(spec: ModelSpec, name: str):
    f = model_info(spec.name).aux.get(name)
    if f is None:
        raise LabqcError(_not_applicable(spec.name, name))
    return f


def _not_applicable(model: str, name: str) -> str:
    """Why auxiliary quantity ``name`` does not apply to ``model``, and what to give instead."""
    info = model_info(model)
    others = models_with(name)
    advice = info.aux_advice or (f"use {' or '.join(others)}, or give E_ref" if others
                                 else "give E_ref")
    if name == "Y_eq":
        if info.fluid:
            return (f"Y from a relaxation plateau is an equilibrium modulus, but {model} is a "
                    f"fluid whose relaxation modulus decays to zero (no plateau): {advice}")
        return f"the {model} model declares no equilibrium modulus for Y: {advice}"
    owner = " or ".join(others) or "no"
    if name == "lambda_over_E0":
        return (f"lambda/E0 is a parameter ratio of the {owner} model; the {model} model has "
                "no lambda")
    return f"{name} is the {owner} model's exponent; {model} has none"
