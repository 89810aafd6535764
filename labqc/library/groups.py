"""Dimensionless groups of viscoelastic sphere impact: THE single place that defines them.

Every master curve, identification and design routine imports its definitions from here
(PHYSICS.md §4, thesis Eq. 4.3-4.4):

* elastic (Hertz) scales ``u_el``, ``a_el``, ``theta`` of a rigid paraboloid on a half-space,
  computed by :func:`labqc.solvers.hertz.hertz_scales` with the indentation modulus
  ``Y = E_ref/(1 - nu**2)``, where ``E_ref`` is the model's reference modulus
  (``material.E_ref``): the *initial* modulus E0 for MX (E), SLS, PL and LOG, the *final*
  modulus E_inf for SRKV (``ModelInfo.modulus`` of :mod:`labqc.materials.registry`);
* responses ``Pi_u = u_max/u_el``, ``Pi_rest = v_final/V``, ``Pi_a = a_max/a_el`` and the
  times ``t_u/theta``, ``t_a/theta``, ``t_contact/theta`` (:data:`RESPONSES`);
* time groups ``Pi_tau_theta = tau/theta``, ``Pi_tau_tu = tau/t_u``, ``Pi_tau_ta = tau/t_a``,
  ``Pi_theta_tu = theta/t_u``;
* the finite-specimen group ``chi = sqrt(R*u_el)/H`` (Hertz contact radius over thickness).

For a paraboloid on a frictionless half-space the responses depend only on
(model, shape parameter, Pi_tau_theta); a layer adds chi, nu and the base condition.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from labqc.errors import LabqcError
from labqc.materials import material
from labqc.materials.registry import master_curve_models, model_info
from labqc.rig import reference_rig
from labqc.solvers.hertz import HertzScales, hertz_scales

__all__ = [
    "MODELS",
    "SHAPE_KEYS",
    "MODULUS_KEYS",
    "SCALING_MODULUS",
    "SHAPE_RANGES",
    "RESPONSES",
    "RESPONSE_DEFINITIONS",
    "TIME_GROUPS",
    "REFERENCE_RIG",
    "ElasticScales",
    "elastic_scales",
    "pi_groups",
    "pi_from_result",
    "tau_from_pi",
    "pi_tau_theta",
    "chi_el",
    "thickness_for_chi",
    "modulus_for_u_el",
    "material_for",
    "check_model",
    "shape_of",
    "fixed_of",
]

# The per-model facts (which models have master curves, their shape and modulus keywords,
# ranges) are those of the model registry (labqc.materials.registry). MODELS, SHAPE_KEYS,
# MODULUS_KEYS, SCALING_MODULUS and SHAPE_RANGES are computed at each access (module
# __getattr__), so models registered later are included; code inside labqc calls the
# registry (or the functions below) instead of importing the snapshots.
_DERIVED = {
    #: The models of the master curves, in registration order (PHYSICS.md §2).
    "MODELS": lambda: master_curve_models(),
    #: Constructor keyword of each model's dimensionless shape parameter (None: MX has none).
    "SHAPE_KEYS": lambda: {k: model_info(k).shape for k in master_curve_models()},
    #: Constructor keyword of the modulus each model's Hertz scales use (``material.E_ref``).
    "MODULUS_KEYS": lambda: {k: model_info(k).modulus for k in master_curve_models()},
    #: Which modulus the scaling uses, in words (the SRKV is scaled with its *final*
    #: stiffness, so its Pi_u < 1 and Pi_a > 1; the others with the instantaneous one).
    "SCALING_MODULUS": lambda: {k: model_info(k).modulus_doc for k in master_curve_models()},
    #: Admissible range of each shape parameter (as the material constructors check it).
    "SHAPE_RANGES": lambda: {k: model_info(k).shape_range for k in master_curve_models()},
}


def __getattr__(name: str):
    if name in _DERIVED:
        return _DERIVED[name]()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: Responses stored per library point, in this order.
RESPONSES = ("Pi_u", "Pi_rest", "Pi_a", "t_u_theta", "t_a_theta", "t_contact_theta")

#: Definition of every group (all dimensionless).
RESPONSE_DEFINITIONS: dict[str, str] = {
    "Pi_u": "u_max/u_el: maximum penetration over the Hertz penetration",
    "Pi_rest": "v_final/V: coefficient of restitution (rebound over impact speed)",
    "Pi_a": "a_max/a_el: maximum deceleration over the Hertz deceleration",
    "t_u_theta": "t_u/theta: time of maximum penetration over the Hertz half contact time",
    "t_a_theta": "t_a/theta: time of maximum deceleration over theta",
    "t_contact_theta": "t_contact/theta: contact duration over theta (2 for Hertz)",
    "Pi_tau_theta": "tau/theta: characteristic time over the Hertz half contact time",
    "Pi_tau_tu": "tau/t_u",
    "Pi_tau_ta": "tau/t_a",
    "Pi_theta_tu": "theta/t_u = Pi_tau_tu/Pi_tau_theta",
    "chi": "sqrt(R*u_el)/H: Hertz contact radius over specimen thickness (0: half-space)",
}

#: Time groups derived from the stored responses and Pi_tau_theta.
TIME_GROUPS = ("Pi_tau_tu", "Pi_tau_ta", "Pi_theta_tu")

#: Modulus of the reference foam (Sylomer, PHYSICS.md §6) [Pa], the scale of the master
#: curves' reference impact.
REFERENCE_E_REF = 165e3


def _reference_impact() -> dict[str, float]:
    """The reference impact of the master curves: the reference rig's R, M and nominal V
    (read from its rig file) on the reference foam's modulus. Any other choice gives the
    same half-space master curves."""
    imp = reference_rig().impactor
    return {"R": imp.R, "M": imp.M, "V": imp.V, "E_ref": REFERENCE_E_REF}


#: ``REFERENCE_RIG`` (R [m], M [kg], V [m/s], E_ref [Pa]) is derived on access.
_DERIVED["REFERENCE_RIG"] = _reference_impact


@dataclass(frozen=True)
class ElasticScales:
    """Hertz reference of an impact, as used by the dimensionless groups.

    Attributes
    ----------
    u_el : float
        Hertz maximum penetration [m].
    a_el : float
        Hertz maximum deceleration [m/s²].
    theta : float
        Hertz half contact time [s].
    a_contact : float
        Hertz contact radius at maximum penetration sqrt(R*u_el) [m].
    Y : float
        Indentation modulus E_ref/(1-nu²) [Pa].
    E_ref : float
        The model's reference modulus [Pa] (see :data:`SCALING_MODULUS`).
    V : float
        Impact velocity [m/s].
    """

    u_el: float
    a_el: float
    theta: float
    a_contact: float
    Y: float
    E_ref: float
    V: float


def _positive(name: str, value: Any, unit: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise LabqcError(f"{name} must be a number [{unit}], got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise LabqcError(f"{name} must be a finite number > 0 [{unit}], got {value!r}")
    return v


def elastic_scales(R: float, M: float, V: float, *, material=None, E_ref: float | None = None,
                   nu: float = 0.0) -> ElasticScales:
    """Hertz scales of an impact of a paraboloid (R [m], M [kg], V [m/s]) on a half-space.

    Give either ``material`` (its ``E_ref`` and ``nu`` are used) or ``E_ref`` [Pa] and ``nu``.
    The formulas are those of :func:`labqc.solvers.hertz.hertz_scales`.
    """
    if material is not None:
        E_ref, nu = float(material.E_ref), float(material.nu)
    if E_ref is None:
        raise LabqcError("elastic_scales needs a material or the reference modulus E_ref [Pa]")
    E_ref = _positive("E_ref", E_ref, "Pa")
    nu = float(nu)
    if not (0.0 <= nu < 0.5):
        raise LabqcError(f"Poisson ratio nu must lie in [0, 0.5), got {nu!r}")
    Y = E_ref / (1.0 - nu * nu)
    hs: HertzScales = hertz_scales(_positive("R", R, "m"), _positive("M", M, "kg"),
                                   _positive("V", V, "m/s"), Y)
    return ElasticScales(u_el=hs.u_el, a_el=hs.a_el, theta=hs.theta, a_contact=hs.a_contact,
                         Y=Y, E_ref=E_ref, V=float(V))


def pi_groups(*, u_max: float, t_u: float, a_max: float, t_a: float, v_final: float,
              t_contact: float, scales: ElasticScales, tau: float | None = None
              ) -> dict[str, float | None]:
    """All dimensionless groups of one impact (measured or simulated).

    Parameters
    ----------
    u_max, t_u, a_max, t_a, v_final, t_contact : float
        Maximum penetration [m] at t_u [s], maximum deceleration [m/s²] at t_a [s], rebound
        speed [m/s] (positive), contact duration [s]; times from contact onset.
    scales : ElasticScales
        The Hertz reference (:func:`elastic_scales`).
    tau : float, optional
        Characteristic time of the material [s]; groups with tau are None without it.
    """
    th = scales.theta
    out: dict[str, float | None] = {
        "Pi_u": u_max / scales.u_el,
        "Pi_rest": v_final / scales.V,
        "Pi_a": a_max / scales.a_el,
        "t_u_theta": t_u / th,
        "t_a_theta": t_a / th,
        "t_contact_theta": t_contact / th,
        "Pi_theta_tu": th / t_u if t_u > 0 else None,
        "Pi_tau_theta": None, "Pi_tau_tu": None, "Pi_tau_ta": None,
    }
    if tau is not None:
        out["Pi_tau_theta"] = tau / th
        out["Pi_tau_tu"] = tau / t_u if t_u > 0 else None
        out["Pi_tau_ta"] = tau / t_a if t_a > 0 else None
    return out


def pi_from_result(result) -> dict[str, float | None]:
    """The groups of a solver's :class:`~labqc.solvers.ImpactResult`, by :func:`pi_groups`."""
    imp = result.impactor
    sc = elastic_scales(imp.R, imp.M, imp.V, material=result.material)
    return pi_groups(u_max=result.u_max, t_u=result.t_u, a_max=result.a_max, t_a=result.t_a,
                     v_final=result.v_final, t_contact=result.t_contact, scales=sc,
                     tau=getattr(result.material, "tau", None))


def tau_from_pi(Pi_tau_theta, scales: ElasticScales):
    """Characteristic time tau [s] = Pi_tau_theta * theta (vectorised)."""
    return Pi_tau_theta * scales.theta


def pi_tau_theta(tau, scales: ElasticScales):
    """Pi_tau_theta = tau/theta for tau [s] (vectorised)."""
    return tau / scales.theta


def chi_el(R: float, u_el: float, H: float) -> float:
    """Finite-specimen group chi = sqrt(R*u_el)/H (R, u_el, H in m); 0 for H = inf."""
    H = float(H)
    if math.isinf(H):
        return 0.0
    return math.sqrt(_positive("R", R, "m") * _positive("u_el", u_el, "m")) / _positive(
        "H", H, "m")


def thickness_for_chi(R: float, u_el: float, chi: float) -> float:
    """Specimen thickness H [m] giving chi = sqrt(R*u_el)/H (inf for chi = 0)."""
    if chi == 0:
        return math.inf
    return math.sqrt(_positive("R", R, "m") * _positive("u_el", u_el, "m")) / _positive(
        "chi", chi, "-")


def modulus_for_u_el(u_el: float, R: float, M: float, V: float) -> float:
    """Indentation modulus Y [Pa] whose Hertz penetration is ``u_el`` [m] (R, M, V in SI).

    Inverse of u_el = (15/16)^0.4 R^-0.2 M^0.4 V^0.8 Y^-0.4; checked against
    :func:`elastic_scales` in the tests.
    """
    u_el = _positive("u_el", u_el, "m")
    c = (15.0 / 16.0) ** 0.4 * R**-0.2 * M**0.4 * V**0.8
    return (c / u_el) ** 2.5


def check_model(model: str) -> str:
    """Normalise a model name (case-insensitive) or raise naming the allowed ones (the
    registered models with master curves)."""
    key = str(model).strip().upper()
    models = master_curve_models()
    if key not in models:
        raise LabqcError(f"unknown model {model!r} for the master curves; allowed: "
                         f"{', '.join(models)}")
    return key


def shape_of(material) -> float | None:
    """The material's shape parameter (its model's ``shape``: alpha, beta, gamma, lam ...),
    None for a model without one (MX)."""
    key = model_info(material.name).shape
    return None if key is None else float(material.params[key])


def fixed_of(material) -> dict[str, float]:
    """The material's fixed parameters (its model's ``fixed``, e.g. q of FZ; {} for most)."""
    return {f: float(material.params[f]) for f in model_info(material.name).fixed}


def material_for(model: str, shape: float | None, Pi_tau_theta: float, *, R: float, M: float,
                 V: float, E_ref: float, nu: float = 0.0, fixed=None):
    """The material with reference modulus ``E_ref`` [Pa] whose tau = Pi_tau_theta * theta.

    theta is the Hertz half contact time of the impactor (R [m], M [kg], V [m/s]) on that
    material; ``shape`` is the model's shape parameter (alpha/beta/gamma/lam; ignored for MX);
    ``fixed`` the values of its fixed parameters (e.g. ``{"q": 0.5}``), if it has any.
    """
    model = check_model(model)
    info = model_info(model)
    sc = elastic_scales(R, M, V, E_ref=E_ref, nu=nu)
    tau = _positive("Pi_tau_theta", Pi_tau_theta, "-") * sc.theta
    params: dict[str, float] = {info.modulus: E_ref, "tau": tau, "nu": nu}
    key = info.shape
    if key is not None:
        if shape is None:
            raise LabqcError(f"model {model} needs its shape parameter {key}")
        params[key] = float(shape)
    params.update(info.check_fixed(fixed))
    return material(model, **params)
