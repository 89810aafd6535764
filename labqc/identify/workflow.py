"""The whole identification: traces -> features -> library -> (refinement) -> verification.

``identify(impacts, model, setup, ...)`` is what ``labqc identify`` runs:

1. every trace is analysed (:func:`labqc.signal.analyse_impact`); a trace that cannot be
   analysed stops the identification with the trace's name and the analysis' reason;
2. auxiliary data (relaxation -> Y, creep -> lam/E0 or beta, or values given directly)
   become priors;
3. library identification (:func:`labqc.identify.identify_library`);
4. optionally the full-trace refinement (:func:`labqc.identify.refine`);
5. verification by re-simulation under the recorded conditions (:func:`labqc.identify.verify`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from labqc.errors import LabqcError
from labqc.identify.conditions import ImpactData, RigSetup, condition_warnings
from labqc.identify.creep import identify_creep
from labqc.identify.library_id import LibrarySettings, identify_library
from labqc.identify.models import model_spec
from labqc.identify.priors import Prior
from labqc.identify.records import read_creep, read_relaxation
from labqc.identify.refinement import RefineSettings, refine
from labqc.identify.relaxation import identify_relaxation
from labqc.identify.result import Identification
from labqc.identify.verification import VerificationThresholds, verify
from labqc.io import read_trace
from labqc.materials.registry import model_info
from labqc.rig import load_rig, stored_rig
from labqc.signal import AnalysisSettings, RigParams, analyse_impact

__all__ = ["identify", "identify_traces", "impact_from_trace", "aux_priors",
           "priors_from_spec", "TracesIdentification", "DEFAULT_REL_STD_AUX"]

#: Relative standard uncertainty assumed for auxiliary values given without one.
DEFAULT_REL_STD_AUX = {"Y_eq": 0.02, "lambda_over_E0": 0.03, "beta": None, "tau": 0.1,
                       "E_ref": 0.05}


def impact_from_trace(trace, rig=None, *, settings=None, label: str = "", **options
                      ) -> ImpactData:
    """Analyse one trace and wrap it as :class:`ImpactData` (trace and analysis attached).

    ``rig`` is a :class:`labqc.calibration.RigCalibration` or
    :class:`labqc.signal.RigParams`; ``options`` go to :func:`labqc.signal.analyse_impact`
    (e.g. ``M``, ``R``, ``surface_position``). A trace that cannot be analysed raises a
    :class:`LabqcError` naming it.
    """
    name = label or str((getattr(trace, "meta", {}) or {}).get("source", "trace"))
    try:
        kin = analyse_impact(trace, rig, settings, **options)
    except LabqcError as exc:
        raise LabqcError(f"{name}: the trace analysis failed, nothing identified: {exc}") from None
    return ImpactData.from_kinematics(kin, trace, label=name)


def aux_priors(model: str, *, Y=None, Y_std=None, lambda_over_E0=None,
               lambda_over_E0_std=None, beta=None, beta_std=None, tau=None, tau_std=None,
               E_ref=None, E_ref_std=None, relaxation=None, creep=None) -> list[Prior]:
    """Priors from directly given values and from auxiliary-test results.

    Values given without an uncertainty get :data:`DEFAULT_REL_STD_AUX` (beta: 0.05
    absolute). Giving the same quantity twice (e.g. ``Y`` and a relaxation result) is
    refused.
    """
    spec = model_spec(model)
    out: list[Prior] = []

    def add(name, value, std, source):
        if value is None:
            return
        if any(p.name == name for p in out):
            raise LabqcError(f"{name} is given twice (directly and by an auxiliary test); "
                             "give it once")
        if std is None:
            rel = DEFAULT_REL_STD_AUX[name]
            std = 0.05 if rel is None else rel * abs(float(value))
        out.append(Prior(name, float(value), float(std), source=source))

    if relaxation is not None:
        p = relaxation.prior()
        add(p.name, p.value, p.std, p.source)
    if creep is not None:
        for p in creep.priors(spec.name):
            add(p.name, p.value, p.std, p.source)
    add("Y_eq", Y, Y_std, "given (Y)")
    add("lambda_over_E0", lambda_over_E0, lambda_over_E0_std, "given (lambda/E0)")
    add("beta", beta, beta_std, "given (beta)")
    add("tau", tau, tau_std, "given (tau)")
    add("E_ref", E_ref, E_ref_std, "given (E_ref)")
    return out


def identify(impacts, model: str, setup: RigSetup | None = None, *, priors=(),
             library=None, refine_traces: bool = False, verification: bool = True,
             thresholds: VerificationThresholds | None = None,
             library_settings: LibrarySettings | None = None,
             refine_settings: RefineSettings | None = None,
             verify_tol: float = 1e-3, fixed=None) -> Identification:
    """Library identification, optional refinement and verification of measured impacts.

    Parameters
    ----------
    impacts : ImpactData or sequence of ImpactData
        (see :func:`impact_from_trace`); refinement and the trace-based verification
        metric need the traces attached.
    model : str or ModelSpec
    setup : RigSetup
    priors : sequence of Prior
        (see :func:`aux_priors`).
    library : path, MasterCurveLibrary, "simulate" or None
    refine_traces : bool
        Run the full-trace refinement after the library identification.
    verification : bool
        Re-simulate and compare (``Identification.verification``).
    thresholds : VerificationThresholds
    fixed : dict, optional
        Values of the model's fixed parameters (not identified: e.g. ``{"q": 0.5}`` for FZ);
        required for such a model, refused for the others.
    """
    setup = setup or RigSetup()
    model = model_spec(model, fixed)
    imps = [impacts] if isinstance(impacts, ImpactData) else list(impacts)
    if not imps:
        raise LabqcError("no impact to identify from")
    lid = identify_library(imps, model, setup, priors=priors, library=library,
                           settings=library_settings)
    result = lid
    if refine_traces:
        missing = [i.label or str(k + 1) for k, i in enumerate(imps)
                   if i.trace is None or i.kinematics is None]
        if missing:
            raise LabqcError(f"refinement needs the traces; impact(s) {', '.join(missing)} "
                             "carry features only")
        result = accept_refinement(lid, refine(imps, model, lid, setup, priors=priors,
                                                settings=refine_settings))
    if verification:
        result = result.with_verification(verify(result.material, imps, setup,
                                                 thresholds=thresholds, tol=verify_tol))
    # provenance of the inputs: which traces (and their file hashes) and auxiliary data
    inputs = []
    for imp in imps:
        meta = getattr(imp.trace, "meta", None) or {}
        inputs.append({"label": imp.label, "source": meta.get("source"),
                       "sha256": meta.get("sha256")})
    prov = dict(result.provenance)
    prov["inputs"] = {"impacts": inputs, "priors": [p.summary() for p in priors]}
    prov["setup"] = setup.as_dict()
    notes = []
    for k, imp in enumerate(imps):
        kin = imp.kinematics
        if kin is not None and not getattr(kin, "complete", True):
            notes.append(f"{imp.label or f'impact {k + 1}'}: the recording is incomplete "
                         f"({kin.end_reason or 'no end reason stored'}): its features may "
                         f"be those of a cut impact")
    for imp in imps:
        for w in condition_warnings(setup, getattr(imp.trace, "meta", None)):
            if w not in notes:
                notes.append(w)
    return replace(result, provenance=prov, warnings=tuple(notes) + tuple(result.warnings))



#: A refinement whose simulated trajectory misses the trace by more than this (chi²/dof)
#: is not reported: held-out round trips (benchmarks/uncertainty_coverage.py --refine) gave
#: chi²/dof <= 1.34 for every refinement within 4 sigma of the truth, and 2.3-1600 for the five
#: that were 4-240 sigma off (100 mm block, 5 kHz, no surface reference: a wrong minimum of
#: the onset, surface and material together).
REFINE_CHI2_LIMIT = 1.8


def accept_refinement(lib: Identification, ref: Identification) -> Identification:
    """The refinement, unless it does not fit the trace: then the library identification,
    with a warning that says why (a check that can fail: its uncertainty would be wrong)."""
    s2 = float((ref.refinement or {}).get("chi2_red", 1.0))
    if s2 <= REFINE_CHI2_LIMIT:
        return ref
    msg = (f"full-trace refinement rejected: its simulation misses the trace (chi2/dof = "
           f"{s2:.3g} > {REFINE_CHI2_LIMIT:g}; a wrong minimum of onset, surface and material, "
           f"or a forward-model error); the library identification is reported")
    prov = {**lib.provenance, "refinement_rejected": {
        "chi2_red": s2, "limit": REFINE_CHI2_LIMIT, "parameters": dict(ref.parameters),
        "status": (ref.refinement or {}).get("status")}}
    return replace(lib, warnings=tuple(lib.warnings) + (msg,), provenance=prov)


def priors_from_spec(model: str, aux: dict[str, float] | None) -> list[Prior]:
    """Priors from auxiliary data as product specs and lot files write them (``Y_Pa``,
    ``Y_rel_std``, ``lambda_over_E0_per_Pa``, ``lambda_over_E0_rel_std``, ``beta``,
    ``beta_std``); relative uncertainties are turned into absolute ones."""
    aux = dict(aux or {})

    def std(value_key, std_key, relative):
        if value_key not in aux or std_key not in aux:
            return None
        return aux[std_key] * aux[value_key] if relative else aux[std_key]

    return aux_priors(model, Y=aux.get("Y_Pa"), Y_std=std("Y_Pa", "Y_rel_std", True),
                      lambda_over_E0=aux.get("lambda_over_E0_per_Pa"),
                      lambda_over_E0_std=std("lambda_over_E0_per_Pa", "lambda_over_E0_rel_std",
                                             True),
                      beta=aux.get("beta"), beta_std=std("beta", "beta_std", False))


@dataclass(frozen=True, eq=False)
class TracesIdentification:
    """What :func:`identify_traces` made: the identification and everything it assumed.

    Attributes
    ----------
    identification : Identification
    setup : RigSetup
        The assumed test (rig file, stored rig or defaults, with the options applied).
    rig : labqc.rig.Rig or None
        The rig description used (None: options and defaults only).
    rig_source : str or None
    impacts : tuple of ImpactData
    relaxation, creep : auxiliary-test results or None
    traces : tuple of str
    """

    identification: Any
    setup: RigSetup
    rig: Any
    rig_source: str | None
    impacts: tuple[ImpactData, ...]
    relaxation: Any = None
    creep: Any = None
    traces: tuple[str, ...] = field(default_factory=tuple)

    def summary(self) -> dict[str, Any]:
        """The identification's JSON summary with the traces, setup and auxiliary tests."""
        out = self.identification.summary()
        out["traces"] = list(self.traces)
        out["setup"] = self.setup.as_dict()
        if self.relaxation is not None:
            out["relaxation"] = self.relaxation.summary()
        if self.creep is not None:
            out["creep"] = self.creep.summary()
        return out


def identify_traces(traces, model: str, *, rig=None, overrides: dict[str, Any] | None = None,
                    aux: dict[str, Any] | None = None, relaxation=None, creep=None,
                    surface_position: float | None = None, fit_onset: bool = False,
                    features=("u_max", "t_u", "v_final"), library=None,
                    refine_traces: bool = False, verification: bool = True,
                    thresholds: dict[str, float] | None = None,
                    fixed: dict[str, float] | None = None) -> TracesIdentification:
    """The whole ``labqc identify``: trace files -> rig -> analysis -> priors -> identify.

    Parameters
    ----------
    traces : sequence of path or Trace
        Impacts on one specimen (fitted jointly).
    model : str
        A master-curve model (``labqc.materials.registry.master_curve_models()``).
    rig : path or labqc.rig.Rig, optional
        The rig description; default: the rig file stored in the first ``.h5`` trace.
    overrides : dict, optional
        :class:`RigSetup` fields that win over the rig (``R``, ``M``, ``thickness``,
        ``radius``, ``nu``, ``base``, ``shape``, ``friction_force``; None values ignored; an
        infinite thickness without a radius makes a half-space).
    aux : dict, optional
        Auxiliary values for :func:`aux_priors` (``Y``, ``Y_std``, ``lambda_over_E0``,
        ``lambda_over_E0_std``, ``beta``, ``beta_std``, ``tau``, ``tau_std``, ``E_ref``,
        ``E_ref_std``).
    relaxation : (path, depth or None), optional
        Indentation-relaxation record (Y from its plateau) and the held depth [m].
    creep : (path, height or None, stress or None), optional
        Creep record (lam/E0 or beta).
    surface_position : float, optional
        Contact-onset reference [m] overriding the rig's.
    fit_onset : bool
        Ignore the rig's surface position and fit the onset.
    features : sequence of str
    library, refine_traces, verification
        As :func:`identify`.
    thresholds : dict, optional
        Verification thresholds (``VerificationThresholds.from_dict``).
    fixed : dict, optional
        Values of the model's fixed parameters (e.g. ``{"q": 0.5}`` for FZ), as
        :func:`identify`.
    """
    paths = [t for t in traces]
    if not paths:
        raise LabqcError("no trace to identify from")
    trs = [read_trace(Path(t)) if isinstance(t, str | Path) else t for t in paths]
    names = [str(t) if isinstance(t, str | Path) else str(t.meta.get("source", "trace"))
             for t in paths]
    if rig is not None and not hasattr(rig, "impactor"):
        rig_obj, rig_source = load_rig(rig), str(rig)
    elif rig is not None:
        rig_obj, rig_source = rig, rig.source or "rig"
    else:
        rig_obj, rig_source = stored_rig(trs[0].meta, (trs[0].meta or {}).get("source", "trace"))
    over = dict(overrides or {})
    if rig_obj is not None:
        setup = RigSetup.from_rig(rig_obj, **over)
    else:
        setup = RigSetup(**{k: v for k, v in over.items() if v is not None}, source="options")
    params = RigParams.from_calibration(rig_obj, source=rig_source) if rig_obj else RigParams()
    if fit_onset:
        params = replace(params, surface_position=None)
    asettings = AnalysisSettings(surface_position=surface_position)
    impacts = tuple(impact_from_trace(tr, params, settings=asettings, label=name, M=setup.M,
                                      R=setup.R) for tr, name in zip(trs, names, strict=True))
    rel = None
    if relaxation is not None:
        path, depth = relaxation
        rel = identify_relaxation(read_relaxation(path, depth=depth), setup.R,
                                  geometry=setup.shape, thickness=setup.thickness,
                                  radius=setup.radius, base=setup.base, nu=setup.nu)
    cr = None
    if creep is not None:
        path, height, stress = creep
        cr = identify_creep(read_creep(path, height=height, stress=stress))
    priors = aux_priors(model, **{k: v for k, v in (aux or {}).items() if v is not None},
                        relaxation=rel, creep=cr)
    th = VerificationThresholds.from_dict(dict(thresholds)) if thresholds else None
    res = identify(list(impacts), model, setup, priors=priors, library=library,
                   refine_traces=refine_traces, verification=verification, thresholds=th,
                   library_settings=LibrarySettings(features=tuple(features)), fixed=fixed)
    return TracesIdentification(identification=res, setup=setup, rig=rig_obj,
                                rig_source=rig_source, impacts=impacts, relaxation=rel,
                                creep=cr, traces=tuple(names))


def _fmt_param(name: str, value: float, std: float, interval, unit: str) -> str:
    lo, hi = interval
    pm = f" ± {std:.2g}" if math.isfinite(std) else " (not identifiable)"
    iv = f"   95 %: {lo:.4g} .. {hi:.4g}" if math.isfinite(hi) else ""
    return f"{name:<11} {value:.5g}{pm} {unit}".rstrip() + iv


def report_lines(res) -> list[str]:
    """The text ``labqc identify`` prints for an :class:`Identification` (one line each)."""
    units = model_info(res.model).units
    n = len(res.provenance.get("inputs", {}).get("impacts", ())) or 1
    out = [f"model       {res.model} ({res.method}; {n} impact{'s' if n > 1 else ''}, "
           f"features {', '.join(res.features)}; nu = {res.nu:g})"]
    for k, v in res.parameters.items():
        u = units.get(k, "")
        out.append(_fmt_param(k, v, res.confidence[k], res.intervals[k], "" if u == "1" else u))
    p = res.pi
    out.append(f"{'groups':<11} Pi_u {p['Pi_u']:.4g}  Pi_rest {p['Pi_rest']:.4g}  "
               f"Pi_tau_theta {p['Pi_tau_theta']:.4g}  Pi_theta_tu {p['Pi_theta_tu']:.4g}  "
               f"chi {p['chi']:.3g}  (u_el {1e3 * p['u_el']:.4g} mm, theta "
               f"{1e3 * p['theta']:.4g} ms)")
    for pr in res.priors:
        chk = pr.get("check", f"pull {pr.get('pull', float('nan')):+.2f}")
        out.append(f"{'auxiliary':<11} {pr['name']} = {pr['value']:.4g} ± {pr['std']:.2g} "
                   f"{pr['unit']} ({pr['source']}): fitted {pr['fitted']:.4g}; {chk}")
    for c in res.candidates:
        txt = ", ".join(f"{k} {v:.4g}" for k, v in c.parameters.items())
        out.append(f"{'candidate':<11} {c.status}: {txt} -- {c.reason}")
    out.append(f"{'identif.':<11} condition number {res.condition_number:.3g}, chi2 "
               f"{res.chi2:.3g} ({res.dof} dof)")
    out.append(f"{'identif.':<11} {res.identifiability['text']}")
    budget = res.error_budget
    if budget and budget.get("variance_fraction"):
        fr = budget["variance_fraction"]
        terms = list(next(iter(fr.values())))
        parts = []
        for term in terms:
            name = max(fr, key=lambda k: fr[k][term])
            parts.append(f"{term} {100 * fr[name][term]:.0f} % ({name})")
        out.append(f"{'budget':<11} largest share of a parameter's variance: "
                   + ", ".join(parts))
    v = res.verification
    if v is not None:
        parts = [f"{m} {100 * getattr(v, m):+.2f} %" for m in
                 ("nrmse_u", "err_u_max", "err_t_u", "err_v_final", "err_a_max")
                 if getattr(v, m) is not None]
        out.append(f"{'verified':<11} {'PASSED' if v.passed else 'FAILED'}: " + ", ".join(parts)
                   + (f" (failed: {', '.join(v.failed)})" if v.failed else ""))
    out.extend(f"warning: {note}" for note in res.warnings)
    return out
