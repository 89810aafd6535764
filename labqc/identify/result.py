"""Result types of an identification: :class:`Identification` and its candidates."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from labqc.identify.identifiability import identifiability
from labqc.identify.models import model_spec

__all__ = ["Identification", "Candidate"]


@dataclass(frozen=True)
class Candidate:
    """One solution considered by the identification.

    Attributes
    ----------
    parameters : dict
        Constructor names -> value (SI).
    q : tuple of float
        Internal coordinates (ln E, [c], ln tau).
    chi2 : float
        Sum of squared normalised residuals (features and priors).
    status : str
        ``selected``, ``kept`` (explains the data about as well: ambiguous) or ``rejected``.
    reason : str
        Why it was kept or rejected, in words.
    pi : dict
        Pi_tau_theta, Pi_u, Pi_rest, t_u_theta of the first impact (predicted).
    residuals : dict
        Normalised residual of every feature and prior.
    """

    parameters: dict[str, float]
    q: tuple[float, ...]
    chi2: float
    status: str
    reason: str
    pi: dict[str, float] = field(default_factory=dict)
    residuals: dict[str, float] = field(default_factory=dict)
    in_range: bool = True

    def summary(self) -> dict[str, Any]:
        return {"parameters": dict(self.parameters), "chi2": self.chi2, "status": self.status,
                "reason": self.reason, "pi": dict(self.pi), "residuals": dict(self.residuals),
                "in_range": self.in_range}


@dataclass(frozen=True, eq=False)
class Identification:
    """Identified material parameters with uncertainties, candidates and provenance.

    Attributes
    ----------
    model : str
        MX, SLS, PL, SRKV or LOG.
    parameters : dict
        Identified parameters by constructor name (E_inf, gamma, tau for SRKV; E0, lam, tau
        for LOG; ...), SI units.
    nu : float
        Poisson ratio assumed (not identified).
    confidence : dict
        Standard uncertainty of each parameter (same keys; ``inf`` if not identifiable).
    intervals : dict
        95 % confidence interval (low, high) of each parameter (from the covariance in the
        identification coordinates, so it respects the parameter bounds).
    correlation : ndarray
        Correlation matrix of the parameters (order of ``parameters``).
    condition_number : float
        Condition number of the normalised Fisher matrix JᵀJ (identifiability; > 1e8 means
        some combination is not determined by the data).
    chi2, dof : float, int
        Misfit of the selected solution and its degrees of freedom.
    pi : dict
        Dimensionless groups of the first impact with the identified parameters (measured
        and predicted).
    pi_impacts : list of dict
        The same for every impact.
    candidates : list of Candidate
        Every solution considered, with the reason it was kept or rejected.
    priors : list of dict
        Auxiliary data used, with their fitted values and pulls.
    method : str
        ``library`` or ``refine``.
    features : tuple of str
        Impact features used.
    warnings : tuple of str
    provenance : dict
        Software version, curve source, settings, timings.
    verification : Verification or None
    refinement : dict or None
        Details of a full-trace refinement (iterations, chi², noise, library estimate).
    """

    model: str
    parameters: dict[str, float]
    nu: float
    confidence: dict[str, float]
    intervals: dict[str, tuple[float, float]]
    correlation: np.ndarray
    condition_number: float
    chi2: float
    dof: int
    pi: dict[str, Any]
    pi_impacts: list[dict[str, Any]]
    candidates: list[Candidate]
    priors: list[dict[str, Any]]
    method: str
    features: tuple[str, ...]
    q: tuple[float, ...]
    cov_q: np.ndarray
    warnings: tuple[str, ...] = ()
    provenance: dict[str, Any] = field(default_factory=dict)
    verification: Any = None
    refinement: dict[str, Any] | None = None

    @property
    def material(self):
        """The identified :mod:`labqc.materials` model."""

        return model_spec(self.model).material(self.parameters, self.nu)

    @property
    def identifiability(self) -> dict[str, Any]:
        """Which parameter combinations the data determine and which not, and what would
        determine the rest (:func:`labqc.identify.identifiability.identifiability`)."""
        return identifiability(self)

    @property
    def error_budget(self) -> dict[str, Any] | None:
        """Where each parameter's variance comes from (trace noise, auxiliary data, the
        forward model's numerical error; :func:`labqc.identify.refinement.error_budget`),
        or None when the method does not state one."""
        if self.refinement is not None and "error_budget" in self.refinement:
            return self.refinement["error_budget"]
        return self.provenance.get("error_budget")

    @property
    def relative_uncertainty(self) -> dict[str, float]:
        """confidence / |value| per parameter."""
        return {k: (self.confidence[k] / abs(v) if v else math.inf)
                for k, v in self.parameters.items()}

    def with_verification(self, verification) -> Identification:
        return replace(self, verification=verification)

    def summary(self) -> dict[str, Any]:
        """JSON-able dict with the contract keys (``model``, ``parameters``, ``confidence``,
        ``pi``, ``candidates``, ``verification``) and the details."""
        names = list(self.parameters)
        out: dict[str, Any] = {
            "model": self.model,
            "parameters": dict(self.parameters),
            "confidence": dict(self.confidence),
            "pi": dict(self.pi),
            "candidates": [c.summary() for c in self.candidates],
            "verification": None if self.verification is None else self.verification.summary(),
            "method": self.method,
            "nu": self.nu,
            "intervals": {k: list(v) for k, v in self.intervals.items()},
            "correlation": {"names": names, "matrix": np.asarray(self.correlation).tolist()},
            "condition_number": self.condition_number,
            "identifiability": self.identifiability,
            "error_budget": self.error_budget,
            "chi2": self.chi2,
            "dof": self.dof,
            "features": list(self.features),
            "priors": [dict(p) for p in self.priors],
            "pi_impacts": [dict(p) for p in self.pi_impacts],
            "warnings": list(self.warnings),
            "refinement": None if self.refinement is None else dict(self.refinement),
            "provenance": dict(self.provenance),
        }
        return out
