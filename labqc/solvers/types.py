"""Result type of the impact solvers; the impactor and specimen are the rig description's
(:mod:`labqc.rig`), re-exported here."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from labqc.errors import LabqcError
from labqc.rig import BASES, PROFILES, Impactor, Specimen
from labqc.solvers.hertz import HertzScales

__all__ = ["Impactor", "Specimen", "ImpactResult", "SHAPES", "BASES"]

#: Impactor profiles (the rig description's names, kept here for the solvers' callers).
SHAPES = PROFILES


def _hermite(s, h, y0, y1, d0, d1):
    """Cubic Hermite interpolant on [t0, t0 + h] at s = (t - t0)/h from values and slopes."""
    s2 = s * s
    s3 = s2 * s
    return ((2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * h * d0 + (3 * s2 - 2 * s3) * y1
            + (s3 - s2) * h * d1)


@dataclass(frozen=True, eq=False)
class ImpactResult:
    """One simulated impact. Times are measured from contact onset.

    Arrays (over the contact, then a short free flight after separation):
    ``t`` [s], ``u`` penetration [m] (positive into the specimen), ``v`` = du/dt [m/s],
    ``a`` deceleration [m/s²] (positive while the specimen pushes back; includes rail
    friction, as a sensor on the sled would see it), ``F`` contact force [N],
    ``contact_radius`` [m].

    Scalars: ``u_max`` (u_ve) at ``t_u``, ``a_max`` (a_ve) at ``t_a``, ``F_max``,
    ``v_final`` rebound speed at separation [m/s] (positive), ``t_contact`` [s].
    ``hertz`` holds the elastic scales (with ``material.E_ref``), ``pi`` the dimensionless
    groups, ``solver`` the solver's name, ``settings`` its numerical settings and
    diagnostics, ``validity`` warnings about the model's limits.
    """

    t: np.ndarray
    u: np.ndarray
    v: np.ndarray
    a: np.ndarray
    F: np.ndarray
    contact_radius: np.ndarray
    u_max: float
    t_u: float
    a_max: float
    t_a: float
    F_max: float
    v_final: float
    t_contact: float
    hertz: HertzScales
    pi: dict[str, float | None]
    solver: str
    settings: dict[str, Any]
    material: Any
    impactor: Impactor
    specimen: Specimen
    validity: tuple[str, ...] = ()
    provenance: dict[str, Any] = field(default_factory=dict)

    def interpolate(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """u, v, a at times ``t`` [s] inside [0, t[-1]]: cubic Hermite for u and v
        (using v and -a as slopes), linear for a."""
        t = np.asarray(t, dtype=float)
        if np.any((t < self.t[0]) | (t > self.t[-1])):
            raise LabqcError(f"interpolation times must lie in [0, {self.t[-1]:.6g}] s")
        i = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.t.size - 2)
        h = self.t[i + 1] - self.t[i]
        s = (t - self.t[i]) / h
        u = _hermite(s, h, self.u[i], self.u[i + 1], self.v[i], self.v[i + 1])
        v = _hermite(s, h, self.v[i], self.v[i + 1], -self.a[i], -self.a[i + 1])
        a = np.interp(t, self.t, self.a)
        return u, v, a

    def summary(self) -> dict[str, Any]:
        """The scalars, Π groups, scales and provenance as a JSON-able dict."""
        h = self.hertz
        return {
            "u_max": self.u_max,
            "t_u": self.t_u,
            "a_max": self.a_max,
            "t_a": self.t_a,
            "F_max": self.F_max,
            "v_final": self.v_final,
            "t_contact": self.t_contact,
            "pi": dict(self.pi),
            "hertz": {"u_el": h.u_el, "a_el": h.a_el, "F_el": h.F_el, "theta": h.theta,
                      "a_contact": h.a_contact, "Y": h.Y},
            "material": {"model": self.material.name, **self.material.params},
            "impactor": {"R": self.impactor.R, "M": self.impactor.M, "V": self.impactor.V,
                         "friction": self.impactor.friction, "shape": self.impactor.shape},
            "specimen": {"thickness": self.specimen.thickness, "radius": self.specimen.radius,
                         "base": self.specimen.base},
            "solver": self.solver,
            "settings": dict(self.settings),
            "validity": list(self.validity),
            "provenance": dict(self.provenance),
        }
