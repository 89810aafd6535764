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

from dataclasses import replace

from labqc.errors import LabqcError
from labqc.identify.conditions import ImpactData, RigSetup, condition_warnings
from labqc.identify.library_id import LibrarySettings, identify_library
from labqc.identify.models import model_spec
from labqc.identify.priors import Prior
from labqc.identify.refinement import RefineSettings, refine
from labqc.identify.result import Identification
from labqc.identify.verification import VerificationThresholds, verify

__all__ = ["identify", "impact_from_trace", "aux_priors", "DEFAULT_REL_STD_AUX"]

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
    from labqc.signal import analyse_impact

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
             verify_tol: float = 1e-3) -> Identification:
    """Library identification, optional refinement and verification of measured impacts.

    Parameters
    ----------
    impacts : ImpactData or sequence of ImpactData
        (see :func:`impact_from_trace`); refinement and the trace-based verification
        metric need the traces attached.
    model : str
    setup : RigSetup
    priors : sequence of Prior
        (see :func:`aux_priors`).
    library : path, MasterCurveLibrary, "simulate" or None
    refine_traces : bool
        Run the full-trace refinement after the library identification.
    verification : bool
        Re-simulate and compare (``Identification.verification``).
    thresholds : VerificationThresholds
    """
    setup = setup or RigSetup()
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
        result = refine(imps, model, lid, setup, priors=priors, settings=refine_settings)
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
    for imp in imps:
        for w in condition_warnings(setup, getattr(imp.trace, "meta", None)):
            if w not in notes:
                notes.append(w)
    return replace(result, provenance=prov, warnings=tuple(notes) + tuple(result.warnings))

