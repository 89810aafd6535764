"""Indentation relaxation -> equilibrium indentation modulus Y (thesis §3.2.5, Eq. 4.12).

A sphere of radius R is pressed to a depth u and held; the force relaxes to a plateau F.
For a paraboloid on a half-space (Hertz) the equilibrium indentation modulus is

    Y = 3/4 · F · R^-1/2 · u^-3/2                                      (thesis Eq. 4.12)

(the thesis prints 165·10⁶ Pa for the Sylomer; the arithmetic with F = 12.3 N, R = 25 mm,
u = 5 mm gives 165·10³ Pa). labqc also offers the exact sphere (Sneddon) and the finite
specimen (axisymmetric FE, bonded or frictionless base): at u/R = 0.2 and a 100 mm thick
specimen these differ from Eq. 4.12 by several per cent.

**Plateau detection.** Over the hold (the depth within ``hold_tolerance`` of its final
value), the force is fitted as F = a + b·log10(s) on the last ``window_decades`` of the
hold time s; the force has reached its plateau when the drift |b| (force change per decade)
is at most ``plateau_drift``·F plus twice its standard error. The plateau window is then
extended back as long as that holds; the plateau force is the fit's value at the end of the
record, with the fit uncertainty and one decade of the residual drift as its uncertainty.
A force still relaxing is refused (Y would be overestimated) unless ``require_plateau`` is
false.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from labqc._version import __version__
from labqc.errors import LabqcError
from labqc.identify.priors import Prior
from labqc.identify.records import RelaxationRecord
from labqc.solvers.hertz import sneddon_F, sneddon_u

__all__ = ["RelaxationSettings", "RelaxationResult", "identify_relaxation", "hertz_Y",
           "GEOMETRIES"]

GEOMETRIES = ("paraboloid", "sphere")


@dataclass(frozen=True)
class RelaxationSettings:
    """Settings of :func:`identify_relaxation`.

    Attributes
    ----------
    plateau_drift : float
        Largest admissible relative force drift per decade of time on the plateau.
    window_decades : float
        Length (decades of hold time) of the last window that must be flat.
    hold_tolerance : float
        Relative depth deviation that still counts as held.
    require_plateau : bool
        Refuse a record without plateau (else: warn and use the last value).
    """

    plateau_drift: float = 0.01
    window_decades: float = 0.5
    hold_tolerance: float = 0.01
    require_plateau: bool = True

    def __post_init__(self):
        if not (0 < self.plateau_drift < 1):
            raise LabqcError("plateau_drift must lie in (0, 1)")
        if not (0.05 <= self.window_decades <= 3):
            raise LabqcError("window_decades must lie in [0.05, 3]")
        if not (0 < self.hold_tolerance < 0.5):
            raise LabqcError("hold_tolerance must lie in (0, 0.5)")


@dataclass(frozen=True)
class RelaxationResult:
    """Equilibrium indentation modulus from a relaxation test (SI units).

    Attributes
    ----------
    Y, Y_std : float
        Indentation modulus E_inf/(1 - nu²) [Pa] for the chosen geometry, standard
        uncertainty.
    Y_eq412 : float
        Eq. 4.12 (paraboloid on a half-space), the thesis' formula [Pa].
    E : float
        Y·(1 - nu²) [Pa].
    F_plateau, F_plateau_std : float
        Plateau force [N].
    depth, depth_std : float
        Held depth [m].
    plateau : (float, float)
        Time span [s] of the plateau window.
    drift_per_decade : float
        Fitted relative force change per decade on the plateau (negative: still relaxing).
    plateau_found : bool
    geometry, thickness, radius, base, nu, R :
        The contact model used.
    correction : float
        Y / Y_eq412.
    warnings : tuple of str
    provenance : dict
    """

    Y: float
    Y_std: float
    Y_eq412: float
    E: float
    F_plateau: float
    F_plateau_std: float
    depth: float
    depth_std: float
    plateau: tuple[float, float]
    drift_per_decade: float
    plateau_found: bool
    geometry: str
    thickness: float
    radius: float
    base: str
    nu: float
    R: float
    correction: float
    warnings: tuple[str, ...] = ()
    provenance: dict[str, Any] = field(default_factory=dict)

    def prior(self) -> Prior:
        """The equilibrium modulus as auxiliary data (``Y_eq``) for identification."""
        return Prior("Y_eq", self.Y, self.Y_std,
                     source=f"relaxation test ({self.provenance.get('source', 'record')})")

    def summary(self) -> dict[str, Any]:
        d = asdict(self)
        d["plateau"] = list(self.plateau)
        d["warnings"] = list(self.warnings)
        return d


def hertz_Y(F, R: float, depth):
    """Thesis Eq. 4.12: Y = 3/4·F·R^-1/2·u^-3/2 [Pa] (F [N], R, u [m])."""
    return 0.75 * np.asarray(F, float) / math.sqrt(R) / np.asarray(depth, float) ** 1.5


def _unit_force(geometry: str, R: float, depth: float, thickness: float, radius: float,
                base: str, nu: float) -> tuple[float, str]:
    """Force [N] for Y = 1 Pa (E = 1 - nu²) of the chosen contact model, and its name."""
    if math.isinf(thickness):
        if geometry == "paraboloid":
            return 4.0 / 3.0 * math.sqrt(R) * depth ** 1.5, "Hertz (paraboloid, half-space)"
        from scipy.optimize import brentq

        if depth >= 0.5 * R:
            raise LabqcError(f"depth {depth:g} m is too large for the exact sphere (R = {R:g} m)")
        a = brentq(lambda x: float(sneddon_u(x, R)) - depth, 1e-12 * R, 0.999 * R,
                   xtol=1e-15 * R)
        return float(sneddon_F(a, R, 1.0)), "Sneddon (exact sphere, half-space)"
    from labqc.fe import indent_specimen

    Rs = radius if math.isfinite(radius) else 30.0 * thickness
    s = indent_specimen(Rs, thickness, nu, R, depth, base=base, E=1.0 - nu * nu,
                        shape=geometry)
    return float(s.F), (f"axisymmetric FE ({geometry}, H = {thickness:g} m, Rs = {Rs:g} m, "
                        f"{base} base, nu = {nu:g})")


def identify_relaxation(rec: RelaxationRecord, R: float, *, depth: float | None = None,
                        geometry: str = "paraboloid", thickness: float = math.inf,
                        radius: float = math.inf, base: str = "bonded", nu: float = 0.0,
                        settings: RelaxationSettings | None = None) -> RelaxationResult:
    """Equilibrium indentation modulus Y from an indentation-relaxation record.

    Parameters
    ----------
    rec : RelaxationRecord
        Force [N] over time [s] at a held depth (column or ``depth``).
    R : float
        Indenter radius [m].
    depth : float, optional
        Held depth [m] if the record has no depth column.
    geometry : {"paraboloid", "sphere"}
        Indenter model; "paraboloid" on a half-space is the thesis' Eq. 4.12.
    thickness, radius, base, nu :
        Specimen (thickness inf: half-space).
    settings : RelaxationSettings, optional

    Raises
    ------
    LabqcError
        Bad input, no hold, or no plateau (force still relaxing) when it is required.
    """
    s = settings or RelaxationSettings()
    if not isinstance(rec, RelaxationRecord):
        raise LabqcError("rec must be a RelaxationRecord (labqc.identify.read_relaxation)")
    if not (math.isfinite(R) and R > 0):
        raise LabqcError(f"indenter radius R must be a finite number > 0 [m], got {R!r}")
    if geometry not in GEOMETRIES:
        raise LabqcError(f"geometry must be one of {', '.join(GEOMETRIES)}, got {geometry!r}")
    if not 0 <= nu < 0.5:
        raise LabqcError(f"Poisson ratio nu must lie in [0, 0.5), got {nu!r}")
    t, F = rec.t, rec.force
    if rec.depth is not None:
        d_all = rec.depth
    elif depth is not None:
        if not (math.isfinite(depth) and depth > 0):
            raise LabqcError(f"depth must be a finite number > 0 [m], got {depth!r}")
        d_all = np.full(t.size, float(depth))
    else:
        raise LabqcError("the held depth is unknown: the record has no depth column; give it")
    warnings: list[str] = []
    # --- hold: depth within tolerance of its final value, up to the end of the record
    d_hold = float(np.median(d_all[d_all.size // 2:]))
    if not d_hold > 0:
        raise LabqcError(f"the held depth must be > 0 m, got {d_hold!r}")
    off = np.abs(d_all - d_hold) > s.hold_tolerance * d_hold
    i0 = int(np.flatnonzero(off)[-1]) + 1 if off.any() else 0
    if rec.depth is None:
        i0 = max(i0, int(np.argmax(F)))  # nominal depth: the hold starts at the force peak
    if t.size - i0 < 20:
        raise LabqcError(f"the depth is held for only {t.size - i0} samples at the end of the "
                         "record; a relaxation analysis needs at least 20")
    t_hold = float(t[i0]) if i0 > 0 else float(t[0])
    sel = np.arange(i0, t.size)
    # hold time from the start of the hold (time origin of the relaxation)
    sh = t[sel] - t_hold
    good = sh > 0
    sel, sh = sel[good], sh[good]
    if sel.size < 20:
        raise LabqcError("too few samples in the hold for a relaxation analysis")
    Fh = F[sel]
    if not np.all(np.isfinite(Fh)) or np.median(Fh) <= 0:
        raise LabqcError("the force in the hold must be positive (pressing into the specimen)")
    ls = np.log10(sh)
    ls_end = float(ls[-1])

    def drift_fit(lo):
        m = ls >= lo
        if m.sum() < 10:
            return None
        X = np.column_stack([np.ones(m.sum()), ls[m] - ls_end])
        coef, *_ = np.linalg.lstsq(X, Fh[m], rcond=None)
        res = Fh[m] - X @ coef
        dof = max(m.sum() - 2, 1)
        s2 = float(res @ res) / dof
        cov = s2 * np.linalg.inv(X.T @ X)
        return coef, cov, m

    span = ls_end - float(ls[0])
    w = min(s.window_decades, 0.9 * span)
    fit = drift_fit(ls_end - w)
    if fit is None:
        raise LabqcError("too few samples in the last part of the hold to test for a plateau")
    (a, b), cov, m = fit
    b_std = math.sqrt(cov[1, 1])
    flat = abs(b) <= s.plateau_drift * a + 2.0 * b_std
    if not flat:
        msg = (f"no force plateau: at the end of the record (t = {t[-1]:.4g} s) the force "
               f"still changes by {100 * b / a:+.2g} % per decade of time (allowed: "
               f"{100 * s.plateau_drift:g} %); the equilibrium modulus would be "
               f"{'over' if b < 0 else 'under'}estimated. Record longer")
        if s.require_plateau:
            raise LabqcError(msg)
        warnings.append(msg + "; the last value is used")
    F_pl = float(a)  # fit value at the end of the record (ls - ls_end = 0)
    F_std = math.sqrt(float(cov[0, 0]) + b * b)  # fit ⊕ one decade of residual drift
    d_win = d_all[sel][m]
    d_mean = float(np.mean(d_win))
    d_std = float(np.std(d_win) / math.sqrt(d_win.size)) if d_win.size > 1 else 0.0
    Y412 = float(hertz_Y(F_pl, R, d_mean))
    F1, how = _unit_force(geometry, R, d_mean, float(thickness), float(radius), base, nu)
    Y = F_pl / F1
    rel = math.hypot(F_std / F_pl, 1.5 * d_std / d_mean)
    if d_mean / R > 0.1 and geometry == "paraboloid":
        warnings.append(f"u/R = {d_mean / R:.2f} > 0.1: the paraboloid (Hertz) differs from the "
                        "exact sphere there; consider the sphere (--profile sphere; Python: "
                        "geometry='sphere')")
    if math.isinf(thickness):
        chi = 0.0
    else:
        chi = math.sqrt(R * d_mean) / thickness
    if math.isinf(thickness):
        warnings.append("half-space assumed: a finite specimen stiffens the indentation "
                        "(give its thickness for the FE correction)")
    prov = {"software": "labqc", "version": __version__, "settings": asdict(s),
            "source": rec.meta.get("source", ""), "contact_model": how, "chi": chi,
            "t_hold_start": t_hold, "n_plateau": int(m.sum())}
    # descriptive: from when on the force stays within the drift tolerance of the plateau
    far = np.abs(Fh - F_pl) > max(s.plateau_drift * F_pl, 3.0 * math.sqrt(cov[0, 0]) *
                                  math.sqrt(max(int(m.sum()), 1)))
    k_reach = int(np.flatnonzero(far)[-1]) + 1 if far.any() else 0
    k_reach = min(k_reach, sh.size - 1)
    t_pl = (float(t_hold + sh[k_reach]), float(t[-1]))
    return RelaxationResult(
        Y=float(Y), Y_std=float(Y * rel), Y_eq412=Y412, E=float(Y * (1 - nu * nu)),
        F_plateau=F_pl, F_plateau_std=F_std, depth=d_mean, depth_std=d_std, plateau=t_pl,
        drift_per_decade=float(b / a), plateau_found=bool(flat), geometry=geometry,
        thickness=float(thickness), radius=float(radius), base=base, nu=float(nu), R=float(R),
        correction=float(Y / Y412), warnings=tuple(warnings), provenance=prov)
