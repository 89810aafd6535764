"""The creep laws: Maxwell, SLS, power-law creep, sqrt-Kelvin-Voigt, log creep, Prony, elastic.

Formulas (x = t/tau; thesis Appendix B, PHYSICS.md section 2):
======== ============================================ =========================================
model    J(t)                                         R(t)
======== ============================================ =========================================
MX       (1 + x)/E                                    E exp(-x)
SLS      (1 - alpha exp(-(1-alpha) x))/E_inf,         E0 (1 - alpha + alpha exp(-x))
         E_inf = (1 - alpha) E0
PL       (1 + x**beta)/E0                             E0 E_beta(-Gamma(1+beta) x**beta)
SRKV     (1 - gamma exp(-sqrt(x)))/E_inf              numerical interconversion
LOG      (1 + lam log(1 + x))/E0                      numerical interconversion
PRONY    exact interconversion of R                   E_inf + sum E_i exp(-t/tau_i)
ELASTIC  1/E                                          E
======== ============================================ =========================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from functools import cached_property
from typing import Any, ClassVar

import numpy as np
from scipy.special import erfcx, exp1
from scipy.special import gamma as gamma_fn

from labqc.errors import LabqcError
from labqc.materials import _dimless as dl
from labqc.materials.base import (
    Material,
    _check_range,
    _fmt,
    _poisson,
    _positive,
)
from labqc.materials.dirichlet import relaxation_from_fit
from labqc.materials.interconversion import prony_to_dirichlet
from labqc.materials.mittag_leffler import _ml_neg
from labqc.materials.registry import ModelInfo, Param, ShapeNodes, model_info, register
from labqc.materials.registry import registered_models as _registered
from labqc.materials.registry import _REGISTRY

__all__ = [
    "Maxwell",
    "SLS",
    "PowerLaw",
    "SRKV",
    "LogCreep",
    "Prony",
    "Elastic",
    "material",
    "MODEL_NAMES",
]


def _set(obj, name: str, value) -> None:
    object.__setattr__(obj, name, value)


def _validate(obj) -> None:
    """Check every declared parameter of ``obj`` against its range, then ``nu``."""
    for p in obj.info.params:
        _set(obj, p.name, _check_range(p.name, getattr(obj, p.name), p.lo,
                                       None if math.isinf(p.hi) else p.hi,
                                       lo_closed=p.lo_closed, hi_closed=p.hi_closed,
                                       unit=p.unit))
    _set(obj, "nu", _poisson(obj.nu))


def _tau(doc: str = "characteristic time") -> Param:
    return Param("tau", "s", doc=doc, symbol="τ")


# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True, repr=False)
class Maxwell(Material):
    """Maxwell fluid: spring E [Pa] in series with a dashpot of viscosity E tau [Pa s].

    J(t) = (1 + t/tau)/E, R(t) = E exp(-t/tau), R* = E i w tau/(1 + i w tau) (thesis B.10).
    """

    name: ClassVar[str] = "MX"
    E: float
    tau: float
    nu: float = 0.0

    def __post_init__(self):
        _validate(self)

    E_ref = property(lambda self: self.E, doc="E [Pa].")
    J0 = property(lambda self: 1.0 / self.E, doc="1/E [1/Pa].")
    is_fluid = property(lambda self: True)
    params = property(lambda self: {"E": self.E, "tau": self.tau, "nu": self.nu})

    def _J(self, t):
        return (1.0 + t / self.tau) / self.E

    def _J_integral(self, t):
        x = t / self.tau
        return self.tau * (x + 0.5 * x * x) / self.E

    def _R(self, t):
        return self.E * np.exp(-t / self.tau)

    def _complex_modulus(self, w):
        iwt = 1j * w * self.tau
        return self.E * iwt / (1.0 + iwt)

    def _exact_dirichlet(self):
        return 1.0 / self.E, np.zeros(0), np.zeros(0), 1.0 / (self.E * self.tau)

    def __repr__(self):
        return f"Maxwell(E={_fmt(self.E)} Pa, tau={_fmt(self.tau)} s, nu={_fmt(self.nu)})"


Maxwell.info = register(ModelInfo(
    key="MX", cls=Maxwell, title="Maxwell fluid",
    params=(Param("E", "Pa", doc="modulus"), _tau("relaxation time")),
    modulus="E", modulus_doc="E (instantaneous modulus)",
    fluid=True, kernel="MX", color="k",
    # the no-rebound limit lies near Pi_tau_theta = 0.22 (thesis §4.3.2: "not ejected"): finer
    # Pi nodes there keep the band where the look-up cannot interpolate narrow
    library={"halfspace": ShapeNodes(
                 pi_extra=tuple(10.0 ** np.arange(-0.70, -0.45, 1.0 / 96.0))),
             "layer": ShapeNodes(), "quick": ShapeNodes(pi_range=(-1.0, 2.0))},
))


# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True, repr=False)
class SLS(Material):
    """Standard linear solid (generalised-Maxwell form).

    Spring E_inf = (1 - alpha) E0 parallel to a Maxwell arm (alpha E0, relaxation time tau).
    R(t) = E0 (1 - alpha + alpha exp(-t/tau)); J(t) = (1 - alpha exp(-(1-alpha) t/tau))/E_inf;
    retardation time tau/(1 - alpha) (thesis B.18-B.22).
    """

    name: ClassVar[str] = "SLS"
    E0: float
    alpha: float
    tau: float
    nu: float = 0.0

    def __post_init__(self):
        _validate(self)

    E_ref = property(lambda self: self.E0, doc="E0 [Pa].")
    J0 = property(lambda self: 1.0 / self.E0, doc="1/E0 [1/Pa].")
    is_fluid = property(lambda self: False)
    shape = property(lambda self: self.alpha)
    params = property(
        lambda self: {"E0": self.E0, "alpha": self.alpha, "tau": self.tau, "nu": self.nu}
    )

    @property
    def E_inf(self) -> float:
        """Equilibrium modulus (1 - alpha) E0 [Pa]."""
        return (1.0 - self.alpha) * self.E0

    def _J(self, t):
        c = 1.0 - self.alpha
        return 1.0 / self.E0 + (self.alpha / self.E_inf) * -np.expm1(-c * t / self.tau)

    def _J_integral(self, t):
        c = 1.0 - self.alpha
        x = t / self.tau
        return self.tau * (c * x + (self.alpha / c) * dl.phi(c * x)) / self.E_inf

    def _R(self, t):
        return self.E0 * (1.0 - self.alpha + self.alpha * np.exp(-t / self.tau))

    def _complex_modulus(self, w):
        iwt = 1j * w * self.tau
        return self.E_inf + self.alpha * self.E0 * iwt / (1.0 + iwt)

    def _exact_dirichlet(self):
        c = 1.0 - self.alpha
        return (1.0 / self.E0, np.array([self.alpha / self.E_inf]),
                np.array([self.tau / c]), 0.0)

    def __repr__(self):
        return (f"SLS(E0={_fmt(self.E0)} Pa, alpha={_fmt(self.alpha)}, "
                f"tau={_fmt(self.tau)} s, nu={_fmt(self.nu)})")


SLS.info = register(ModelInfo(
    key="SLS", cls=SLS, title="standard linear solid",
    params=(Param("E0", "Pa", doc="instantaneous modulus"),
            Param("alpha", "", 0.0, 1.0, doc="relaxing fraction of the modulus", symbol="α"),
            _tau("relaxation time")),
    modulus="E0", modulus_doc="E0 (instantaneous modulus; E_inf = (1-alpha) E0)",
    shape="alpha", shape_coordinate="log1m", shape_bounds=(1e-4, 0.9999),
    curve_shape_range=(0.01, 0.99), plot_shapes=(0.1, 0.3, 0.5, 0.7, 0.9, 0.99),
    fluid=False, kernel="SLS", color="C0",
    aux={"Y_eq": lambda E, s: (1.0 - s) * E},
    library={"halfspace": ShapeNodes(0.01, 0.99, 33),
             "layer": ShapeNodes(values=(0.1, 0.3, 0.5, 0.7, 0.8, 0.9, 0.95, 0.99)),
             "quick": ShapeNodes(values=(0.3, 0.6, 0.9))},
))


# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True, repr=False)
class PowerLaw(Material):
    """Three-parameter power-law creep: J(t) = (1 + (t/tau)**beta)/E0, 0 < beta <= 1.

    R(t) = E0 E_beta(-Gamma(1+beta) (t/tau)**beta) (Mittag-Leffler, thesis B.34);
    R* = E0/(1 + Gamma(1+beta) (i w tau)**-beta) (B.36). beta = 1 is the Maxwell model.
    """

    name: ClassVar[str] = "PL"
    E0: float
    beta: float
    tau: float
    nu: float = 0.0

    def __post_init__(self):
        _validate(self)

    E_ref = property(lambda self: self.E0, doc="E0 [Pa].")
    J0 = property(lambda self: 1.0 / self.E0, doc="1/E0 [1/Pa].")
    is_fluid = property(lambda self: True)
    shape = property(lambda self: self.beta)
    params = property(
        lambda self: {"E0": self.E0, "beta": self.beta, "tau": self.tau, "nu": self.nu}
    )

    def _J(self, t):
        return dl.j_pl(t / self.tau, self.beta) / self.E0

    def _J_integral(self, t):
        x = t / self.tau
        b = self.beta
        return self.tau * (x + np.power(x, b + 1.0) / (b + 1.0)) / self.E0

    def _R(self, t):
        b = self.beta
        x = t / self.tau
        return self.E0 * _ml_neg(gamma_fn(1.0 + b) * np.power(x, b), b)

    def _complex_modulus(self, w):
        b = self.beta
        out = np.zeros(w.shape, dtype=complex)
        pos = w > 0.0
        wt = w[pos] * self.tau
        # (i w tau)**-beta = (w tau)**-beta exp(-i pi beta / 2)
        term = gamma_fn(1.0 + b) * np.power(wt, -b) * np.exp(-0.5j * np.pi * b)
        out[pos] = self.E0 / (1.0 + term)
        return out

    def _exact_dirichlet(self):
        if self.beta == 1.0:
            return 1.0 / self.E0, np.zeros(0), np.zeros(0), 1.0 / (self.E0 * self.tau)
        return None

    def __repr__(self):
        return (f"PowerLaw(E0={_fmt(self.E0)} Pa, beta={_fmt(self.beta)}, "
                f"tau={_fmt(self.tau)} s, nu={_fmt(self.nu)})")


PowerLaw.info = register(ModelInfo(
    key="PL", cls=PowerLaw, title="power-law creep",
    params=(Param("E0", "Pa", doc="instantaneous modulus"),
            Param("beta", "", 0.0, 1.0, hi_closed=True, doc="creep exponent", symbol="β"),
            _tau("characteristic time")),
    modulus="E0", modulus_doc="E0 (instantaneous modulus)",
    shape="beta", shape_coordinate="linear", shape_bounds=(0.01, 1.0),
    curve_shape_range=(0.1, 1.0), plot_shapes=(0.1, 0.3, 0.5, 0.7, 0.9, 1.0),
    fluid=True, kernel="PL", color="C1",
    dimless_J=lambda x, s: dl.j_pl(x, s[0]), dimless_J0=lambda s: 1.0, lam_top=0.0,
    aux={"beta": lambda E, s: s},
    library={"halfspace": ShapeNodes(0.1, 0.975, 36, extra=(0.99, 1.0), digits=12),
             "layer": ShapeNodes(values=(0.1, 0.2, 0.35, 0.5, 0.65, 0.8, 0.9, 0.95, 1.0))},
))


# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True, repr=False)
class SRKV(Material):
    """Square-root Kelvin-Voigt solid: J(t) = (1 - gamma exp(-sqrt(t/tau)))/E_inf.

    E_inf [Pa] is the *final* (equilibrium) modulus, J(0+) = (1 - gamma)/E_inf,
    0 <= gamma < 1. R* from thesis B.42 with W = (4 i w tau)**-1/2; R(t) by a high-accuracy
    Dirichlet fit of J and exact interconversion.
    """

    name: ClassVar[str] = "SRKV"
    E_inf: float
    gamma: float
    tau: float
    nu: float = 0.0

    def __post_init__(self):
        _validate(self)

    E_ref = property(lambda self: self.E_inf, doc="E_inf [Pa] (the final modulus).")
    J0 = property(lambda self: (1.0 - self.gamma) / self.E_inf, doc="(1-gamma)/E_inf [1/Pa].")
    is_fluid = property(lambda self: False)
    shape = property(lambda self: self.gamma)
    params = property(
        lambda self: {"E_inf": self.E_inf, "gamma": self.gamma, "tau": self.tau, "nu": self.nu}
    )

    def _J(self, t):
        return dl.j_srkv(t / self.tau, self.gamma) / self.E_inf

    def _J_integral(self, t):
        x = t / self.tau
        g = self.gamma
        return self.tau * ((1.0 - g) * x + g * dl.psi(np.sqrt(x))) / self.E_inf

    def _R(self, t):
        if self.gamma == 0.0:
            return np.full(t.shape, self.E_inf)
        return self.E_inf * relaxation_from_fit("SRKV", self.gamma, t / self.tau)

    def _complex_modulus(self, w):
        g = self.gamma
        out = np.full(w.shape, self.E_inf, dtype=complex)
        pos = w > 0.0
        W = 1.0 / np.sqrt(4j * w[pos] * self.tau)  # principal root: Re W > 0
        out[pos] = self.E_inf / (1.0 - g + g * math.sqrt(math.pi) * W * erfcx(W))
        return out

    def _exact_dirichlet(self):
        if self.gamma == 0.0:
            return 1.0 / self.E_inf, np.zeros(0), np.zeros(0), 0.0
        return None

    def __repr__(self):
        return (f"SRKV(E_inf={_fmt(self.E_inf)} Pa, gamma={_fmt(self.gamma)}, "
                f"tau={_fmt(self.tau)} s, nu={_fmt(self.nu)})")


SRKV.info = register(ModelInfo(
    key="SRKV", cls=SRKV, title="square-root Kelvin-Voigt solid",
    params=(Param("E_inf", "Pa", doc="final (equilibrium) modulus"),
            Param("gamma", "", 0.0, 1.0, lo_closed=True, doc="creep fraction", symbol="γ"),
            _tau("retardation time")),
    modulus="E_inf", modulus_doc="E_inf (final/equilibrium modulus; J(0+) = (1-gamma)/E_inf)",
    shape="gamma", shape_coordinate="log1m", shape_bounds=(0.0, 0.9999),
    curve_shape_range=(0.0, 0.99), plot_shapes=(0.3, 0.5, 0.7, 0.9, 0.97, 0.99),
    fluid=False, kernel="SRKV", color="C2",
    dimless_J=lambda x, s: dl.j_srkv(x, s[0]), dimless_J0=lambda s: 1.0 - s[0], lam_top=10.0,
    aux={"Y_eq": lambda E, s: E},
    library={"halfspace": ShapeNodes(0.0, 0.99, 25),
             "layer": ShapeNodes(values=(0.0, 0.3, 0.5, 0.7, 0.8, 0.9, 0.95, 0.97, 0.99)),
             "quick": ShapeNodes(values=(0.5, 0.8, 0.95))},
))


# ---------------------------------------------------------------------------------------------
def _exp_e1(z: np.ndarray) -> np.ndarray:
    """exp(z) E1(z) for complex z with Re z >= 0; asymptotic series for |z| >= 100."""
    z = np.asarray(z, dtype=complex)
    out = np.empty(z.shape, dtype=complex)
    big = np.abs(z) >= 100.0
    zs = z[~big]
    out[~big] = np.exp(zs) * exp1(zs)
    zb = z[big]
    if zb.size:
        inv = 1.0 / zb
        acc = np.zeros(zb.shape, dtype=complex)
        term = inv.copy()
        for k in range(16):  # sum_k (-1)^k k! / z^(k+1); error < 17!/100^18 ~ 4e-22
            acc += term
            term = term * (-(k + 1)) * inv
        out[big] = acc
    return out


@dataclass(frozen=True, kw_only=True, repr=False)
class LogCreep(Material):
    """Logarithmic creep fluid: J(t) = (1 + lam ln(1 + t/tau))/E0, lam > 0.

    R* = E0/(1 + lam exp(i w tau) E1(i w tau)) (thesis B.48 with Ei(-z) = -E1(z));
    R(t) by a high-accuracy Dirichlet fit of J and exact interconversion.
    """

    name: ClassVar[str] = "LOG"
    E0: float
    lam: float
    tau: float
    nu: float = 0.0

    def __post_init__(self):
        _validate(self)

    E_ref = property(lambda self: self.E0, doc="E0 [Pa].")
    J0 = property(lambda self: 1.0 / self.E0, doc="1/E0 [1/Pa].")
    is_fluid = property(lambda self: True)
    shape = property(lambda self: self.lam)
    params = property(
        lambda self: {"E0": self.E0, "lam": self.lam, "tau": self.tau, "nu": self.nu}
    )

    def _J(self, t):
        return dl.j_log(t / self.tau, self.lam) / self.E0

    def _J_integral(self, t):
        x = t / self.tau
        return self.tau * (x + self.lam * dl.chi(x)) / self.E0

    def _R(self, t):
        return self.E0 * relaxation_from_fit("LOG", self.lam, t / self.tau)

    def _complex_modulus(self, w):
        out = np.zeros(w.shape, dtype=complex)
        pos = w > 0.0
        out[pos] = self.E0 / (1.0 + self.lam * _exp_e1(1j * w[pos] * self.tau))
        return out

    def __repr__(self):
        return (f"LogCreep(E0={_fmt(self.E0)} Pa, lam={_fmt(self.lam)}, "
                f"tau={_fmt(self.tau)} s, nu={_fmt(self.nu)})")


LogCreep.info = register(ModelInfo(
    key="LOG", cls=LogCreep, title="logarithmic creep fluid",
    params=(Param("E0", "Pa", doc="instantaneous modulus"),
            Param("lam", "", doc="creep rate per e-fold of time", symbol="λ"),
            _tau("characteristic time")),
    modulus="E0", modulus_doc="E0 (instantaneous modulus)",
    shape="lam", shape_coordinate="log10", shape_bounds=(1e-3, 1e4),
    curve_shape_range=(0.1, 100.0), plot_shapes=(1.0, 4.0, 7.0, 10.0, 25.0, 100.0),
    fluid=True, kernel="LOG", color="C3",
    dimless_J=lambda x, s: dl.j_log(x, s[0]), dimless_J0=lambda s: 1.0, lam_top=10.0,
    aux={"lambda_over_E0": lambda E, s: s / E},
    aux_advice="give lambda/E0 from a creep test instead (thesis §4.5.2)",
    library={"halfspace": ShapeNodes(0.1, 100.0, 37),
             "layer": ShapeNodes(0.1, 100.0, 13),
             "quick": ShapeNodes(values=(1.0, 10.0, 100.0))},
))


# ---------------------------------------------------------------------------------------------
def _as_float_tuple(name: str, values, unit: str) -> tuple[float, ...]:
    try:
        arr = np.atleast_1d(np.asarray(values, dtype=float))
    except (TypeError, ValueError):
        raise LabqcError(f"{name} must be a sequence of real numbers [{unit}]") from None
    if arr.ndim != 1:
        raise LabqcError(f"{name} must be a 1-D sequence [{unit}]")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True, kw_only=True, repr=False)
class Prony(Material):
    """Generalised Maxwell model: R(t) = E_inf + sum_i E_i exp(-t/tau_i).

    E_inf >= 0 [Pa] (0 gives a fluid), E_i > 0 [Pa], tau_i > 0 [s] (equal lengths, >= 1
    term). J(t) is the exact interconversion (retardation times from the roots of the
    Laplace-domain equation, interlacing the relaxation times).
    """

    name: ClassVar[str] = "PRONY"
    E_inf: float
    E_i: tuple[float, ...]
    tau_i: tuple[float, ...]
    nu: float = 0.0

    def __post_init__(self):
        _set(self, "E_inf", _check_range("E_inf", self.E_inf, 0.0, None,
                                         lo_closed=True, hi_closed=False, unit="Pa"))
        E = _as_float_tuple("E_i", self.E_i, "Pa")
        tau = _as_float_tuple("tau_i", self.tau_i, "s")
        if len(E) != len(tau):
            raise LabqcError(
                f"E_i and tau_i must have equal lengths, got {len(E)} and {len(tau)}"
            )
        if len(E) == 0:
            raise LabqcError("Prony needs at least one term (E_i, tau_i); use Elastic otherwise")
        for i, (e, ti) in enumerate(zip(E, tau, strict=True)):
            _positive(f"E_i[{i}]", e, "Pa")
            _positive(f"tau_i[{i}]", ti, "s")
        _set(self, "E_i", E)
        _set(self, "tau_i", tau)
        _set(self, "nu", _poisson(self.nu))

    @classmethod
    def from_shear(cls, G_inf: float, G_i, tau_i, nu: float = 0.0) -> Prony:
        """Build from shear relaxation moduli G [Pa] with E = 2 (1 + nu) G.

        Example (thesis Eq. 3.9, DampVisc):
        ``Prony.from_shear(10583, [20115, 17595, 3090], [0.56, 1.0, 10.0])``.
        """
        nu_v = _poisson(nu)
        f = 2.0 * (1.0 + nu_v)
        G = _as_float_tuple("G_i", G_i, "Pa")
        g_inf = _check_range("G_inf", G_inf, 0.0, None, lo_closed=True, hi_closed=False,
                             unit="Pa")
        return cls(E_inf=f * g_inf, E_i=tuple(f * g for g in G), tau_i=tau_i, nu=nu_v)

    @property
    def E_ref(self) -> float:
        """E_inf + sum E_i = R(0) [Pa]."""
        return self.E_inf + math.fsum(self.E_i)

    J0 = property(lambda self: 1.0 / self.E_ref, doc="1/R(0) [1/Pa].")
    is_fluid = property(lambda self: self.E_inf == 0.0, doc="True when E_inf = 0.")
    params = property(lambda self: {"E_inf": self.E_inf, "E_i": self.E_i,
                                    "tau_i": self.tau_i, "nu": self.nu})

    @cached_property
    def _creep(self):
        return prony_to_dirichlet(self.E_inf, np.array(self.E_i), np.array(self.tau_i))

    @cached_property
    def _arrays(self):
        return np.array(self.E_i), np.array(self.tau_i)

    @property
    def retardation(self) -> tuple[float, np.ndarray, np.ndarray, float]:
        """Exact creep series (J0 [1/Pa], J_k [1/Pa], lam_k [s], inv_eta [1/(Pa s)])."""
        J0, Jk, lam, ie = self._creep
        return J0, Jk.copy(), lam.copy(), ie

    def _J(self, t):
        J0, Jk, lam, ie = self._creep
        return J0 + dl.sum_exp(t, Jk, lam, creep=True) + ie * t

    def _J_integral(self, t):
        J0, Jk, lam, ie = self._creep
        return J0 * t + dl.sum_creep_integral(t, Jk, lam) + 0.5 * ie * t * t

    def _R(self, t):
        E, tau = self._arrays
        return self.E_inf + dl.sum_exp(t, E, tau, creep=False)

    def _complex_modulus(self, w):
        E, tau = self._arrays
        iwt = 1j * w[..., None] * tau
        return self.E_inf + (E * iwt / (1.0 + iwt)).sum(axis=-1)

    def _exact_dirichlet(self):
        return self._creep

    def _exact_series_error(self, series, grid):
        # J is defined through the series, so measure the interconversion identity instead:
        # s J_hat(s) * s R_hat(s) = 1 at s = 1/t.
        s = 1.0 / grid
        E, tau = self._arrays
        sJ = series.J0 + (series.J_i / (1.0 + s[:, None] * series.lam_i)).sum(axis=1)
        sJ = sJ + series.inv_eta / s
        sR = self.E_inf + (E * s[:, None] * tau / (1.0 + s[:, None] * tau)).sum(axis=1)
        return float(np.max(np.abs(sJ * sR - 1.0)))

    def __repr__(self):
        return (f"Prony(E_inf={_fmt(self.E_inf)} Pa, {len(self.E_i)} terms, "
                f"tau_i={_fmt(min(self.tau_i))}..{_fmt(max(self.tau_i))} s, "
                f"nu={_fmt(self.nu)})")


Prony.info = register(ModelInfo(
    key="PRONY", cls=Prony, title="generalised Maxwell (Prony series)",
    params=(Param("E_inf", "Pa", lo_closed=True, doc="equilibrium modulus"),
            Param("E_i", "Pa", doc="relaxation strengths (sequence)"),
            Param("tau_i", "s", doc="relaxation times (sequence)")),
    modulus="E_inf", modulus_doc="E_inf + sum E_i (instantaneous modulus R(0))",
))


# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True, repr=False)
class Elastic(Material):
    """Linear elastic solid: J = 1/E, R = E."""

    name: ClassVar[str] = "ELASTIC"
    E: float
    nu: float = 0.0

    def __post_init__(self):
        _validate(self)

    E_ref = property(lambda self: self.E, doc="E [Pa].")
    J0 = property(lambda self: 1.0 / self.E, doc="1/E [1/Pa].")
    is_fluid = property(lambda self: False)
    params = property(lambda self: {"E": self.E, "nu": self.nu})

    def _J(self, t):
        return np.full(t.shape, 1.0 / self.E)

    def _J_integral(self, t):
        return t / self.E

    def _R(self, t):
        return np.full(t.shape, self.E)

    def _complex_modulus(self, w):
        return np.full(w.shape, self.E, dtype=complex)

    def _exact_dirichlet(self):
        return 1.0 / self.E, np.zeros(0), np.zeros(0), 0.0

    def __repr__(self):
        return f"Elastic(E={_fmt(self.E)} Pa, nu={_fmt(self.nu)})"


Elastic.info = register(ModelInfo(
    key="ELASTIC", cls=Elastic, title="linear elastic solid",
    params=(Param("E", "Pa", doc="Young's modulus"),),
    modulus="E", modulus_doc="E (Young's modulus)",
))


# ---------------------------------------------------------------------------------------------
# factory
# ---------------------------------------------------------------------------------------------
def __getattr__(name: str):
    # MODEL_NAMES follows the registry, so models registered later (labqc.materials.fractional)
    # are included
    if name == "MODEL_NAMES":
        return _registered()
    raise AttributeError(name)


def material(name: str, **params: Any) -> Material:
    """Build a material by model name.

    Parameters
    ----------
    name : str
        A registered model key (MX, SLS, PL, SRKV, LOG, PRONY, ELASTIC, ...; case-insensitive)
        or a class name (Maxwell, SLS, PowerLaw, SRKV, LogCreep, Prony, Elastic, ...).
    **params
        The constructor's keyword arguments in SI units (e.g. ``E_inf``, ``gamma``, ``tau``).

    Raises
    ------
    LabqcError
        Unknown model, unknown or missing parameter, or a parameter out of range.
    """
    try:
        info = model_info(name)
    except LabqcError:
        classes = ", ".join(m.cls.__name__ for m in _REGISTRY.values())
        raise LabqcError(
            f"unknown material model {name!r}; allowed: {', '.join(_registered())} "
            f"(or the class names {classes})"
        ) from None
    key, cls = info.key, info.cls
    allowed = [f.name for f in fields(cls)]
    required = [f.name for f in fields(cls) if f.name != "nu"]
    unknown = sorted(set(params) - set(allowed))
    if unknown:
        raise LabqcError(
            f"unknown parameter(s) {', '.join(unknown)} for {key}; allowed: {', '.join(allowed)}"
        )
    missing = [p for p in required if p not in params]
    if missing:
        raise LabqcError(
            f"missing parameter(s) {', '.join(missing)} for {key}; required: "
            f"{', '.join(required)} (nu optional, default 0)"
        )
    return cls(**params)
