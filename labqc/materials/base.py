"""The :class:`Material` interface shared by every creep law.

A material is a frozen dataclass describing a linear viscoelastic solid or fluid with constant
Poisson ratio ``nu``. All methods take times in seconds and angular frequencies in rad/s and work
in SI units (Pa, 1/Pa, s/Pa).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np

# the validation helpers live in _checks (shared with the Dirichlet series); the model
# constructors import them from here
from labqc.materials._checks import (  # noqa: F401
    _as_finite_float,
    _check_range,
    _fmt,
    _freq_array,
    _out,
    _poisson,
    _positive,
    _time_array,
)
from labqc.materials.dirichlet import DirichletSeries, material_dirichlet

__all__ = ["Material"]


# ---------------------------------------------------------------------------------------------
# the interface
# ---------------------------------------------------------------------------------------------
class Material(ABC):
    """Linear viscoelastic material with constant Poisson ratio (uniaxial functions).

    Subclasses are frozen dataclasses. Public methods validate their input (times >= 0 [s],
    angular frequencies >= 0 [rad/s]) and return arrays of the input's shape (a float for a
    scalar input). Subclasses implement the private ``_J``, ``_J_integral``, ``_R`` and
    ``_complex_modulus`` on validated float arrays.
    """

    name: ClassVar[str]
    nu: float

    # -- properties every model defines --------------------------------------------------------
    @property
    @abstractmethod
    def E_ref(self) -> float:
        """Modulus used for Hertz scaling [Pa] (E0, or E_inf for SRKV)."""

    @property
    def Y_ref(self) -> float:
        """Indentation modulus ``E_ref / (1 - nu**2)`` [Pa]."""
        return self.E_ref / (1.0 - self.nu**2)

    @property
    @abstractmethod
    def J0(self) -> float:
        """Instantaneous compliance J(0+) [1/Pa]."""

    @property
    @abstractmethod
    def is_fluid(self) -> bool:
        """True when the creep compliance grows without bound."""

    @property
    @abstractmethod
    def params(self) -> dict[str, Any]:
        """Constructor keyword arguments (SI units), including ``nu``."""

    @property
    def shape(self) -> float | None:
        """The dimensionless shape parameter (alpha, beta, gamma or lam), or None."""
        return None

    # -- time and frequency functions ------------------------------------------------------------
    def J(self, t):
        """Creep compliance J(t) [1/Pa] at times ``t`` >= 0 [s] (vectorised)."""
        arr, scalar = _time_array(t)
        return _out(self._J(arr), scalar)

    def J_integral(self, t):
        """Integral of the creep compliance, int_0^t J(s) ds [s/Pa], in closed form."""
        arr, scalar = _time_array(t)
        return _out(self._J_integral(arr), scalar)

    def R(self, t):
        """Relaxation modulus R(t) [Pa] at times ``t`` >= 0 [s] (vectorised)."""
        arr, scalar = _time_array(t)
        return _out(self._R(arr), scalar)

    def complex_modulus(self, omega):
        """Complex modulus R*(omega) = R' + i R'' [Pa] at angular frequencies >= 0 [rad/s]."""
        arr, scalar = _freq_array(omega)
        return _out(self._complex_modulus(arr).astype(complex), scalar)

    def loss_tangent(self, omega):
        """Loss tangent tan(delta) = R''/R' [-] at angular frequencies >= 0 [rad/s]."""
        arr, scalar = _freq_array(omega)
        rs = np.asarray(self._complex_modulus(arr), dtype=complex)
        with np.errstate(divide="ignore", invalid="ignore"):
            tan = np.where(rs.real != 0.0, rs.imag / np.where(rs.real != 0.0, rs.real, 1.0),
                           np.inf)
        return _out(np.asarray(tan, dtype=float), scalar)

    def dirichlet(self, t_min: float, t_max: float, rtol: float = 1e-4) -> DirichletSeries:
        """Dirichlet (Prony) series of J on the window [t_min, t_max] [s].

        The series ``J0 + sum J_i (1 - exp(-t/lam_i)) + inv_eta t`` has a maximum relative error
        <= ``rtol`` on the window (measured on a dense log grid, reported as
        ``max_rel_error``). MX, SLS, Elastic, Prony and PL with beta = 1 are represented
        exactly; PL, SRKV and LOG are fitted by NNLS and the dimensionless fit is cached.
        """
        return material_dirichlet(self, t_min, t_max, rtol)

    # -- implementation hooks --------------------------------------------------------------------
    def _exact_dirichlet(self):
        """(J0, J_i, lam_i, inv_eta) of an exact creep series, or None when J must be fitted."""
        return None

    def _exact_series_error(self, series, grid: np.ndarray) -> float:
        """Max relative error of an exact series against the closed-form J on ``grid`` [s]."""
        return float(np.max(np.abs(series.J(grid) / self._J(grid) - 1.0)))

    @abstractmethod
    def _J(self, t: np.ndarray) -> np.ndarray: ...

    @abstractmethod
    def _J_integral(self, t: np.ndarray) -> np.ndarray: ...

    @abstractmethod
    def _R(self, t: np.ndarray) -> np.ndarray: ...

    @abstractmethod
    def _complex_modulus(self, omega: np.ndarray) -> np.ndarray: ...
