"""The fractional Zener solid FZ: the SLS with its dashpot replaced by a spring-pot of order q.

With x = t/tau, E_inf = (1 - alpha) E0 and the retardation time
tau_eps = tau (1 - alpha)**(-1/q) (so (t/tau_eps)**q = (1 - alpha) x**q):

    R(t)  = E0 (1 - alpha + alpha E_q(-x**q))
    J(t)  = 1/E_inf - (1/E_inf - 1/E0) E_q(-(t/tau_eps)**q)
          = 1/E0 + (alpha/E_inf) (1 - E_q(-(t/tau_eps)**q))
    ∫J    = t/E0 + (alpha/E_inf) t (1 - E_{q,2}(-(t/tau_eps)**q))
    R*(w) = E0 (1 - alpha + alpha (i w tau)**q / (1 + (i w tau)**q))

0 < alpha < 1, 0 < q <= 1; q = 1 is the SLS exactly. E_q and E_{q,2} are the Mittag-Leffler
functions of :mod:`labqc.materials.mittag_leffler`; the complements 1 - E_q and 1 - E_{q,2}
are evaluated directly (no cancellation at small times). The two forms of s·L[R] and
s·L[J] are reciprocal: s L[R](s) = E0 (1 - alpha + p)/(1 + p), s L[J](s) = (1 + p)/(E0 (1 -
alpha + p)), p = (s tau)**q.

The impact responses depend on alpha, q and Pi_tau_theta: q cannot be told apart from the
others by an impact (it is a *fixed* parameter that identification takes as given, an extra
axis of the library tables).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from labqc.materials.base import Material, _fmt
from labqc.materials.mittag_leffler import _ml2_neg, _ml_neg
from labqc.materials.models import SLS, _tau, _validate
from labqc.materials.registry import ModelInfo, Param, ShapeNodes, register

__all__ = ["FractionalZener"]


def _creep_fraction(x: np.ndarray, alpha: float, q: float) -> np.ndarray:
    """1 - E_q(-(1 - alpha) x**q): the creep of J towards 1/E_inf, in [0, 1)."""
    return _ml2_neg((1.0 - alpha) * np.power(x, q), q, 1.0, complement=True)


def _lam_cluster(alpha: float, q: float) -> np.ndarray:
    """Retardation times x = lam/tau around tau_eps/tau = (1 - alpha)**(-1/q), spaced by
    pi (1 - q) in ln x: the width of the creep spectrum's peak, which narrows to the SLS's
    single retardation time as q -> 1 (log-spaced times alone stall near 1e-4 at q = 0.99)."""
    x_eps = (1.0 - alpha) ** (-1.0 / q)
    return x_eps * np.exp(np.pi * (1.0 - q) * np.arange(-3.0, 4.0))


def _j_fz(x: np.ndarray, alpha: float, q: float) -> np.ndarray:
    """Dimensionless creep compliance E0·J(tau x) = 1 + alpha/(1-alpha) (1 - E_q(...))."""
    return 1.0 + (alpha / (1.0 - alpha)) * _creep_fraction(np.asarray(x, dtype=float), alpha, q)


@dataclass(frozen=True, kw_only=True, repr=False)
class FractionalZener(Material):
    """Fractional Zener solid (fractional standard linear solid).

    A spring E_inf = (1 - alpha) E0 parallel to a spring alpha E0 in series with a spring-pot
    of order q and time tau; q = 1 is the SLS (the spring-pot becomes a dashpot).
    R(t) = E0 (1 - alpha + alpha E_q(-(t/tau)**q)); J(t) = 1/E_inf - (1/E_inf - 1/E0)
    E_q(-(t/tau_eps)**q), tau_eps = tau (1 - alpha)**(-1/q).

    Parameters
    ----------
    E0 : float
        Instantaneous modulus R(0) [Pa], > 0.
    alpha : float
        Relaxing fraction of the modulus, 0 < alpha < 1 (E_inf = (1 - alpha) E0).
    q : float
        Fractional order, 0 < q <= 1.
    tau : float
        Relaxation time [s], > 0.
    nu : float
        Poisson ratio, 0 <= nu < 0.5.
    """

    name: ClassVar[str] = "FZ"
    E0: float
    alpha: float
    q: float
    tau: float
    nu: float = 0.0

    def __post_init__(self):
        _validate(self)

    # the moduli of the SLS (same E0 and alpha): E_ref = E0, J0 = 1/E0, E_inf = (1 - alpha) E0
    E_ref = SLS.E_ref
    J0 = SLS.J0
    is_fluid = SLS.is_fluid
    shape = SLS.shape
    E_inf = SLS.E_inf
    params = property(lambda self: {"E0": self.E0, "alpha": self.alpha, "q": self.q,
                                    "tau": self.tau, "nu": self.nu})

    @property
    def tau_eps(self) -> float:
        """Retardation time tau (1 - alpha)**(-1/q) [s] (tau/(1 - alpha) for q = 1)."""
        return self.tau * (1.0 - self.alpha) ** (-1.0 / self.q)

    def _J(self, t):
        c = _creep_fraction(t / self.tau, self.alpha, self.q)
        return 1.0 / self.E0 + (self.alpha / self.E_inf) * c

    def _J_integral(self, t):
        y = (1.0 - self.alpha) * np.power(t / self.tau, self.q)
        c2 = _ml2_neg(y, self.q, 2.0, complement=True)  # 1 - E_{q,2}(-y) = (1/t) ∫(1 - E_q)
        return t * (1.0 / self.E0 + (self.alpha / self.E_inf) * c2)

    def _R(self, t):
        x = np.power(t / self.tau, self.q)
        return self.E0 * (1.0 - self.alpha + self.alpha * _ml_neg(x, self.q))

    def _complex_modulus(self, w):
        # (i w tau)**q = (w tau)**q e^{i pi q/2}; q = 1 gives i w tau exactly (the SLS)
        phase = 1j if self.q == 1.0 else np.exp(0.5j * np.pi * self.q)
        p = np.power(w * self.tau, self.q) * phase
        return self.E_inf + self.alpha * self.E0 * p / (1.0 + p)

    def _exact_dirichlet(self):
        if self.q == 1.0:  # the SLS's series: one retardation time tau/(1 - alpha)
            return SLS._exact_dirichlet(self)
        return None

    def __repr__(self):
        return (f"FractionalZener(E0={_fmt(self.E0)} Pa, alpha={_fmt(self.alpha)}, "
                f"q={_fmt(self.q)}, tau={_fmt(self.tau)} s, nu={_fmt(self.nu)})")


FractionalZener.info = register(ModelInfo(
    key="FZ", cls=FractionalZener, title="fractional Zener solid",
    params=(Param("E0", "Pa", doc="instantaneous modulus"),
            Param("alpha", "", 0.0, 1.0, doc="relaxing fraction of the modulus", symbol="α"),
            Param("q", "", 0.0, 1.0, hi_closed=True,
                  doc="fractional order of the spring-pot (1: the SLS)", symbol="q"),
            _tau("relaxation time")),
    modulus="E0", modulus_doc="E0 (instantaneous modulus; E_inf = (1-alpha) E0)",
    shape="alpha", shape_coordinate="log1m", shape_bounds=(1e-4, 0.9999),
    curve_shape_range=(0.01, 0.99), plot_shapes=(0.1, 0.3, 0.5, 0.7, 0.9, 0.99),
    fixed=("q",), fluid=False, kernel=None, color="C4",
    # the creep spectrum sits around tau_eps >= tau: retardation times reach at least 10 tau
    dimless_J=lambda x, s: _j_fz(x, s[0], s[1]), dimless_J0=lambda s: 1.0, lam_top=10.0,
    dimless_lam=lambda s: _lam_cluster(s[0], s[1]),
    aux={"Y_eq": lambda E, s: (1.0 - s) * E},
    # half-space tables only: finite specimens go through identify --library simulate (a
    # layer table with a q axis would take ~1e5 FE runs)
    library={"halfspace": ShapeNodes(0.01, 0.99, 17),
             "quick": ShapeNodes(values=(0.3, 0.6, 0.9))},
    fixed_nodes={"q": {"halfspace": ShapeNodes(values=(0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8,
                                                       0.9, 1.0)),
                       "quick": ShapeNodes(values=(0.5, 1.0))}},
))
