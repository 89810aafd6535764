"""Which parameter combinations the data determine: the identifiability report.

From the covariance of an identification (the inverse Fisher matrix in the identification
coordinates ``q``) in the logarithms of the parameters, ``C = D·cov_q·Dᵀ`` with
``D = ∂ln p/∂q``, the eigen-directions of ``C`` are the combinations the data constrain
independently: an eigenvector ``v`` with standard deviation ``σ`` says that the monomial
``Π p_i^{v_i}`` is known to a relative ``σ`` (to first order). Directions are classified by
that relative standard uncertainty (a shape fraction kept in the ``-ln(1 - s)`` coordinate,
SRKV's γ and SLS's α, enters as ``1 - s``, the quantity the data know relatively):

* ``determined``: σ ≤ 10 %;
* ``weakly determined``: 10 % < σ ≤ 100 %;
* ``not determined``: σ > 100 % (the 95 % interval spans more than a factor 7).

A parameter alone is classified the same way by its marginal σ. For the directions that are
not determined, the report names the auxiliary data (from the model registry's ``aux``
declarations, plus ``tau`` and ``E_ref``) whose logarithm has a component along them: those
are the tests that would determine them. Example: LOG with t ≫ τ determines λ/E0 and
1/E0 + (λ/E0)·ln(1/τ); in logarithms the undetermined direction is (1, 1, −1/λ) in
(ln E0, ln λ, ln τ): E0 and λ together at fixed λ/E0, which a creep test's λ/E0 cannot
fix but a modulus (E_ref) can.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from labqc.identify.models import model_spec
from labqc.materials.registry import model_info

__all__ = ["identifiability", "DETERMINED", "NOT_DETERMINED", "AUX_WORDS"]

#: Relative standard uncertainty below which a combination counts as determined.
DETERMINED = 0.10
#: Relative standard uncertainty above which a combination counts as not determined.
NOT_DETERMINED = 1.0

#: How each auxiliary quantity is obtained, for the advice.
AUX_WORDS = {
    "Y_eq": "Y from an indentation-relaxation plateau (--Y or --relaxation)",
    "lambda_over_E0": "λ/E0 from a creep test (--lambda-over-E0 or --creep)",
    "beta": "β from the slope of a creep test (--creep)",
    "tau": "τ from a creep test",
    "E_ref": "the modulus E_ref from an independent test (e.g. wave speed)",
}

_SYMBOLS = {"tau": "τ"}


def _status(sigma: float) -> str:
    if not math.isfinite(sigma) or sigma > NOT_DETERMINED:
        return "not determined"
    return "determined" if sigma <= DETERMINED else "weakly determined"


def _label(name: str, model: str) -> str:
    """The printed quantity: the parameter's symbol, ``(1−γ)`` for a shape kept in the
    ``log1m`` coordinate (a fraction near 1 is known by its complement)."""
    info = model_info(model)
    try:
        lab = info.param(name).label
    except Exception:  # noqa: BLE001 - a name without a declaration prints as it is
        return _SYMBOLS.get(name, name)
    if name == info.shape and info.shape_coordinate == "log1m":
        return f"(1−{lab})"
    return lab


def _monomial(exponents: dict[str, float], model: str) -> str:
    """``{"E0": -1, "lam": 1}`` -> ``"λ/E0"``; exponents rounded to 2 decimals."""
    num, den = [], []
    for name, e in exponents.items():
        lab = _label(name, model)
        a = abs(e)
        term = lab if math.isclose(a, 1.0, abs_tol=5e-3) else f"{lab}^{a:.2g}"
        (num if e > 0 else den).append(term)
    top = "·".join(num) if num else "1"
    if not den:
        return top
    bottom = "·".join(den)
    return f"{top}/{bottom}" if len(den) == 1 else f"{top}/({bottom})"


def _log_jacobian(spec, q) -> tuple[np.ndarray, list[str], list[bool]]:
    """D = d ln p / d q (diagonal) and which parameters are in logs (a shape at 0 is not)."""
    q = np.asarray(q, float)
    names = list(spec.param_names)
    params = spec.params_from_q(q)
    d, logs = [], []
    for k, name in enumerate(names):
        if name == spec.modulus_key or name == "tau":
            d.append(1.0)
            logs.append(True)
            continue
        s = float(params[name])
        ds = float(spec.dshape_dc(q[k]))
        if spec.coordinate == "log1m" and s < 1:  # a fraction near 1: 1 - s is what is known
            d.append(-ds / (1.0 - s))
            logs.append(True)
        elif s > 0:
            d.append(ds / s)
            logs.append(True)
        else:  # a shape at its lower bound 0: absolute, not relative
            d.append(ds)
            logs.append(False)
    return np.diag(d), names, logs


def _aux_gradient(aux: str, spec, params: dict, names: list[str], model: str, nu: float
                  ) -> np.ndarray | None:
    """d ln(aux quantity) / d ln p at ``params`` (numerically), or None if it does not apply."""
    E_key, s_key = spec.modulus_key, spec.shape_key
    if aux == "tau":
        return np.array([1.0 if n == "tau" else 0.0 for n in names])
    if aux == "E_ref":
        return np.array([1.0 if n == E_key else 0.0 for n in names])
    fn = model_info(model).aux.get(aux)
    if fn is None or s_key is None:
        return None

    def value(p):
        v = float(fn(p[E_key], p[s_key]))
        return v / (1.0 - nu * nu) if aux == "Y_eq" else v

    base = value(params)
    if not (math.isfinite(base) and base > 0):
        return None
    g = []
    for n in names:
        p = dict(params)
        h = 1e-6
        p[n] = params[n] * math.exp(h)
        g.append((math.log(value(p)) - math.log(base)) / h)
    return np.array(g)


def identifiability(res) -> dict[str, Any]:
    """The identifiability report of an :class:`~labqc.identify.result.Identification`.

    Returns
    -------
    dict
        ``combinations``: list of ``{"expression", "exponents", "rel_std", "status"}``, best
        determined first; ``parameters``: name -> ``{"rel_std", "status"}`` (marginal);
        ``determined`` / ``not_determined``: the expressions; ``advice``: what would determine
        the rest (the combinations not determined or only weakly determined); ``text``: all
        of it in one sentence. Empty lists when the covariance is not available.
    """
    model = res.model
    fixed = {k: v for k, v in res.parameters.items() if k in model_info(model).fixed}
    spec = model_spec(model, fixed=fixed or None)
    cov = np.asarray(res.cov_q, float)
    D, names, logs = _log_jacobian(spec, res.q)
    out: dict[str, Any] = {"combinations": [], "parameters": {}, "determined": [],
                           "not_determined": [], "advice": [], "text": ""}
    if cov.shape != (len(names), len(names)):
        out["text"] = "identifiability not available (no covariance)"
        return out
    bad = ~np.isfinite(np.diag(cov))
    C = D @ np.where(np.isfinite(cov), cov, 0.0) @ D.T
    C = 0.5 * (C + C.T)
    for k, n in enumerate(names):
        sig = math.inf if bad[k] else math.sqrt(max(C[k, k], 0.0))
        out["parameters"][n] = {"rel_std": sig, "status": _status(sig), "log": logs[k]}
    w, V = np.linalg.eigh(C)
    for j in np.argsort(w):
        sig = math.sqrt(max(float(w[j]), 0.0))
        v = V[:, j]
        if np.any(bad & (np.abs(v) > 1e-3)):
            sig = math.inf
        v = v / v[np.argmax(np.abs(v))]  # the largest exponent is +1
        ex = {n: float(round(e, 2)) for n, e in zip(names, v, strict=True) if abs(e) >= 0.02}
        expr = _monomial(ex, model)
        out["combinations"].append({"expression": expr, "exponents": ex, "rel_std": sig,
                                    "status": _status(sig)})
    # directions of an infinite-variance parameter: that parameter alone is undetermined
    for k, n in enumerate(names):
        if bad[k]:
            out["combinations"].append({"expression": _label(n, model), "exponents": {n: 1.0},
                                        "rel_std": math.inf, "status": "not determined"})
    out["determined"] = [c["expression"] for c in out["combinations"]
                         if c["status"] == "determined"]
    undetermined = [c for c in out["combinations"] if c["status"] == "not determined"]
    out["not_determined"] = [c["expression"] for c in undetermined]
    # advice for every combination the data leave open (not determined, or only weakly: a
    # QC band on a parameter may still be wider than what the data resolve)
    open_ = [c for c in out["combinations"] if c["status"] != "determined"]
    if open_:
        params = spec.params_from_q(res.q)
        given = {p.get("name") for p in (res.priors or [])}
        helps = []
        for aux in (*model_info(model).aux, "tau", "E_ref"):
            if aux in given:
                continue
            g = _aux_gradient(aux, spec, params, names, model, res.nu)
            if g is None or not np.any(g):
                continue
            gn = g / np.linalg.norm(g)
            for c in open_:
                e = np.array([c["exponents"].get(n, 0.0) for n in names])
                if np.linalg.norm(e) and abs(gn @ e) / np.linalg.norm(e) > 0.3:
                    helps.append(AUX_WORDS.get(aux, aux))
                    break
        helps.append("impacts at other velocities (another part of the creep curve)")
        out["advice"] = list(dict.fromkeys(helps))
    alone = [n for n, p in out["parameters"].items() if p["status"] == "not determined"]
    parts = []
    if out["determined"]:
        parts.append("determined: " + ", ".join(
            f"{c['expression']} (±{100 * c['rel_std']:.2g} %)" for c in out["combinations"]
            if c["status"] == "determined"))
    if undetermined:
        parts.append("not determined: " + ", ".join(out["not_determined"])
                     + (f" ({', '.join(_label(n, model) for n in alone)} alone not "
                        "determined)" if alone else "")
                     + " -- add " + " or ".join(out["advice"]))
    elif alone:
        parts.append(f"not determined alone: {', '.join(_label(n, model) for n in alone)}")
    out["text"] = "; ".join(parts) if parts else "every parameter determined"
    return out
