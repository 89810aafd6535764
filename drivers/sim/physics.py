"""Physics of the simulated rig: launch, rail friction, impact on a foam, rebound.

The sled's path is built in pieces, with times measured from the FIRE command:
1. at rest at ``x_rest`` until the valve opens ``latency`` seconds after FIRE;
2. pushed by the air over a ``stroke`` with constant acceleration, to the launch speed ``V_L``;
3. free run against the constant rail friction ``F_f`` (deceleration ``F_f/M``) to the specimen
   surface ``x_surface``, which it reaches at the impact velocity ``V`` (``V_L`` is chosen so);
4. contact: ``x = x_surface + u(τ)`` with the penetration ``u(τ)`` from a *contact-trajectory
   function* (pluggable: :func:`solver_contact` uses ``labqc.solvers.simulate``,
   :func:`hertz_contact` an elastic Hertz contact integrated with scipy);
5. after separation the sled runs back at ``v_final`` against friction until it stops.

Positions increase toward the specimen (the labqc convention).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from labqc.materials import material
from labqc.rig import reference_rig
from labqc.solvers import Impactor, Specimen, simulate

__all__ = [
    "ContactPath",
    "RigPhysics",
    "Trajectory",
    "hertz_contact",
    "solver_contact",
    "default_contact",
    "CONTACT_FUNCTIONS",
]


def _ref(attr: str):
    def get():
        return getattr(reference_rig().impactor, attr)

    return get


@dataclass(frozen=True)
class RigPhysics:
    """Everything the contact computation needs (hashable, so results can be cached).

    The defaults are the reference rig's (read from its calibration file); the simulated
    rig fills every field from the rig file it is given (:class:`drivers.sim.rig.SimRig`).

    Attributes
    ----------
    M : float
        Moving mass [kg].
    R : float
        Impactor radius [m].
    friction : float
        Rail friction force [N].
    V : float
        Impact velocity [m/s].
    foam : str
        Material model name for ``labqc.materials.material`` (``"SRKV"``, ``"ELASTIC"``...).
    foam_params : tuple of (name, value)
        Material parameters in SI units (``nu`` among them when the foam has one).
    thickness : float
        Specimen thickness [m] (``inf``: half-space).
    base : str
        ``"bonded"`` or ``"frictionless"``.
    tol : float
        Tolerance handed to the solver.
    radius : float
        Specimen lateral radius [m] (``inf``: unbounded; always for a half-space).
    shape : str
        Impactor profile, ``"sphere"`` or ``"paraboloid"``.
    """

    M: float = field(default_factory=_ref("M"))
    R: float = field(default_factory=_ref("R"))
    friction: float = field(default_factory=_ref("friction"))
    V: float = field(default_factory=_ref("V"))
    foam: str = "SRKV"
    foam_params: tuple[tuple[str, float], ...] = (("E_inf", 165e3), ("gamma", 0.97), ("tau", 0.76))
    thickness: float = math.inf
    base: str = "bonded"
    tol: float = 1e-4
    radius: float = math.inf
    shape: str = field(default_factory=_ref("shape"))

    @property
    def params(self) -> dict[str, float]:
        return dict(self.foam_params)

    def ground_truth(self) -> dict[str, Any]:
        """The simulated test in full: material, impactor (with profile), specimen (SI)."""
        p = self.params
        return {
            "material": {"model": self.foam, **p},
            "impactor": {"R": self.R, "M": self.M, "V": self.V, "friction": self.friction,
                         "shape": self.shape},
            "specimen": {"thickness": self.thickness, "radius": self.radius,
                         "base": self.base, "nu": float(p.get("nu", 0.0))},
            "solver_tol": self.tol,
        }


@dataclass(frozen=True, eq=False)
class ContactPath:
    """Penetration history over one contact, from onset (τ = 0) to separation.

    Attributes
    ----------
    t, u, v : ndarray
        Time since contact onset [s], penetration [m], penetration rate [m/s].
    t_contact : float
        Contact duration [s].
    u_max, t_u : float
        Maximum penetration [m] and its time [s].
    v_final : float
        Rebound speed at separation [m/s] (positive).
    source : str
        Which contact-trajectory function made it.
    extra : dict
        Solver scalars worth keeping (a_max, t_a, solver settings...).
    """

    t: np.ndarray
    u: np.ndarray
    v: np.ndarray
    t_contact: float
    u_max: float
    t_u: float
    v_final: float
    source: str
    extra: dict[str, Any] = field(default_factory=dict)

    @functools.cached_property
    def _spline(self):
        from scipy.interpolate import CubicHermiteSpline

        return CubicHermiteSpline(self.t, self.u, self.v)

    def u_at(self, tau: np.ndarray) -> np.ndarray:
        """Penetration [m] at times ``tau`` in [0, t_contact] (cubic Hermite in u, v)."""
        return self._spline(np.clip(tau, 0.0, self.t_contact))


ContactFunction = Callable[[RigPhysics], ContactPath]


def _young(phys: RigPhysics) -> tuple[float, float]:
    p = phys.params
    nu = float(p.get("nu", 0.0))
    for key in ("E", "E_inf", "E0"):
        if key in p:
            return float(p[key]), nu
    raise ValueError(f"the elastic contact needs E, E_inf or E0 among the foam parameters {p}")


@functools.lru_cache(maxsize=32)
def hertz_contact(phys: RigPhysics) -> ContactPath:
    """Elastic Hertz contact (paraboloid on a half-space) with rail friction, by solve_ivp.

    ``M ü = −(4/3)·Y·√R·u^1.5 − F_f·sign(u̇)``, Y = E/(1 − ν²), E the foam's ``E`` (or
    ``E_inf``/``E0``): the development stand-in for the viscoelastic solver.
    """
    from scipy.integrate import solve_ivp

    E, nu = _young(phys)
    Y = E / (1.0 - nu * nu)
    k = 4.0 / 3.0 * Y * math.sqrt(phys.R)
    M, f = phys.M, phys.friction

    def rhs(sign):
        def _f(_t, y):
            u = max(y[0], 0.0)
            return [y[1], -(k * u**1.5 + sign * f) / M]

        return _f

    u_el = (15.0 / 16.0) ** 0.4 * phys.R**-0.2 * M**0.4 * phys.V**0.8 * Y**-0.4
    t_scale = 1.4716 * u_el / phys.V
    stop = lambda _t, y: y[1]  # noqa: E731
    stop.terminal, stop.direction = True, -1
    load = solve_ivp(rhs(+1.0), (0.0, 20 * t_scale), [0.0, phys.V], events=stop,
                     rtol=1e-11, atol=1e-14, dense_output=True, max_step=t_scale / 200)
    t_u = float(load.t_events[0][0])
    u_max = float(load.y_events[0][0][0])
    sep = lambda _t, y: y[0]  # noqa: E731
    sep.terminal, sep.direction = True, -1
    unload = solve_ivp(rhs(-1.0), (t_u, t_u + 20 * t_scale), [u_max, 0.0], events=sep,
                       rtol=1e-11, atol=1e-14, dense_output=True, max_step=t_scale / 200)
    t_c = float(unload.t_events[0][0])
    v_sep = float(unload.y_events[0][0][1])
    t1 = np.linspace(0.0, t_u, 400)
    t2 = np.linspace(t_u, t_c, 401)[1:]
    y1, y2 = load.sol(t1), unload.sol(t2)
    t = np.concatenate((t1, t2))
    u = np.concatenate((y1[0], y2[0]))
    v = np.concatenate((y1[1], y2[1]))
    u[-1], v[-1] = 0.0, v_sep
    return ContactPath(t=t, u=np.maximum(u, 0.0), v=v, t_contact=t_c, u_max=u_max, t_u=t_u,
                       v_final=-v_sep, source="hertz (elastic, scipy solve_ivp)",
                       extra={"Y": Y, "u_el": u_el})


@functools.lru_cache(maxsize=32)
def solver_contact(phys: RigPhysics) -> ContactPath:
    """Viscoelastic contact from ``labqc.solvers.simulate`` (the lead's impact solver)."""

    mat = material(phys.foam, **phys.params)
    spec = Specimen(base=phys.base).with_changes(
        thickness=phys.thickness, radius=None if math.isinf(phys.thickness) else phys.radius)
    r = simulate(mat, Impactor(R=phys.R, M=phys.M, V=phys.V, friction=phys.friction,
                               shape=phys.shape), spec, tol=phys.tol)
    tc = float(r.t_contact)
    keep = r.t < tc
    u_end, v_end, _ = r.interpolate(np.array([tc]))
    t = np.concatenate((r.t[keep], [tc]))
    u = np.concatenate((r.u[keep], u_end))
    v = np.concatenate((r.v[keep], v_end))
    return ContactPath(t=t, u=u, v=v, t_contact=tc, u_max=float(r.u_max), t_u=float(r.t_u),
                       v_final=float(r.v_final), source=f"labqc.solvers.simulate ({r.solver})",
                       extra={"a_max": float(r.a_max), "t_a": float(r.t_a)})


def default_contact(phys: RigPhysics) -> ContactPath:
    """The solver when it can handle the foam, otherwise the elastic Hertz stand-in."""
    try:
        return solver_contact(phys)
    except (ImportError, NotImplementedError):
        return hertz_contact(phys)


CONTACT_FUNCTIONS: dict[str, ContactFunction] = {
    "auto": default_contact,
    "solver": solver_contact,
    "hertz": hertz_contact,
}


class Trajectory:
    """Sled position [m] against time since FIRE [s], vectorised.

    Parameters
    ----------
    contact : ContactPath
        The penetration history (decides u_max, contact time, rebound speed).
    V : float
        Impact velocity [m/s].
    M, friction : float
        Mass [kg] and rail friction force [N].
    x_rest, x_surface : float
        Start position and specimen-surface position [m].
    stroke : float
        Length of the air push [m].
    latency : float
        Delay from FIRE to valve opening [s].
    """

    def __init__(self, contact: ContactPath, *, V: float, M: float, friction: float,
                 x_rest: float, x_surface: float, stroke: float = 0.005, latency: float = 0.015):
        coast = x_surface - (x_rest + stroke)
        if coast <= 0:
            raise ValueError(
                f"the sled's rest position {x_rest} m plus the launch stroke {stroke} m must lie "
                f"before the specimen surface at {x_surface} m"
            )
        self.contact = contact
        self.V, self.M, self.friction = float(V), float(M), float(friction)
        self.a_f = self.friction / self.M
        self.x_rest, self.x_surface = float(x_rest), float(x_surface)
        self.stroke, self.latency = float(stroke), float(latency)
        self.V_launch = math.sqrt(self.V**2 + 2 * self.a_f * coast)
        self.a_launch = self.V_launch**2 / (2 * self.stroke)
        self.t_launch_end = self.latency + self.V_launch / self.a_launch
        if self.a_f > 0:
            self.t_contact_start = self.t_launch_end + (self.V_launch - self.V) / self.a_f
        else:
            self.t_contact_start = self.t_launch_end + coast / self.V
        self.t_separation = self.t_contact_start + contact.t_contact
        self.x_separation = self.x_surface + float(contact.u_at(np.array([contact.t_contact]))[0])
        self.v_back = contact.v_final
        self.t_back_stop = (self.v_back / self.a_f) if self.a_f > 0 else math.inf
        self.x_final = (self.x_separation - self.v_back**2 / (2 * self.a_f)
                        if self.a_f > 0 else -math.inf)

    def position(self, t) -> np.ndarray:
        """Position [m] at times ``t`` [s] since FIRE (rest before the valve opens)."""
        t = np.asarray(t, dtype=float)
        x = np.full(t.shape, self.x_rest)
        m = (t > self.latency) & (t <= self.t_launch_end)
        tau = t[m] - self.latency
        x[m] = self.x_rest + 0.5 * self.a_launch * tau**2
        m = (t > self.t_launch_end) & (t <= self.t_contact_start)
        tau = t[m] - self.t_launch_end
        x[m] = self.x_rest + self.stroke + self.V_launch * tau - 0.5 * self.a_f * tau**2
        m = (t > self.t_contact_start) & (t <= self.t_separation)
        x[m] = self.x_surface + self.contact.u_at(t[m] - self.t_contact_start)
        m = t > self.t_separation
        tau = np.minimum(t[m] - self.t_separation, self.t_back_stop)
        x[m] = self.x_separation - self.v_back * tau + 0.5 * self.a_f * tau**2
        return x

    def truth(self) -> dict[str, Any]:
        """What an analysis of the recorded trace should find (SI units, times since FIRE)."""
        c = self.contact
        return {
            "V": self.V,
            "u_max": c.u_max,
            "t_u": c.t_u,
            "v_final": c.v_final,
            "t_contact": c.t_contact,
            "t_contact_start": self.t_contact_start,
            "x_surface": self.x_surface,
            "V_launch": self.V_launch,
            "contact_source": c.source,
            **{k: v for k, v in c.extra.items() if isinstance(v, int | float)},
        }
