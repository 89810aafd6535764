"""Synthetic lots for tests and benchmarks: solver impacts sampled like the rig, as trace files.

Fast (no serial-protocol emulation): each impact is simulated by :func:`labqc.solvers.simulate`,
embedded in free runs with rail friction and sampled at 1.2 kHz with noise and 16-bit
quantisation (:func:`labqc.signal.synthetic.synthetic_trace`), then written as a labqc ``.h5``
trace carrying the rig calibration and the specimen/lot IDs, like an acquired file. The
demo (:mod:`labqc.qc.demo`) uses the real acquisition path instead.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

from labqc.io import write_trace
from labqc.materials import material
from labqc.rig import parse_rig, reference_rig
from labqc.signal import STANDARD_GRAVITY
from labqc.signal.synthetic import ContactHistory, synthetic_trace
from labqc.solvers import Specimen, simulate

__all__ = ["write_synthetic_lot", "simulate_features"]


def simulate_features(model: str, params: dict[str, float], V: float, *,
                      R: float | None = None, M: float | None = None,
                      friction: float | None = None, thickness: float = math.inf,
                      shape: str | None = None, tol: float = 1e-4) -> dict[str, float]:
    """Solver values of one impact: u_max, t_u, a_max, v_final, restitution, peak_g,
    energy_return (SI; energy_return in %, peak_g in g).

    R, M, friction and the impactor profile ``shape`` default to the reference rig's."""
    imp = reference_rig().impactor.at(V)
    imp = replace(imp, **{k: v for k, v in (("R", R), ("M", M), ("friction", friction),
                                            ("shape", shape)) if v is not None})
    spec = Specimen() if math.isinf(thickness) else Specimen(thickness=thickness)
    r = simulate(material(model, **params), imp, spec, tol=tol)
    e = r.v_final / V
    return {"u_max": r.u_max, "t_u": r.t_u, "a_max": r.a_max, "v_final": r.v_final,
            "restitution": e, "peak_g": r.a_max / STANDARD_GRAVITY, "energy_return": 100 * e * e,
            "t_contact": r.t_contact}


def write_synthetic_lot(folder: str | Path, specimens: dict[str, dict[str, float]],
                        velocities=(0.280, 0.285, 0.290), *, model: str = "SRKV",
                        rig_toml: str | None = None, lot_id: str = "SYN-1",
                        operator: str = "synthetic", thickness: float = math.inf,
                        noise: float = 2e-6, seed: int = 0, tol: float = 1e-4,
                        ext: str = ".h5") -> list[Path]:
    """Write one trace file per (specimen, velocity): ``<specimen>_<k>.h5`` (or ``.csv``).

    Parameters
    ----------
    folder : path
        The lot folder (created).
    specimens : dict
        Specimen ID -> material parameters of ``model``.
    velocities : sequence of float
        Impact velocities [m/s] of each specimen's impacts.
    rig_toml : str, optional
        Rig calibration text stored in the files (default: the demo's reference rig); its M,
        R, friction, impactor profile and surface position are used.
    thickness : float
        Specimen thickness [m] of the simulation (``inf``: half-space). The files' ground
        truth (``/simulation``) records the simulated impactor and specimen.
    ext : {".h5", ".csv"}
        CSV files carry no calibration (analyse them with ``rig=``).

    Returns
    -------
    list of Path
    """
    from labqc.qc.demo import DEMO_RIG_TOML

    text = rig_toml or DEMO_RIG_TOML
    rig = parse_rig(text, source="synthetic rig")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    spec = Specimen() if math.isinf(thickness) else Specimen(thickness=thickness)
    out = []
    for k, (sid, params) in enumerate(specimens.items()):
        mat = material(model, **params)
        for j, V in enumerate(velocities):
            r = simulate(mat, rig.impactor.at(V), spec, tol=tol)
            tr, truth = synthetic_trace(ContactHistory.from_result(r), V,
                                        rig.friction_force / rig.M, noise=noise,
                                        surface=rig.sensor.surface_position or 0.03,
                                        measuring_range=rig.sensor.measuring_range,
                                        seed=seed + 100 * k + j)
            meta: dict[str, Any] = dict(tr.meta)
            if ext == ".h5":
                meta.update(specimen_id=sid, lot_id=lot_id, operator=operator,
                            calibration={"rig_toml": text, "sha256": rig.sha256,
                                         "source": "synthetic rig"},
                            simulation={"foam": model, "foam_params": dict(params), **{
                                kk: float(vv) for kk, vv in truth.items()},
                                "material": {"model": model, **params},
                                "impactor": r.impactor.as_dict(),
                                "specimen": {"thickness": spec.thickness,
                                             "radius": spec.radius, "base": spec.base,
                                             "nu": float(params.get("nu", 0.0))}})
            tr = type(tr).from_arrays(tr.t, tr.x, tr.valid, meta=meta)
            path = folder / f"{sid}_{j + 1}{ext}"
            write_trace(tr, path)
            out.append(path)
    return out
