"""``labqc demo``: the simulated rig fires a small lot, QC analyses it and writes the report.

Everything runs through the real paths: the simulated rig (``sim://``, ``drivers.sim``) speaks
the laser sensor's and the launcher's serial protocols, :func:`labqc.acquisition.acquire`
records each shot into an HDF5 trace file, and :func:`labqc.qc.run_qc` analyses the lot,
identifies every specimen (SRKV, library + verification by re-simulation), checks the
Sylomer-like example spec and writes the PDF report, the JSON and CSV results and the lot
register. The demo writes its own rig calibration and spec files into the output folder (they
are the package's copies of ``calibration/rig-reference.toml`` and
``calibration/specs/sylomer-sr110d.toml``), so it works from an installed package anywhere.

Demo foam: three specimens of a Sylomer-like SRKV foam (E_inf = 165 kPa, gamma ≈ 0.97,
tau ≈ 0.76 s, with specimen-to-specimen scatter of gamma and tau) on 100 mm blocks, three
impacts each at 0.280-0.290 m/s. ``defect=True`` makes specimen S2 a less damped foam
(gamma = 0.95) that the spec rejects.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

from labqc.errors import LabqcError
from labqc.rig import reference_rig_path
from labqc.acquisition import acquire
from labqc.calibration import load_rig
from labqc.qc.files import atomic_write_text
from labqc.qc.run import run_qc

__all__ = ["run_demo", "DemoResult", "DEMO_SPEC_TOML", "DEMO_RIG_TOML", "DEMO_FOAMS",
           "DEMO_LOT_ID"]

DEMO_LOT_ID = "DEMO-001"

#: SRKV parameters of the demo specimens (E_inf [Pa], gamma, tau [s]). E_inf is the lot's
#: relaxation-test modulus (the spec's Y prior); gamma and tau scatter between specimens.
DEMO_FOAMS = {
    "S1": {"E_inf": 165e3, "gamma": 0.970, "tau": 0.76},
    "S2": {"E_inf": 165e3, "gamma": 0.968, "tau": 0.70},
    "S3": {"E_inf": 165e3, "gamma": 0.972, "tau": 0.82},
}
#: The out-of-spec specimen of ``defect=True`` (less damped: restitution and gamma too high).
DEFECT = ("S2", {"E_inf": 165e3, "gamma": 0.95, "tau": 0.70})
#: Impact velocities of the three shots of a specimen [m/s] (launcher scatter).
DEMO_VELOCITIES = (0.280, 0.285, 0.290)

def _demo_rig_toml() -> str:
    """The reference rig file's text with the demo's 300 mm x 300 mm blocks (radius 0.15 m)."""
    text = reference_rig_path().read_text(encoding="utf-8")
    head = ("# Written by labqc demo: the reference rig file (calibration/rig-reference.toml)\n"
            "# with the demo's 300 mm x 300 mm x 100 mm Sylomer blocks.\n")
    body, n = re.subn(r"(?m)^radius_m = [^\n]*(\n(?:[ \t]+#[^\n]*\n)*)",
                      "radius_m = 0.15             # the demo's 300 mm x 300 mm blocks\n", text)
    if n != 1:  # pragma: no cover - the shipped file always has one
        raise LabqcError("the reference rig file has no specimen radius_m line")
    return head + body


def _packaged(name: str) -> str:
    return (Path(__file__).resolve().parent.parent / "data" / name).read_text(encoding="utf-8")


#: The reference rig (``calibration/rig-reference.toml``) with the spec's 300 mm blocks.
DEMO_RIG_TOML = _demo_rig_toml()

#: The example product spec (the packaged copy of ``calibration/specs/sylomer-sr110d.toml``).
DEMO_SPEC_TOML = _packaged("spec-sylomer-sr110d.toml")


@dataclass(frozen=True)
class DemoResult:
    """What :func:`run_demo` made.

    Attributes
    ----------
    folder, rig, spec, lot : Path
        Output folder, rig calibration file, spec file, lot folder (trace files).
    traces : tuple of Path
    qc : labqc.qc.LotResult
    acquisition_s, qc_s : float
        Wall times [s] of the acquisitions and of the QC.
    """

    folder: Path
    rig: Path
    spec: Path
    lot: Path
    traces: tuple[Path, ...]
    qc: object
    acquisition_s: float
    qc_s: float

    def summary(self) -> dict:
        """JSON-able: the files made and the QC summary (``labqc demo --json``)."""
        return {"folder": str(self.folder), "rig": str(self.rig), "spec": str(self.spec),
                "lot": str(self.lot), "traces": [str(p) for p in self.traces],
                "acquisition_s": self.acquisition_s, "qc_s": self.qc_s,
                "verdict": self.qc.verdict, "outputs": dict(self.qc.outputs),
                "qc": self.qc.summary()}


def run_demo(out: str | Path = "labqc-demo", *, specimens: int = 3, impacts: int = 3,
             defect: bool = False, workers: int | None = None,
             progress: Callable[[str], None] | None = None) -> DemoResult:
    """Fire a simulated lot through the acquisition path, run QC, write the report.

    Parameters
    ----------
    out : path
        Output folder (created; an existing demo lot in it is replaced).
    specimens, impacts : int
        Lot size, 1..3 each (the spec asks for 3 x 3: fewer gives an incomplete verdict).
    defect : bool
        Make specimen S2 out of spec.
    workers : int, optional
        QC worker processes (default: all CPUs).
    progress : callable, optional
        Called with one line of text per step.

    Returns
    -------
    DemoResult
    """

    for name, v in (("specimens", specimens), ("impacts", impacts)):
        if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 3:
            raise LabqcError(f"demo {name} must be 1, 2 or 3, got {v!r}")
    say = progress or (lambda _line: None)
    folder = Path(out)
    lot_dir = folder / f"lot-{DEMO_LOT_ID}"
    lot_dir.mkdir(parents=True, exist_ok=True)
    for old in lot_dir.glob("*.h5"):  # a previous demo lot: start afresh
        old.unlink()
    rig_path = atomic_write_text(folder / "rig-reference.toml", DEMO_RIG_TOML)
    spec_path = atomic_write_text(folder / "sylomer-sr110d.toml", DEMO_SPEC_TOML)
    rig = load_rig(rig_path)
    foams = dict(DEMO_FOAMS)
    if defect:
        foams[DEFECT[0]] = DEFECT[1]
    t0 = time.perf_counter()
    traces = []
    thickness = rig.specimen.thickness
    for k, (sid, params) in enumerate(list(foams.items())[:specimens]):
        for j, V in enumerate(DEMO_VELOCITIES[:impacts]):
            q = "&".join([f"calib={quote(str(rig_path.resolve()))}", "realtime=0",
                          f"seed={100 + 10 * k + j}", f"v={V}", f"thickness={thickness}",
                          "foam=SRKV"] + [f"{p}={x!r}" for p, x in params.items()])
            path = lot_dir / f"{sid}_{j + 1}.h5"
            say(f"shot {sid}_{j + 1}: V = {V} m/s on specimen {sid} (sim://laser)")
            acquire(f"sim://laser?{q}", rig, path, specimen_id=sid, lot_id=DEMO_LOT_ID,
                    operator="labqc demo", figure=False)
            traces.append(path)
    t_acq = time.perf_counter() - t0
    say(f"QC of {len(traces)} traces against {spec_path.name}")
    t1 = time.perf_counter()
    res = run_qc(lot_dir, spec_path, out=folder / "report.pdf",
                 register=folder / "register-SR110D.jsonl", workers=workers)
    return DemoResult(folder=folder, rig=rig_path, spec=spec_path, lot=lot_dir,
                      traces=tuple(traces), qc=res, acquisition_s=t_acq,
                      qc_s=time.perf_counter() - t1)
