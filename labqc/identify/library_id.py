"""Identification from the master curves: every model, one or several impacts, with priors.

The unknowns are ``q = (ln E_ref, c, ln tau)`` (:mod:`labqc.identify.models`). For a trial q
and every impact, the Hertz scales of E_ref give u_el, theta, a_el and Pi_tau_theta =
tau/theta (and chi = sqrt(R u_el)/H for a finite specimen); the master curves give Pi_u,
Pi_rest, t_u/theta, ... and hence the predicted features u_max = u_el Pi_u, t_u = theta
(t_u/theta), v_final = V Pi_rest (a_max, t_a, t_contact likewise). The residuals are the
differences to the measured features divided by their uncertainty σ (measurement ⊕ library
interpolation ⊕ a model-error floor), plus one residual per prior (auxiliary test). The
features of one impact that share the contact onset's error (its signed component c per
feature, :attr:`ImpactData.onset_component`: without a surface reference a late onset lowers
u_max by V·δt0 and t_u, t_a, t_contact by δt0) are whitened with their covariance
C = diag(σ² − c²) + c cᵀ instead (:func:`_whitening`, a rank-one update); with c = 0 the
rows are the plain ratios.

1. **Scan** -- the normalised misfit on the table's shape nodes × Pi_tau_theta at
   ``scan_per_decade``; E_ref per node from the priors (SRKV + Y: E_inf fixed, thesis §4.5.1;
   LOG + lam/E0: E0 = lam/(lam/E0), thesis §4.5.2) or, without a modulus prior, in closed
   form (u_max and t_u scale like E^-0.4 at fixed Pi_tau_theta). Every local minimum is a
   candidate (e.g. the two Pi_tau_theta branches of the LOG restitution curve).
2. **Polish** -- each candidate by bounded least squares on the interpolated curves.
3. **Corrections** -- the master curves assume no rail friction and a paraboloid; the
   difference to the real conditions (friction, exact sphere, finite specimen when the
   library has no table for it) is computed by two simulations of the candidate and the
   candidates are polished again with it. With a layer table and a sphere the pair is
   simulated on the specimen itself (the sphere's effect is larger on a finite block than
   on a half-space); otherwise on a half-space.
4. **Selection** -- the in-range candidate of least misfit is selected; others within
   ``keep_delta_chi2`` are kept (ambiguous), the rest rejected with the reason (the
   feature it fails, by how many sigma, or the library range it leaves). A solution at the
   edge of the library is never extrapolated.
5. **Uncertainty** -- covariance (JᵀJ)^-1 of the normalised residuals, correlations and
   the condition number; every prior is checked against the fit without it
   (contradictory auxiliary data raise).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from labqc._version import __version__
from labqc.errors import LabqcError, SimulationError
from labqc.identify.conditions import FEATURES, ImpactData, RigSetup
from labqc.identify.curves import default_curves
from labqc.identify.lm import levenberg_marquardt, levenberg_marquardt_many
from labqc.identify.models import ModelSpec, model_spec
from labqc.materials.registry import model_info
from labqc.identify.priors import Prior, check_priors
from labqc.identify.result import Candidate, Identification
from labqc.solvers import Impactor, Specimen, simulate
from labqc.solvers.hertz import hertz_scales

__all__ = ["LibrarySettings", "identify_library", "DEFAULT_FEATURES", "predict_features"]

#: The features of the thesis' procedures (acceleration is fragile, thesis Fig. 4.2).
DEFAULT_FEATURES = ("u_max", "t_u", "v_final")

#: Response group and Hertz scale of every feature, and the power of E_ref it scales with at
#: fixed Pi_tau_theta (u_el, theta ~ E^-0.4, a_el ~ E^0.4).
_MAP = {"u_max": ("Pi_u", "u_el", -0.4), "t_u": ("t_u_theta", "theta", -0.4),
        "v_final": ("Pi_rest", "V", 0.0), "a_max": ("Pi_a", "a_el", 0.4),
        "t_a": ("t_a_theta", "theta", -0.4), "t_contact": ("t_contact_theta", "theta", -0.4)}

#: Relative standard uncertainty assumed for a feature whose uncertainty is not given.
DEFAULT_REL_STD = {"u_max": 0.005, "t_u": 0.01, "v_final": 0.01, "a_max": 0.05, "t_a": 0.05,
                   "t_contact": 0.05}

_PENALTY = 1e3
_FAIL = 1e3


@dataclass(frozen=True)
class LibrarySettings:
    """Settings of :func:`identify_library` (recorded in the provenance).

    Attributes
    ----------
    features : tuple of str
        Impact features to match (subset of u_max, t_u, v_final, a_max, t_a, t_contact).
    model_error : float
        Relative model-error floor added in quadrature to every feature's uncertainty (how
        well a creep law can describe a real foam). The master curves' own error is stated
        by the lookup and the measured impact velocity's by its uncertainty (both added
        separately); on synthetic traces from the law itself (``benchmarks/
        uncertainty_coverage.py``, which states its own floor, 0.03 %) what is left is the
        analysis' V and rail friction being off by more than their stated uncertainties
        (0.01-0.08 % in u_max and v_final, ``benchmarks/prediction_error.py``): with no
        floor MX was 82-84 % covered there (|z| to 12.9), with 0.03 % 95-96 %. The 0.2 %
        default is kept for real foams (no measurement of a law's misfit to one says less).
    scan_per_decade : int
        Pi_tau_theta nodes per decade of the candidate scan.
    scan_floor : float
        Relative uncertainty floor of the scan (makes the coarse scan's misfit smooth).
    max_candidates : int
        Most local minima of the scan that are polished.
    keep_delta_chi2 : float
        Candidates within this misfit of the selected one are kept (ambiguous).
    corrections : bool
        Correct for rail friction, exact-sphere profile and (without a layer table) the
        finite specimen by simulation (see module docstring).
    correction_tol : float
        Solver tolerance of the correction simulations.
    contradiction_sigma : float
        A prior further than this many sigma from what the impacts alone say raises.
    tension_sigma : float
        ... and further than this many sigma gives a warning.
    range_slack : float
        Relative distance to a table edge below which a solution counts as at the edge.
    scan_screen, scan_screen_factor : float
        Scan minima with a misfit above best + max(scan_screen, scan_screen_factor × best)
        are rejected without polishing.
    polish_order : int
        2 (default): the polish's Levenberg-Marquardt steps minimise a quadratic model of
        the residuals (:func:`~labqc.identify.lm.levenberg_marquardt_many`), which follows
        a curved valley of weakly determined parameters (PL) in a few steps; 1: the linear
        steps of labqc before (the same minimum, several times more look-ups on such a
        valley; kept to reproduce earlier results).
    """

    features: tuple[str, ...] = DEFAULT_FEATURES
    model_error: float = 0.002
    scan_per_decade: int = 4
    scan_floor: float = 0.01
    max_candidates: int = 6
    keep_delta_chi2: float = 9.0
    corrections: bool = True
    correction_tol: float = 1e-3
    contradiction_sigma: float = 5.0
    tension_sigma: float = 3.0
    range_slack: float = 1e-4
    scan_screen: float = 1e3
    scan_screen_factor: float = 30.0
    polish_order: int = 2

    def __post_init__(self):
        feats = tuple(self.features)
        bad = [f for f in feats if f not in FEATURES]
        if bad or not feats or len(set(feats)) != len(feats):
            raise LabqcError(f"features must be distinct names from {', '.join(FEATURES)}; "
                             f"got {feats!r}")
        object.__setattr__(self, "features", feats)
        if not (0 <= self.model_error < 0.5):
            raise LabqcError(f"model_error must lie in [0, 0.5), got {self.model_error!r}")
        if int(self.scan_per_decade) < 1 or int(self.max_candidates) < 1:
            raise LabqcError("scan_per_decade and max_candidates must be >= 1")
        if self.contradiction_sigma <= 0 or self.keep_delta_chi2 < 0:
            raise LabqcError("contradiction_sigma must be > 0 and keep_delta_chi2 >= 0")
        if self.polish_order not in (1, 2):
            raise LabqcError(f"polish_order must be 1 (linear steps) or 2 (quadratic model), "
                             f"got {self.polish_order!r}")


def _fmt(v: float) -> str:
    return f"{v:.4g}"


class _Problem:
    """Residuals of the features (and priors) for parameter rows Q, vectorised."""

    def __init__(self, spec: ModelSpec, impacts: list[ImpactData], setup: RigSetup, curves,
                 features: tuple[str, ...], priors: tuple[Prior, ...], model_error: float):
        self.spec, self.impacts, self.setup, self.curves = spec, impacts, setup, curves
        self.features, self.priors = tuple(features), tuple(priors)
        self.nu, self.base = setup.nu, setup.base
        self.finite = not setup.is_halfspace
        self.layered = self.finite and curves.has(spec.name, True, setup.base)
        self.ranges = curves.ranges(spec.name, self.layered, setup.base)
        if self.layered:
            lo, hi = self.ranges["nu"]
            if not lo - 1e-12 <= self.nu <= hi + 1e-12:
                raise LabqcError(f"Poisson ratio nu = {self.nu:g} is outside the library's "
                                 f"finite-specimen range [{lo:g}, {hi:g}]")
        n_i, n_f = len(impacts), len(self.features)
        Y1 = 1.0 / (1.0 - self.nu ** 2)  # scales at E_ref = 1 Pa
        self.scales1 = {"u_el": np.empty(n_i), "theta": np.empty(n_i), "a_el": np.empty(n_i),
                        "V": np.empty(n_i)}
        for i, imp in enumerate(impacts):
            hs = hertz_scales(setup.R, setup.M, imp.V, Y1)
            self.scales1["u_el"][i], self.scales1["theta"][i] = hs.u_el, hs.theta
            self.scales1["a_el"][i], self.scales1["V"][i] = hs.a_el, imp.V
        self.meas = np.empty((n_i, n_f))
        self.sig_meas = np.empty((n_i, n_f))
        for i, imp in enumerate(impacts):
            for j, f in enumerate(self.features):
                v = imp.value(f)
                if not math.isfinite(v) or v <= 0:
                    raise LabqcError(f"impact {imp.label or i + 1}: feature {f} = {v!r} is not "
                                     "available; drop it from the features")
                s = imp.std(f)
                self.meas[i, j] = v
                self.sig_meas[i, j] = s if math.isfinite(s) and s > 0 else (
                    DEFAULT_REL_STD[f] * v)
        # the signed onset component of each feature's measurement uncertainty (shared by
        # the features of one impact: covariance c_i c_j); zero where the impact gives none
        # or the feature's uncertainty was not given (then DEFAULT_REL_STD, independent)
        self.onset_c = np.zeros((n_i, n_f))
        for i, imp in enumerate(impacts):
            comp = getattr(imp, "onset_component", None) or {}
            for j, f in enumerate(self.features):
                s = imp.std(f)
                if f in comp and math.isfinite(s) and s > 0:
                    self.onset_c[i, j] = math.copysign(min(abs(comp[f]), s), comp[f])
        # the impact velocity's stated standard uncertainty (0 where the impact gives none):
        # the predictions scale with V, so its error moves every predicted feature of the
        # impact together (set_sigma: the component v_comp, covariance v_comp v_compᵀ)
        self.sig_V = np.array([imp.std("V") if math.isfinite(imp.std("V")) and
                               imp.std("V") > 0 else 0.0 for imp in impacts])
        self.v_comp = np.zeros((n_i, n_f))
        self.model_error = float(model_error)
        self.corr = np.zeros((n_i, n_f))
        self.sigma = np.sqrt(self.sig_meas ** 2 + (self.model_error * self.meas) ** 2)
        self.n_eval = 0
        self.n_polish_calls = 0
        self.second_order = True  # the polish's LM steps (LibrarySettings.polish_order)
        self._err_keys = tuple(dict.fromkeys(_MAP[f][0] for f in self.features))
        self._memo: dict[tuple, dict] = {}

    # -- predictions ---------------------------------------------------------------------
    def _unpack(self, Q):
        Q = np.atleast_2d(np.asarray(Q, float))
        E = np.exp(Q[:, 0])
        tau = np.exp(Q[:, -1])
        s = self.spec.from_c(Q[:, 1]) if self.spec.shape_key is not None else None
        return Q, E, s, tau

    def predict(self, Q, with_corr: bool = True, full: bool = True) -> dict:
        """Predicted features (m, n_imp, n_f), their library errors, range excess, ok.

        ``full=False`` returns only ``pred``, ``ok`` and ``excess`` (what the residual rows
        need; no error estimates, responses or status are assembled). The last few results
        are remembered (the same point is asked for by several checks); callers must not
        modify the returned arrays.
        """
        Q = np.atleast_2d(np.asarray(Q, float))
        base = (Q.tobytes(), Q.shape, self.corr.tobytes())
        fulls = (True,) if full else (True, False)
        for f in fulls:
            hit = self._memo.get(base + (bool(with_corr), f))
            if hit is not None:
                return hit
        for f in fulls:  # the same point with(out) the corrections: they only shift pred
            hit = self._memo.get(base + (not with_corr, f))
            if hit is not None:
                out = dict(hit)
                out["pred"] = hit["pred"] + (self.corr if with_corr else -self.corr)[None]
                self._memo[base + (bool(with_corr), f)] = out
                return out
        key = base + (bool(with_corr),)
        out = self._predict(Q, with_corr, full)
        if len(self._memo) >= 16:
            self._memo.clear()
        self._memo[key + (bool(full),)] = out
        return out

    def _predict(self, Q, with_corr: bool, full: bool) -> dict:
        Q, E, s, tau = self._unpack(Q)
        m, n_i = Q.shape[0], len(self.impacts)
        fac = (E ** -0.4)[:, None]
        theta = self.scales1["theta"][None, :] * fac
        P = tau[:, None] / theta  # (m, n_i)
        lo, hi = self.ranges["Pi_tau_theta"]
        if P.min() >= lo and P.max() <= hi:
            excess = np.zeros(P.shape)
            Pc = P
        else:
            lp = np.log10(P)
            excess = (np.maximum(math.log10(lo) - lp, 0.0)
                      + np.maximum(lp - math.log10(hi), 0.0))
            Pc = np.minimum(np.maximum(P, lo), hi)  # np.clip, without its overhead
        u_el = self.scales1["u_el"][None, :] * fac
        if self.layered:
            chi = np.sqrt(self.setup.R * u_el) / self.setup.thickness
            c_lo, c_hi = self.ranges["chi"]
            excess = excess + np.maximum(chi - c_hi, 0.0)
            chic = np.minimum(np.maximum(chi, c_lo), c_hi)
        else:
            chi = np.zeros_like(P)
            chic = chi
        shape = None
        if s is not None:
            s_lo, s_hi = self.ranges["shape"]
            shape = np.minimum(np.maximum(s, s_lo), s_hi)
            shape = shape if n_i == 1 else np.repeat(shape, n_i)  # row-major (m, n_i)
        r = self.curves.responses(self.spec.name, shape, Pc.ravel(), chic.ravel(), self.nu,
                                  self.base, self.layered,
                                  errors=self._err_keys if full else (), with_status=full,
                                  fixed=self.spec.fixed_values,
                                  names=None if full else self._err_keys)
        self.n_eval += P.size
        scale = {"u_el": u_el, "theta": theta, "a_el": self.scales1["a_el"][None, :] / fac,
                 "V": self.scales1["V"][None, :]}
        n_f = len(self.features)
        pred = np.empty((m, n_i, n_f))
        for j, f in enumerate(self.features):
            key, sc, _ = _MAP[f]
            pred[:, :, j] = r[key].reshape(m, n_i) * scale[sc]
        if with_corr:
            pred += self.corr[None, :, :]
        ok = r["ok"].reshape(m, n_i) & np.isfinite(pred).all(axis=2)
        if not full:
            return {"pred": pred, "ok": ok, "excess": excess}
        err = np.empty((m, n_i, n_f))
        for j, f in enumerate(self.features):
            key, sc, _ = _MAP[f]
            err[:, :, j] = r["error"][key].reshape(m, n_i) * scale[sc]
        return {"pred": pred, "err": err, "excess": excess, "ok": ok, "Pi": P, "chi": chi,
                "u_el": u_el, "theta": theta, "a_el": scale["a_el"],
                "resp": {k: v.reshape(m, n_i) for k, v in r.items()
                         if k not in ("error", "ok", "status")},
                "status": np.asarray(r["status"]).reshape(m, n_i)}

    @property
    def sigma(self) -> np.ndarray:
        """Each feature's full standard uncertainty (n_imp, n_f): measurement ⊕ library
        error ⊕ impact velocity ⊕ model-error floor. Setting it also sets the residuals'
        whitening (with the onset components and the velocity components ``v_comp``)."""
        return self._sigma

    @sigma.setter
    def sigma(self, value) -> None:
        self._sigma = np.asarray(value, float)
        self._white = _whitening(self._sigma, self.onset_c, self.v_comp)

    def velocity_component(self, q) -> np.ndarray:
        """The change (n_imp, n_f) of the predicted features at q (without the
        corrections) when each impact's velocity is one stated standard uncertainty higher
        (zeros where none is stated). The master curves' Hertz scales are those of the
        measured V: u_el ~ V^0.8, theta ~ V^-0.2, a_el ~ V^1.2, v_final = Pi_rest·V, and
        Pi_tau_theta = tau/theta moves with theta."""
        if not np.any(self.sig_V):
            return np.zeros_like(self.meas)
        Y1 = 1.0 / (1.0 - self.nu ** 2)
        hi = {k: v.copy() for k, v in self.scales1.items()}
        for i, imp in enumerate(self.impacts):
            if self.sig_V[i] > 0:
                hs = hertz_scales(self.setup.R, self.setup.M, imp.V + self.sig_V[i], Y1)
                hi["u_el"][i], hi["theta"][i] = hs.u_el, hs.theta
                hi["a_el"][i], hi["V"][i] = hs.a_el, imp.V + self.sig_V[i]
        Q = np.atleast_2d(np.asarray(q, float))[:1]
        base = self._predict(Q, False, False)["pred"][0]
        saved = self.scales1
        try:
            self.scales1 = hi
            up = self._predict(Q, False, False)["pred"][0]
        finally:
            self.scales1 = saved
        return np.nan_to_num(up - base, nan=0.0)

    def whiten(self, d, sigma=None) -> np.ndarray:
        """Normalised residuals (m, n_imp, n_f) of the differences d = predicted - measured
        (m, n_imp, n_f): ``d / sigma`` for independent features; with onset components c the
        differences of one impact are whitened by its covariance C = diag(sigma² − c²) + c cᵀ
        (:func:`_whitening`), so that the sum of squares is dᵀ C⁻¹ d."""
        if sigma is None:
            sig, wh = self._sigma, self._white
        else:
            sig = np.asarray(sigma, float)
            wh = _whitening(sig, self.onset_c, self.v_comp)
        if wh is None:
            return d / sig[None]
        if len(wh) == 1:  # dense per-impact factors (onset and velocity components)
            return np.einsum("ijk,mik->mij", wh[0], d)
        sqrt_d, u, alpha = wh
        y = d / sqrt_d[None]
        proj = np.sum(y * u[None], axis=2)  # (m, n_imp)
        return y + (alpha[None] * proj)[:, :, None] * u[None]

    def whitening_matrices(self) -> list[np.ndarray]:
        """Per impact the matrix W (n_f, n_f) of :meth:`whiten` (residuals W·d, Wᵀ W = C⁻¹)."""
        out = []
        for i in range(self.meas.shape[0]):
            if self._white is None:
                out.append(np.diag(1.0 / self._sigma[i]))
                continue
            if len(self._white) == 1:
                out.append(self._white[0][i].copy())
                continue
            sqrt_d, u, alpha = self._white
            out.append((np.eye(u.shape[1]) + alpha[i] * np.outer(u[i], u[i]))
                       / sqrt_d[i][None, :])
        return out

    def set_sigma(self, q) -> None:
        """Fix the residual scale at q: measurement ⊕ library error ⊕ impact velocity ⊕
        model-error floor (the velocity part shared by the features of an impact)."""
        p = self.predict(q)
        e = np.nan_to_num(p["err"][0], nan=0.0)
        self.v_comp = self.velocity_component(q)
        self.sigma = np.sqrt(self.sig_meas ** 2 + e ** 2 + self.v_comp ** 2
                             + (self.model_error * self.meas) ** 2)

    def rows(self, Q, sigma=None, penalties: bool = True) -> np.ndarray:
        """Residual rows (m, n_res): features, priors and (optionally) range penalties."""
        p = self.predict(Q, full=False)
        m = p["pred"].shape[0]
        rf = self.whiten(p["pred"] - self.meas[None], sigma)
        rf = np.where(p["ok"][:, :, None], rf, _FAIL).reshape(m, -1)
        parts = [rf]
        Qa = np.atleast_2d(np.asarray(Q, float))
        for pr in self.priors:
            parts.append(pr.residual(self.spec, Qa, self.nu)[:, None])
        if penalties:
            parts.append(_PENALTY * p["excess"])
        return np.concatenate(parts, axis=1)

    def residual_names(self) -> list[str]:
        names = []
        for i in range(len(self.impacts)):
            tag = f"[{i + 1}]" if len(self.impacts) > 1 else ""
            names += [f"{f}{tag}" for f in self.features]
        return names + [p.name for p in self.priors]

    def fun(self, q):
        return self.rows(q)[0]

    def jac(self, q, penalties: bool = True):
        q = np.asarray(q, float)
        n = q.size
        h = 1e-6 * np.maximum(1.0, np.abs(q))
        Q = np.concatenate([q + np.diag(h), q - np.diag(h)])
        R = self.rows(Q, penalties=penalties)
        return ((R[:n] - R[n:]) / (2 * h[:, None])).T

    def chi2(self, q) -> float:
        r = self.rows(q, penalties=False)[0]
        return float(r @ r)

    # -- bounds ------------------------------------------------------------------------------
    def c_bounds(self):
        if self.spec.shape_key is None:
            return None
        s_lo, s_hi = self.ranges["shape"]
        c = self.spec.to_c(np.array([s_lo, s_hi]))
        return float(c[0]), float(c[1])


def _whitening(sigma: np.ndarray, c: np.ndarray, g: np.ndarray | None = None):
    """Whitening of the features of each impact whose covariance is C = diag(σ² − c²) + c cᵀ
    (σ the full std, c the shared onset components, both (n_imp, n_f)); None if c = 0.

    With D = diag(σ² − c²) and w = D^(-1/2) c, C = D^(1/2) (I + w wᵀ) D^(1/2), and
    W = (I + α û ûᵀ) D^(-1/2) with û = w/|w|, α = (1 + |w|²)^(-1/2) − 1 satisfies WᵀW = C⁻¹
    (the symmetric inverse root of I + w wᵀ; a rank-one update, cheaper than a Cholesky
    factor and vectorised over impacts and trial parameters). Returns (sqrt(D), û, α).
    D is kept above 1e-12 σ² (a feature whose whole uncertainty is the onset's).

    With velocity components g (``_Problem.velocity_component``, non-zero where the impact
    velocity's uncertainty is stated) C = diag(σ² − c² − g²) + c cᵀ + g gᵀ, rank two: then
    ``(W,)`` with W (n_imp, n_f, n_f) the inverse of C's Cholesky factor per impact
    (W C Wᵀ = I, so WᵀW = C⁻¹ too)."""
    if g is not None and np.any(g):
        sig2 = sigma ** 2
        d = np.maximum(sig2 - c * c - g * g, 1e-12 * sig2)
        C = (d[:, :, None] * np.eye(d.shape[1])[None] + c[:, :, None] * c[:, None, :]
             + g[:, :, None] * g[:, None, :])
        L = np.linalg.cholesky(C)
        return (np.linalg.inv(L),)
    if not np.any(c):
        return None
    sig2 = sigma ** 2
    d = np.maximum(sig2 - c * c, 1e-12 * sig2)
    sqrt_d = np.sqrt(d)
    w = c / sqrt_d
    s2 = np.sum(w * w, axis=1)
    norm = np.sqrt(s2)
    u = np.divide(w, norm[:, None], out=np.zeros_like(w), where=norm[:, None] > 0)
    alpha = 1.0 / np.sqrt(1.0 + s2) - 1.0
    return sqrt_d, u, alpha


def predict_features(model: str, parameters: dict, impacts, setup: RigSetup, *, library=None,
                     nu: float | None = None, features=DEFAULT_FEATURES) -> np.ndarray:
    """Features predicted by the master curves for a material (no corrections).

    Returns an array (n_impacts, n_features) in the order of ``features``; a model's fixed
    parameters are taken from ``parameters``.
    """
    spec = model_spec(model)
    spec = model_spec(spec, {f: parameters[f] for f in spec.fixed_names if f in parameters})
    imps = [impacts] if isinstance(impacts, ImpactData) else list(impacts)
    if nu is not None and nu != setup.nu:
        from dataclasses import replace

        setup = replace(setup, nu=nu)
    pb = _Problem(spec, imps, setup, default_curves(library), tuple(features), (), 0.0)
    return pb.predict(spec.q_from_params(parameters), with_corr=False)["pred"][0]


def _local_minima(chi2: np.ndarray) -> list[tuple[int, ...]]:
    from scipy.ndimage import minimum_filter

    a = np.where(np.isfinite(chi2), chi2, np.inf)
    mf = minimum_filter(a, size=3, mode="constant", cval=np.inf)
    idx = np.argwhere((a <= mf) & np.isfinite(a))
    order = np.argsort(a[tuple(idx.T)])
    return [tuple(int(k) for k in idx[o]) for o in order]


def _scan(pb: _Problem, settings: LibrarySettings) -> list[tuple[np.ndarray, float]]:
    """Local minima of the misfit on the scan grid: (q, scan chi2), best first."""
    spec = pb.spec
    lo, hi = pb.ranges["Pi_tau_theta"]
    step = 1.0 / int(settings.scan_per_decade)
    lp = np.arange(math.log10(lo), math.log10(hi) + 1e-9, step)
    if lp[-1] < math.log10(hi) - 1e-9:
        lp = np.append(lp, math.log10(hi))
    if spec.shape_key is not None:
        nodes = np.asarray(pb.curves.shape_nodes(spec.name, pb.layered, pb.base), float)
        if nodes.size > 25:
            keep = np.unique(np.round(np.linspace(0, nodes.size - 1, 25)).astype(int))
            nodes = nodes[keep]
        cs = np.asarray(spec.to_c(nodes), float)
        C, L = np.meshgrid(cs, lp, indexing="ij")
    else:
        C, L = None, lp[None, :]
    shape_grid = L.shape
    Lf = L.ravel()
    Cf = None if C is None else C.ravel()
    S = None if Cf is None else spec.from_c(Cf)
    nu = pb.nu
    names = {p.name: p for p in pb.priors}
    th1 = pb.scales1["theta"][0]

    def rows_at(E):
        q_cols = [np.log(E)]
        if Cf is not None:
            q_cols.append(Cf)
        q_cols.append(np.log(10.0 ** Lf * th1 * E ** -0.4))
        return np.column_stack(q_cols)

    if "E_ref" in names:
        E = np.full(Lf.size, names["E_ref"].value)
    elif "Y_eq" in names:
        Yeq = names["Y_eq"].value * (1.0 - nu * nu)
        # the model's E_eq(E_ref, shape) is linear in E_ref (registry ModelInfo.aux)
        E = Yeq / (np.asarray(model_info(spec.name).aux["Y_eq"](1.0, S), float)
                   * np.ones(Lf.size))
    elif "lambda_over_E0" in names:
        E = S / names["lambda_over_E0"].value
    else:
        feats = [j for j, f in enumerate(pb.features) if _MAP[f][2] == -0.4]
        if not feats:
            raise LabqcError("without an auxiliary modulus (Y, lambda/E0 or E_ref) the "
                             "identification needs u_max, t_u, t_a or t_contact among the "
                             "features to fix the modulus")
        E = np.ones(Lf.size)
        for _ in range(2 if pb.layered else 1):
            Qe = rows_at(E)
            fin = np.all(np.isfinite(Qe), axis=1)
            p = np.full((Lf.size, len(pb.impacts), len(feats)), np.nan)
            if fin.any():  # (m, n_i, k) at current E; rows without a modulus stay NaN
                p[fin] = pb.predict(Qe[fin], full=False)["pred"][:, :, feats]
            w = 1.0 / (np.maximum(pb.sigma[:, feats], settings.scan_floor *
                                  pb.meas[:, feats])) ** 2
            num = np.nansum(p * pb.meas[None, :, feats] * w[None], axis=(1, 2))
            den = np.nansum(p * p * w[None], axis=(1, 2))
            with np.errstate(divide="ignore", invalid="ignore"):
                f_ = num / den  # best factor on the -0.4 power features
                E = np.where(np.isfinite(f_) & (f_ > 0), E * f_ ** -2.5, np.nan)
    Q = rows_at(E)
    good = np.all(np.isfinite(Q), axis=1)
    sig_scan = np.maximum(pb.sigma, settings.scan_floor * pb.meas)
    chi2 = np.full(Lf.size, np.inf)
    if np.any(good):
        R = pb.rows(Q[good], sigma=sig_scan)
        chi2[good] = np.sum(R * R, axis=1)
    chi2 = chi2.reshape(shape_grid)
    starts = []
    for idx in _local_minima(chi2)[: int(settings.max_candidates)]:
        starts.append((Q.reshape(*shape_grid, -1)[idx], float(chi2[idx])))
    return starts


def _bounds(pb: _Problem, q0) -> tuple[np.ndarray, np.ndarray]:
    """Box bounds of a polish started at q0: E within 1e3, c in the table, tau free."""
    lo = [q0[0] - math.log(1e3)]
    hi = [q0[0] + math.log(1e3)]
    cb = pb.c_bounds()
    if cb is not None:
        lo.append(cb[0])
        hi.append(cb[1])
    lo.append(q0[-1] - 30.0)
    hi.append(q0[-1] + 30.0)
    return np.array(lo), np.array(hi)


def _polish(pb: _Problem, q0: np.ndarray, set_sigma: bool = True,
            max_iter: int = 50) -> np.ndarray:
    """Polish q0 by bounded least squares."""
    q0 = np.asarray(q0, float)
    lo, hi = _bounds(pb, q0)
    if set_sigma:
        pb.set_sigma(np.clip(q0, lo, hi))
    q, _, calls = levenberg_marquardt(pb.rows, q0, lo, hi, max_iter=max_iter,
                                      second_order=pb.second_order)
    pb.n_polish_calls += calls
    return q


def _polish_many(pb: _Problem, q0s, max_iter: int = 50) -> list[np.ndarray]:
    """Polish several starts together (one batch of look-ups per iteration), with the
    residual scale fixed at the first (best) start."""
    q0s = [np.asarray(q, float) for q in q0s]
    if not q0s:
        return []
    bounds = [_bounds(pb, q) for q in q0s]
    pb.set_sigma(np.clip(q0s[0], *bounds[0]))
    out, calls = levenberg_marquardt_many(pb.rows, q0s, [b[0] for b in bounds],
                                          [b[1] for b in bounds], max_iter=max_iter,
                                          second_order=pb.second_order)
    pb.n_polish_calls += calls
    return [q for q, _ in out]


def _same(pb: _Problem, a, b) -> bool:
    """Two solutions are the same candidate if they differ by less than their uncertainty
    (Fisher distance < 1: along an unidentifiable valley they merge)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if np.all(np.abs(a - b) <= 1e-5 * np.maximum(1.0, np.abs(b))):
        return True
    J = pb.jac(b, penalties=False)
    d = J @ (a - b)
    return bool(d @ d < 1.0)


def _range_state(pb: _Problem, q, slack: float) -> tuple[bool, str]:
    """(in_range, description of the limit reached)."""
    p = pb.predict(q)
    spec = pb.spec
    msgs = []
    lo, hi = pb.ranges["Pi_tau_theta"]
    for i, P in enumerate(p["Pi"][0]):
        tag = f" (impact {i + 1})" if len(pb.impacts) > 1 else ""
        if P <= lo * (1 + slack):
            msgs.append(f"Pi_tau_theta = {_fmt(P)} at or below the library's lower limit "
                        f"{_fmt(lo)}{tag}")
        elif P >= hi * (1 - slack):
            msgs.append(f"Pi_tau_theta = {_fmt(P)} at or above the library's upper limit "
                        f"{_fmt(hi)}{tag}")
    if pb.layered:
        c_hi = pb.ranges["chi"][1]
        for c in p["chi"][0]:
            if c >= c_hi * (1 - slack):
                msgs.append(f"chi = {_fmt(c)} beyond the library's limit {_fmt(c_hi)} "
                            "(specimen too thin for the finite-specimen table)")
    cb = pb.c_bounds()
    if cb is not None:
        c = float(q[1])
        width = cb[1] - cb[0]
        s_lo, s_hi = pb.ranges["shape"]
        if c <= cb[0] + slack * width:
            msgs.append(f"{spec.shape_key} at the library's lower limit {_fmt(s_lo)}")
        elif c >= cb[1] - slack * width:
            msgs.append(f"{spec.shape_key} at the library's upper limit {_fmt(s_hi)}")
    if not np.all(p["ok"][0]):
        st = ", ".join(sorted(set(str(s) for s in p["status"][0] if s != "ok")))
        msgs.append(f"no master-curve value there ({st})")
    return (not msgs), "; ".join(msgs)


def _worst(pb: _Problem, q) -> tuple[str, float, str]:
    """Name, normalised residual and description of the worst-fitting residual at q."""
    r = pb.rows(q, penalties=False)[0]
    names = pb.residual_names()
    k = int(np.argmax(np.abs(r)))
    nf = len(pb.features) * len(pb.impacts)
    if k < nf:
        i, j = divmod(k, len(pb.features))
        p = pb.predict(q)["pred"][0, i, j]
        desc = (f"{names[k]} predicted {_fmt(p)} vs measured {_fmt(pb.meas[i, j])} "
                f"({r[k]:+.1f} sigma)")
    else:
        pr = pb.priors[k - nf]
        g = float(pr.quantity(pb.spec, q, pb.nu)[0])
        desc = (f"{pr.name} = {_fmt(g)} vs the auxiliary {_fmt(pr.value)} ± {_fmt(pr.std)} "
                f"({r[k]:+.1f} sigma)")
    return names[k], float(r[k]), desc


def _corrections(pb: _Problem, q, tol: float) -> tuple[np.ndarray, list[str], dict]:
    """Feature corrections (n_imp, n_f) real conditions - master-curve conditions."""
    setup, spec = pb.setup, pb.spec
    corr = np.zeros_like(pb.meas)
    notes: list[str] = []
    info = {"applied": [], "specimen": "none"}
    mat = spec.material(spec.params_from_q(q), pb.nu)
    need_spec = pb.finite and not pb.layered
    # the exact sphere's effect on a finite specimen differs from the half-space's (on the
    # 100 mm block u_max +2.82 % vs +2.38 %, t_u +3.65 % vs +3.03 % at u_max/R 0.72: the
    # half-space correction left the MX modulus 1.2 % low, 2.3 sigma): with a layer table it
    # is computed on the specimen itself, paraboloid vs sphere (two FE runs at the
    # correction tolerance: library id 1.3-1.7x its time with the half-space pair)
    sphere_on_spec = pb.finite and pb.layered and setup.shape != "paraboloid"
    for i, imp in enumerate(pb.impacts):
        fric = imp.friction_force(setup)
        if fric <= 0 and setup.shape == "paraboloid" and not need_spec:
            continue

        def pair(ref_specimen, act_specimen, imp=imp, fric=fric):
            """(master-curve conditions, real conditions) simulated on these specimens."""
            return (simulate(mat, Impactor(R=setup.R, M=setup.M, V=imp.V), ref_specimen,
                             tol=tol),
                    simulate(mat, setup.impactor(imp.V, fric), act_specimen, tol=tol))

        ref = act = None
        if sphere_on_spec:
            try:
                ref, act = pair(setup.specimen(), setup.specimen())
                info["specimen"] = act.solver
            except SimulationError as exc:
                notes.append(f"impact {imp.label or i + 1}: the sphere correction on the "
                             f"specimen failed ({exc}); computed on a half-space instead")
        if ref is None:
            try:
                ref, act = pair(Specimen(), setup.specimen() if need_spec else Specimen())
            except SimulationError as exc:
                notes.append(f"impact {imp.label or i + 1}: correction simulation failed "
                             f"({exc}); features used uncorrected")
                continue
            if need_spec:
                info["specimen"] = act.solver
        for j, f in enumerate(pb.features):
            corr[i, j] = float(getattr(act, f)) - float(getattr(ref, f))
        info["applied"].append(i)
    what = []
    if any(imp.friction_force(setup) > 0 for imp in pb.impacts):
        what.append("rail friction")
    if setup.shape == "sphere":
        what.append("exact sphere (on the specimen by simulation)" if sphere_on_spec
                    else "exact sphere")
    if need_spec:
        what.append("finite specimen (by simulation: the library has no "
                    f"{setup.base} finite-specimen table for {spec.name})")
    info["what"] = what
    return corr, notes, info


def _pi_dicts(pb: _Problem, q) -> list[dict]:
    p0 = pb.predict(q, with_corr=False)
    out = []
    _, E, _, tau = pb._unpack(q)
    for i, imp in enumerate(pb.impacts):
        u_el = float(p0["u_el"][0, i])
        th = float(p0["theta"][0, i])
        a_el = float(p0["a_el"][0, i])
        d = {"Pi_u": imp.u_max / u_el, "Pi_rest": imp.v_final / imp.V,
             "Pi_theta_tu": th / imp.t_u, "t_u_theta": imp.t_u / th,
             "Pi_tau_theta": float(tau[0]) / th, "Pi_tau_tu": float(tau[0]) / imp.t_u,
             "Pi_a": imp.a_max / a_el if math.isfinite(imp.a_max) else None,
             "chi": float(p0["chi"][0, i]), "u_el": u_el, "theta": th, "a_el": a_el,
             "Y": float(E[0]) / (1 - pb.nu ** 2), "V": imp.V, "label": imp.label}
        d["predicted"] = {k: float(p0["resp"][k][0, i]) for k in
                          ("Pi_u", "Pi_rest", "Pi_a", "t_u_theta", "t_a_theta",
                           "t_contact_theta")}
        d["corrections"] = {f: float(pb.corr[i, j]) for j, f in enumerate(pb.features)}
        out.append(d)
    return out


def _covariance(pb: _Problem, q) -> tuple[np.ndarray, float]:
    J = pb.jac(q, penalties=False)
    F = J.T @ J
    d = np.sqrt(np.maximum(np.diag(F), 1e-300))
    Fn = F / np.outer(d, d)
    try:
        cond = float(np.linalg.cond(Fn))
    except np.linalg.LinAlgError:
        cond = math.inf
    if not math.isfinite(cond) or cond > 1e14:
        return np.full(F.shape, np.inf), cond
    cov = np.linalg.inv(Fn) / np.outer(d, d)
    return cov, cond


def _variance_part(cov, M):
    """diag(cov·M·cov): the part of each coordinate's variance carried by residual rows whose
    information is M = JᵀWJ (with cov = (JᵀJ)⁻¹ the parts of all rows sum to cov's diagonal)."""
    return np.einsum("ij,jk,ki->i", cov, M, cov)


def _budget_split(names, dparam_dq, parts: dict) -> tuple[dict, dict]:
    """``(variance_fraction, std)`` per parameter ``names[i]`` and term from each term's
    variance ``parts[term][i]`` in the coordinate q; std in the parameter's unit
    (``|dparam_dq[i]|`` × sqrt). Shared by the library's and the refinement's budgets."""
    frac, std = {}, {}
    for i, name in enumerate(names):
        tot = sum(float(v[i]) for v in parts.values())
        frac[name] = {k: (float(v[i]) / tot if tot > 0 else 0.0) for k, v in parts.items()}
        std[name] = {k: float(abs(dparam_dq[i]) * math.sqrt(max(float(v[i]), 0.0)))
                     for k, v in parts.items()}
    return frac, std


def _error_budget(pb: _Problem, q, cov) -> dict | None:
    """Each parameter's variance split into its sources: the features' measurement
    uncertainty, the library's interpolation error, the impact velocity's uncertainty, the
    model-error floor (the four parts of every feature's sigma, ``set_sigma``) and the
    auxiliary data. With cov = (JᵀJ)⁻¹
    the parts cov·Jᵀ·W_k·J·cov (W_k the part's share of each row's variance) sum to cov.
    With onset components the measurement part is diag(s² − c²) + c cᵀ and the parts are
    cov·Jᵀ(W C_k Wᵀ)J·cov with the whitening W of the rows (they still sum to cov)."""
    if not np.all(np.isfinite(cov)):
        return None
    J = pb.jac(q, penalties=False)
    nf = pb.meas.size
    e = np.nan_to_num(pb.predict(q)["err"][0], nan=0.0)
    sig2 = pb.sigma ** 2
    g = pb.v_comp
    shares = {"measurement": pb.sig_meas ** 2 / sig2, "library interpolation": e ** 2 / sig2,
              "impact velocity": g ** 2 / sig2,
              "model-error floor": (pb.model_error * pb.meas) ** 2 / sig2}
    Jf, Jp = J[:nf], J[nf:]
    if pb._white is None:
        var = {k: _variance_part(cov, (Jf * w.ravel()[:, None]).T @ Jf)
               for k, w in shares.items()}
    else:
        # whitened rows Jf = W·J_raw (Wᵀ W = C⁻¹ per impact): the part of C_k is
        # cov·Jfᵀ (W C_k Wᵀ) Jf·cov, and the C_k (measurement with its onset covariance
        # diag(s² − c²) + c cᵀ, library diag(e²), velocity g gᵀ, floor diag(f²)) sum to C
        c = pb.onset_c
        n_f = len(pb.features)
        C_parts = {"measurement": [np.diag(pb.sig_meas[i] ** 2 - c[i] ** 2)
                                   + np.outer(c[i], c[i]) for i in range(c.shape[0])],
                   "library interpolation": [np.diag(e[i] ** 2) for i in range(c.shape[0])],
                   "impact velocity": [np.outer(g[i], g[i]) for i in range(c.shape[0])],
                   "model-error floor": [np.diag((pb.model_error * pb.meas[i]) ** 2)
                                         for i in range(c.shape[0])]}
        Ws = pb.whitening_matrices()
        var = {}
        for k, Cs in C_parts.items():
            M = np.zeros((J.shape[1], J.shape[1]))
            for i, (W, Ck) in enumerate(zip(Ws, Cs, strict=True)):
                Ji = Jf[i * n_f:(i + 1) * n_f]
                M += Ji.T @ (W @ Ck @ W.T) @ Ji
            var[k] = _variance_part(cov, M)
    var["auxiliary data"] = _variance_part(cov, Jp.T @ Jp) if Jp.size else np.zeros(len(q))
    frac, std = _budget_split(pb.spec.param_names, np.diag(pb.spec.jacobian_params(q)), var)
    return {"terms": {"measurement": "the features' measurement uncertainty",
                      "library interpolation": "the master curves' interpolation error",
                      "impact velocity": ("the measured impact velocity's uncertainty (the "
                                          "predictions scale with V)"),
                      "model-error floor": "the relative model-error floor (settings)",
                      "auxiliary data": "the priors' stated uncertainties"},
            "variance_fraction": frac, "std": std}


def _param_stats(spec: ModelSpec, q, cov):
    params = spec.params_from_q(q)
    names = list(spec.param_names)  # the identified ones; fixed parameters are given exactly
    Jp = spec.jacobian_params(q)
    if np.all(np.isfinite(cov)):
        cov_p = Jp @ cov @ Jp.T
        std = np.sqrt(np.maximum(np.diag(cov_p), 0.0))
        sq = np.sqrt(np.maximum(np.diag(cov), 0.0))
        with np.errstate(invalid="ignore", divide="ignore"):
            corr = cov / np.outer(sq, sq)
    else:
        std = np.full(len(names), np.inf)
        sq = np.full(len(names), np.inf)
        corr = np.full((len(names), len(names)), np.nan)
    conf = {k: float(s) for k, s in zip(names, std, strict=True)}
    intervals = {}
    for k, name in enumerate(names):
        if not math.isfinite(sq[k]):
            intervals[name] = (0.0 if name != spec.modulus_key else 0.0, math.inf)
            continue
        lo_q, hi_q = q.copy(), q.copy()
        lo_q[k] -= 1.96 * sq[k]
        hi_q[k] += 1.96 * sq[k]
        if spec.shape_key is not None and k == 1:
            cb = spec.shape_c_bounds()
            lo_q[1], hi_q[1] = max(lo_q[1], cb[0]), min(hi_q[1], cb[1])
        a = spec.params_from_q(lo_q)[name]
        b = spec.params_from_q(hi_q)[name]
        intervals[name] = (float(min(a, b)), float(max(a, b)))
    for name, v in spec.fixed:
        conf[name] = 0.0
        intervals[name] = (v, v)
    return params, conf, intervals, corr


def _check_prior(pb: _Problem, q, k: int, settings: LibrarySettings) -> dict:
    """Compare prior k with the fit of the impacts (and other priors) without it."""
    pr = pb.priors[k]
    out = pr.summary()
    out["fitted"] = float(pr.quantity(pb.spec, q, pb.nu)[0])
    n_res = len(pb.features) * len(pb.impacts) + len(pb.priors) - 1
    if n_res < pb.spec.n_params:
        out["check"] = "not checkable: the impacts alone do not determine it"
        return out
    sub = _Problem(pb.spec, pb.impacts, pb.setup, pb.curves, pb.features,
                   pb.priors[:k] + pb.priors[k + 1:], pb.model_error)
    sub.corr = pb.corr
    sub.v_comp = pb.v_comp
    sub.sigma = pb.sigma
    sub.second_order = pb.second_order
    sub._memo = pb._memo  # predictions do not depend on the priors
    try:  # a few steps from the full solution suffice for this diagnostic
        qs = _polish(sub, q, set_sigma=False, max_iter=2)
    except (ValueError, LabqcError):
        out["check"] = "not checkable: the fit without it failed"
        return out
    cov, _ = _covariance(sub, qs)
    g = float(pr.quantity(pb.spec, qs, pb.nu)[0])
    # gradient of the prior's quantity (log or linear) in q
    h = 1e-6 * np.maximum(1.0, np.abs(qs))
    Qp = np.concatenate([qs + np.diag(h), qs - np.diag(h)])
    gv = pr.quantity(pb.spec, Qp, pb.nu)
    if pr.log_scale:
        gv = np.log(gv)
        s_prior = pr.std / pr.value
        diff = math.log(g) - math.log(pr.value)
    else:
        s_prior = pr.std
        diff = g - pr.value
    n = qs.size
    grad = (gv[:n] - gv[n:]) / (2 * h)
    var_g = float(grad @ cov @ grad) if np.all(np.isfinite(cov)) else math.inf
    out["impacts_alone"] = g
    if not math.isfinite(var_g) or math.sqrt(var_g) > (1.0 if pr.log_scale else 0.5):
        out["check"] = "not checkable: the impacts alone determine it only poorly"
        return out
    pull = diff / math.sqrt(var_g + s_prior ** 2)
    out["impacts_alone_std"] = math.sqrt(var_g) * (g if pr.log_scale else 1.0)
    out["pull"] = pull
    if abs(pull) > settings.contradiction_sigma:
        out["check"] = "contradicts"
    elif abs(pull) > settings.tension_sigma:
        out["check"] = "in tension"
    else:
        out["check"] = "consistent"
    return out


def identify_library(impacts, model: str, setup: RigSetup | None = None, *, priors=(),
                     library=None, settings: LibrarySettings | None = None,
                     fixed=None) -> Identification:
    """Identify a creep law from impact features with the master curves.

    Parameters
    ----------
    impacts : ImpactData or sequence of ImpactData
        Measured impacts (same specimen; different velocities are fitted jointly).
    model : str or ModelSpec
        A model with master curves (MX, SLS, PL, SRKV, LOG, ...; the registry's), or its
        :func:`~labqc.identify.models.model_spec` with the fixed parameters' values.
    setup : RigSetup, optional
        Impactor and specimen (default: the reference rig on a half-space).
    priors : sequence of Prior
        Auxiliary data: ``Y_eq`` (relaxation plateau, SRKV/SLS), ``lambda_over_E0`` (creep
        test, LOG), ``beta`` (PL), ``tau``, ``E_ref`` (which apply to which model: the
        registry's ``ModelInfo.aux``).
    library : path, MasterCurveLibrary, "simulate" or None
        The curve source (default: the bundled library; direct simulation if it is missing).
    settings : LibrarySettings, optional
    fixed : dict, optional
        Values of the model's fixed parameters, which impacts do not determine (e.g.
        ``{"q": 0.5}`` for FZ); required for such a model, refused for the others.

    Returns
    -------
    Identification

    Raises
    ------
    LabqcError
        Bad input, features that no material of the library reproduces (nothing is
        extrapolated), or auxiliary data that contradict the impacts.
    """
    t_start = time.perf_counter()
    settings = settings or LibrarySettings()
    setup = setup or RigSetup()
    spec = model_spec(model, fixed).require_fixed()
    imps = [impacts] if isinstance(impacts, ImpactData) else list(impacts)
    if not imps or not all(isinstance(i, ImpactData) for i in imps):
        raise LabqcError("impacts must be one or more ImpactData")
    priors = check_priors(spec, priors)
    curves = default_curves(library)
    warnings: list[str] = []
    if curves.name == "simulation":
        warnings.append("no master-curve library file: the curves were evaluated by direct "
                        "simulation (slow); build the library with `labqc library build "
                        "--out FILE` and pass it with --library FILE")
    feats = settings.features
    n_res = len(feats) * len(imps) + len(priors)
    if n_res < spec.n_params:
        raise LabqcError(f"{spec.name} has {spec.n_params} parameters but only {n_res} "
                         f"measurements ({len(feats)} features × {len(imps)} impact(s) + "
                         f"{len(priors)} auxiliary); add features, impacts or auxiliary data")
    pb = _Problem(spec, imps, setup, curves, feats, priors, settings.model_error)
    pb.second_order = settings.polish_order == 2
    deep = max(imp.u_max / setup.R for imp in imps if math.isfinite(imp.u_max)) if any(
        math.isfinite(imp.u_max) for imp in imps) else 0.0
    if setup.shape == "paraboloid" and deep > 0.2:
        warnings.append(f"u_max/R = {deep:.2g} > 0.2: the paraboloid (Hertz) master curves "
                        "depart from the hemispherical impactor (tau about 5 % low at "
                        "u_max/R = 0.22, 19 % at 0.3); identify with the sphere profile (rig "
                        "file: profile = \"sphere\"; command line: --profile sphere), which "
                        "corrects for the exact sphere by simulation")
    if pb.finite and not pb.layered:
        warnings.append(f"the library has no {setup.base} finite-specimen table for "
                        f"{spec.name}: the half-space curves are corrected for the "
                        f"{setup.thickness:g} m specimen by simulation")
    starts = _scan(pb, settings)
    t_scan = time.perf_counter()
    if not starts:
        raise LabqcError(_nothing_message(pb, "no point of the master curves comes near the "
                                              "measured features"))
    # starts far worse than the best one on the (smoothed) scan are not polished
    screen = starts[0][1] + max(settings.scan_screen, settings.scan_screen_factor * starts[0][1])
    polish_starts = [q0 for q0, c2 in starts if c2 <= screen]
    scan_rejected = [(q0, c2) for q0, c2 in starts if c2 > screen]
    corr_info: dict = {"applied": [], "what": []}
    t_corr = 0.0
    # the corrections (rail friction, exact sphere, finite specimen by simulation) change
    # slowly with the material: computed at the best scan point (an uncorrected polish can
    # run to a bound of a weakly determined parameter and stay there), then checked at the
    # selected solution below, and the polish repeated if they changed
    q_at = None
    n_corr = 0  # evaluations of the corrections (each: two simulations per impact)
    if settings.corrections:
        n_corr += 1
        t_c = time.perf_counter()
        corr, notes, corr_info = _corrections(pb, polish_starts[0], settings.correction_tol)
        t_corr += time.perf_counter() - t_c
        warnings += notes
        pb.corr = corr
        corr_info["rounds"] = 1
        q_at = polish_starts[0]
    sols: list[np.ndarray] = []
    try:
        polished = _polish_many(pb, polish_starts)
    except (ValueError, LabqcError):  # one start at a time; a failing one is dropped
        polished = []
        for q0 in polish_starts:
            try:
                polished.append(_polish(pb, q0))
            except (ValueError, LabqcError):
                continue
    for q in polished:
        if not any(_same(pb, q, s_) for s_ in sols):
            sols.append(q)
    if settings.corrections and sols and np.any(pb.corr != 0):
        for _round in range(1, 3):
            chis = [pb.chi2(q) for q in sols]
            best = int(np.argmin(chis))
            if q_at is not None:
                # a correction varies with the material about as the feature itself: if it
                # times the parameters' move (in log) is below 5 % of the feature
                # uncertainty, recomputing it would not change the result
                move = float(np.max(np.abs(sols[best] - q_at)))
                if float(np.max(np.abs(pb.corr) / pb.sigma)) * move <= 0.05:
                    break
            n_corr += 1
            t_c = time.perf_counter()
            corr, notes, info = _corrections(pb, sols[best], settings.correction_tol)
            t_corr += time.perf_counter() - t_c
            if np.max(np.abs(corr - pb.corr) / pb.sigma) <= 0.05:
                break
            corr_info = info
            corr_info["rounds"] = _round + 1
            q_at = sols[best]
            pb.corr = corr
            window = chis[best] + 10.0 * max(settings.keep_delta_chi2, 1.0)
            near = [k for k in range(len(sols)) if chis[k] <= window]
            again = dict(zip(near, _polish_many(pb, [sols[k] for k in near]), strict=True))
            new: list[np.ndarray] = []
            for k, q in enumerate(sols):
                q = again.get(k, q)
                if not any(_same(pb, q, s_) for s_ in new):
                    new.append(q)
            sols = new
    corr_info["time_s"] = t_corr
    corr_info["evaluations"] = n_corr
    t_polish = time.perf_counter()
    cands = []
    for q in sols:
        ok, why = _range_state(pb, q, settings.range_slack)
        cands.append({"q": q, "chi2": pb.chi2(q), "in_range": ok, "range": why, "scan": None})
    for q0, c2 in scan_rejected:
        ok, why = _range_state(pb, q0, settings.range_slack)
        cands.append({"q": q0, "chi2": pb.chi2(q0), "in_range": ok, "range": why, "scan": c2})
    inr = [c for c in cands if c["in_range"] and c["scan"] is None]
    if not inr:
        best = min(cands, key=lambda c: c["chi2"]) if cands else None
        detail = ""
        head = "no material inside the library's range reproduces the measured features"
        if best is not None:
            name, z, worst = _worst(pb, best["q"])
            detail = (f"; the best candidate ({_params_text(spec, best['q'])}) reaches the edge "
                      f"of the library: {best['range']}, and {worst}")
            if name in [p.name for p in priors] and abs(z) > settings.contradiction_sigma:
                head = (f"contradictory auxiliary data: no {spec.name} material inside the "
                        f"library's range reconciles the auxiliary {name} with the impacts")
        raise LabqcError(_nothing_message(pb, head + detail))
    sel = min(inr, key=lambda c: c["chi2"])
    candidates: list[Candidate] = []
    for c in sorted(cands, key=lambda c: c["chi2"]):
        q = c["q"]
        params = spec.params_from_q(q)
        pdict = _pi_dicts(pb, q)[0]
        pi = {k: pdict[k] for k in ("Pi_tau_theta", "Pi_u", "Pi_rest", "t_u_theta", "chi")}
        r = pb.rows(q, penalties=False)[0]
        resid = {n: float(v) for n, v in zip(pb.residual_names(), r, strict=True)}
        if c is sel:
            status, reason = "selected", f"least misfit (chi2 = {c['chi2']:.3g})"
        elif c["scan"] is not None:
            status = "rejected"
            reason = (f"scan misfit {c['scan']:.3g} vs {starts[0][1]:.3g} of the best scan "
                      f"point (not polished): {_worst(pb, q)[2]}")
        elif not c["in_range"]:
            status, reason = "rejected", f"outside the library range: {c['range']}"
        elif c["chi2"] - sel["chi2"] <= settings.keep_delta_chi2:
            status = "kept"
            reason = (f"explains the data about as well (chi2 = {c['chi2']:.3g} vs "
                      f"{sel['chi2']:.3g}): the impacts do not tell the two apart")
        else:
            status = "rejected"
            reason = f"chi2 = {c['chi2']:.3g} vs {sel['chi2']:.3g}: {_worst(pb, q)[2]}"
        candidates.append(Candidate(parameters=params, q=tuple(float(v) for v in q),
                                    chi2=float(c["chi2"]), status=status, reason=reason, pi=pi,
                                    residuals=resid, in_range=c["in_range"]))
    candidates += _restitution_roots(pb, sel, settings)
    if any(c.status == "kept" for c in candidates):
        warnings.append("ambiguous: more than one candidate explains the data within "
                        f"delta chi2 = {settings.keep_delta_chi2:g}; add an impact at another "
                        "velocity or auxiliary data")
    q = sel["q"]
    pb.set_sigma(q)
    cov, cond = _covariance(pb, q)
    budget = _error_budget(pb, q, cov)
    params, conf, intervals, corr = _param_stats(spec, q, cov)
    if not np.all(np.isfinite(cov)):
        warnings.append("the parameters are not identifiable from these data (singular "
                        "Fisher matrix); add features, impacts or auxiliary data")
    elif cond > 1e8:
        warnings.append(f"poorly identifiable: condition number {cond:.2g} of the normalised "
                        "Fisher matrix")
    prior_out = []
    for k in range(len(priors)):
        chk = _check_prior(pb, q, k, settings)
        prior_out.append(chk)
        if chk.get("check") == "in tension":
            warnings.append(f"the auxiliary {priors[k].name} is in tension with the impacts "
                            f"({chk['pull']:+.1f} sigma): the impacts alone give "
                            f"{_fmt(chk['impacts_alone'])} ± {_fmt(chk['impacts_alone_std'])}")
        if chk.get("check") == "contradicts":
            pr = priors[k]
            raise LabqcError(
                f"contradictory auxiliary data: {pr.name} = {_fmt(pr.value)} ± {_fmt(pr.std)} "
                f"{pr.unit} ({pr.source or 'given'}) disagrees with the impacts, which alone "
                f"give {_fmt(chk['impacts_alone'])} ± {_fmt(chk['impacts_alone_std'])} "
                f"{pr.unit} for the {spec.name} model ({chk['pull']:+.1f} sigma); check the "
                "auxiliary test (units, geometry, plateau) or the model")
    chi2 = float(sel["chi2"])
    dof = n_res - spec.n_params
    if dof > 0:
        from scipy.stats import chi2 as chi2_dist

        pval = float(chi2_dist.sf(chi2, dof))
        if pval < 1e-4:
            warnings.append(f"the {spec.name} model does not reproduce all features within "
                            f"their uncertainties (chi2 = {chi2:.3g} for {dof} dof; worst: "
                            f"{_worst(pb, q)[2]}); check the verification")
    else:
        pval = None
    t_end = time.perf_counter()
    pis = _pi_dicts(pb, q)
    prov = {
        "software": "labqc", "version": __version__, "method": "library",
        "curves": curves.describe(), "settings": asdict(settings),
        "setup": setup.as_dict(), "layer_table": pb.layered,
        "corrections": corr_info,
        "timing_s": {"scan": t_scan - t_start, "polish": t_polish - t_scan,
                     "total": t_end - t_start},
        "curve_points_evaluated": pb.n_eval, "curve_calls_polish": pb.n_polish_calls,
        "starts": {"scan_minima": len(starts), "polished": len(polish_starts),
                   "screened_out": len(scan_rejected)},
        "p_value": pval,
        "error_budget": budget,
        "residuals": {n: float(v) for n, v in zip(pb.residual_names(),
                                                   pb.rows(q, penalties=False)[0],
                                                   strict=True)},
    }
    return Identification(
        model=spec.name, parameters=params, nu=setup.nu, confidence=conf, intervals=intervals,
        correlation=corr, condition_number=cond, chi2=chi2, dof=dof, pi=pis[0],
        pi_impacts=pis, candidates=candidates, priors=prior_out, method="library",
        features=feats, q=tuple(float(v) for v in q), cov_q=cov, warnings=tuple(warnings),
        provenance=prov)


def _restitution_roots(pb: _Problem, sel: dict, settings: LibrarySettings) -> list[Candidate]:
    """The thesis' step (§4.5.2, step 5): at the selected shape and modulus, every other
    Pi_tau_theta where the master curve gives the measured restitution of the first impact;
    each is judged by the remaining features (step 6: the penetration)."""
    spec = pb.spec
    if "v_final" not in pb.features:
        return []
    q = np.asarray(sel["q"], float)
    j = pb.features.index("v_final")
    imp = pb.impacts[0]
    target = (imp.v_final - pb.corr[0, j]) / imp.V
    lo, hi = pb.ranges["Pi_tau_theta"]
    lp = np.linspace(math.log10(lo), math.log10(hi), int(12 * math.log10(hi / lo)) + 1)
    th1 = pb.scales1["theta"][0] * math.exp(q[0]) ** -0.4
    Q = np.repeat(q[None], lp.size, axis=0)
    Q[:, -1] = np.log(10.0 ** lp * th1)
    p = pb.predict(Q, with_corr=False)
    g = p["resp"]["Pi_rest"][:, 0] - target
    ok = p["ok"][:, 0]
    P_sel = math.exp(q[-1]) / th1
    out = []
    for i in range(lp.size - 1):
        if not (ok[i] and ok[i + 1]) or g[i] * g[i + 1] > 0 or g[i] == g[i + 1]:
            continue
        z = lp[i] - g[i] * (lp[i + 1] - lp[i]) / (g[i + 1] - g[i])
        P = 10.0 ** z
        if abs(math.log10(P / P_sel)) < 0.05:  # the selected solution itself
            continue
        qr = q.copy()
        qr[-1] = math.log(P * th1)
        c2 = pb.chi2(qr)
        ok_r, why = _range_state(pb, qr, settings.range_slack)
        if not ok_r:
            status, reason = "rejected", f"outside the library range: {why}"
        elif c2 - sel["chi2"] <= settings.keep_delta_chi2:
            status, reason = "kept", (f"the other Pi_tau_theta root of Pi_rest (thesis §4.5.2 "
                                      f"step 5) explains the data as well (chi2 = {c2:.3g})")
        else:
            status = "rejected"
            reason = (f"the other Pi_tau_theta root ({_fmt(P)}) of Pi_rest at the selected "
                      f"{spec.shape_key or 'modulus'} (thesis §4.5.2 step 5); "
                      f"{_worst(pb, qr)[2]}")
        pd = _pi_dicts(pb, qr)[0]
        r = pb.rows(qr, penalties=False)[0]
        out.append(Candidate(
            parameters=spec.params_from_q(qr), q=tuple(float(v) for v in qr), chi2=c2,
            status=status, reason=reason,
            pi={k: pd[k] for k in ("Pi_tau_theta", "Pi_u", "Pi_rest", "t_u_theta", "chi")},
            residuals={n: float(v) for n, v in zip(pb.residual_names(), r, strict=True)},
            in_range=ok_r))
    return out


def _params_text(spec: ModelSpec, q) -> str:
    return ", ".join(f"{k} = {_fmt(v)}" for k, v in spec.params_from_q(q).items())


def _nothing_message(pb: _Problem, head: str) -> str:
    imp = pb.impacts[0]
    e = imp.v_final / imp.V
    hint = ""
    if e > 0.9:
        hint = (f" The impact is nearly elastic (Pi_rest = {e:.3f}): at this time scale the "
                "viscous parameters are not identifiable; test at another velocity or use a "
                "model whose curves reach it.")
    elif e < 0.05:
        hint = f" The rebound is very weak (Pi_rest = {e:.3f})."
    rng = ", ".join(f"{k} in [{_fmt(a)}, {_fmt(b)}]" for k, (a, b) in pb.ranges.items())
    return (f"{pb.spec.name}: {head} (u_max = {_fmt(imp.u_max)} m, t_u = {_fmt(imp.t_u)} s, "
            f"Pi_rest = {e:.4g}; library {rng}).{hint}")

