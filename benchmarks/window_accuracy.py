"""Peak deceleration a_max: the automatic smoothing window against fixed windows.

36 held-out synthetic rig traces per sampling rate (six foams of four creep laws x two impact
velocities x three noise/phase seeds; hemispherical impactor on a half-space, 2 um white
position noise, 16-bit quantisation of a 50 mm range, rail friction, random sampling phase;
surface reference given) are analysed with the automatic window and with fixed windows of
the same duration at every rate. The table gives the relative a_max error (median and max
over the traces) of the automatic window and of every fixed window, at 1.2, 5 and 50 kHz.
The truth is the impact solver's a_max at tol 1e-6.

Usage: ``python benchmarks/window_accuracy.py [--quick] [--rates 1200,5000,50000]``; writes
``benchmarks/results/window_accuracy.md``.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from labqc.materials import material
from labqc.signal import RigParams, analyse_impact
from labqc.signal.synthetic import ContactHistory, synthetic_trace
from labqc.solvers import Impactor, Specimen, simulate

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine  # noqa: E402

M, R, FRICTION, SURFACE = 6.28, 0.025, 0.42, 0.03
#: The held-out foams (none of them is the analysis' tuning case).
FOAMS = {
    "SRKV slow": ("SRKV", dict(E_inf=165e3, gamma=0.97, tau=0.76)),
    "SRKV fast": ("SRKV", dict(E_inf=120e3, gamma=0.6, tau=0.03)),
    "LOG": ("LOG", dict(E0=45e6, lam=25, tau=1.6e-3)),
    "SLS": ("SLS", dict(E0=3e5, alpha=0.6, tau=0.02)),
    "PL": ("PL", dict(E0=3e5, beta=0.3, tau=0.2)),
    "Maxwell": ("MX", dict(E=4e5, tau=0.5)),
}
VELOCITIES = (0.25, 0.45)
#: Foams also simulated on the reference rig's block (100 mm thick, 0.2 m radius, bonded; FE).
BLOCK_FOAMS = ("SRKV slow", "LOG")
BLOCK = dict(thickness=0.1, radius=0.2, base="bonded", nu=0.0)
#: Fixed windows [ms] (odd sample counts nearest to these durations at each rate).
FIXED_MS = (2.0, 3.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 17.0, 20.0, 25.0)
RESULTS = Path(__file__).resolve().parent / "results"


def contacts() -> list[tuple[str, float, ContactHistory]]:
    out = []
    for name, (model, params) in FOAMS.items():
        for V in VELOCITIES:
            r = simulate(material(model, **params),
                         Impactor(R=R, M=M, V=V, friction=FRICTION, shape="sphere"), tol=1e-6)
            out.append((name, V, ContactHistory.from_result(r)))
    for name in BLOCK_FOAMS:
        model, params = FOAMS[name]
        for V in VELOCITIES:
            r = simulate(material(model, **params),
                         Impactor(R=R, M=M, V=V, friction=FRICTION, shape="sphere"),
                         Specimen(**BLOCK), tol=1e-4)
            out.append((f"{name} block", V, ContactHistory.from_result(r)))
    return out


def odd(n: float) -> int:
    k = max(int(round(n)), 5)
    return k if k % 2 else k + 1


def study(fs: float, cases, seeds) -> dict:
    rig = RigParams(M=M, R=R, friction_force=FRICTION, surface_position=SURFACE,
                    profile="sphere")
    err: dict[str, list[float]] = {"auto": []}
    signed = []
    failed: list[str] = []
    chosen = []
    for name, V, ch in cases:
        for seed in seeds:
            tr, truth = synthetic_trace(ch, V, FRICTION / M, fs=fs, noise=2e-6, seed=seed)
            try:
                k = analyse_impact(tr, rig)
            except Exception as exc:  # noqa: BLE001 - counted and shown
                failed.append(f"{name} V={V:g} seed {seed}: {exc}")
                continue
            err["auto"].append(abs(k.a_max / truth["a_max"] - 1))
            signed.append(k.a_max / truth["a_max"] - 1)
            chosen.append(1e3 * k.window / fs)
            for ms in FIXED_MS:
                try:
                    kf = analyse_impact(tr, rig, window=odd(ms * 1e-3 * fs))
                    e = abs(kf.a_max / truth["a_max"] - 1)
                except Exception:  # noqa: BLE001 - a window too long for the contact
                    e = float("nan")
                err.setdefault(f"{ms:g} ms", []).append(e)
    return {"err": {k: np.asarray(v) for k, v in err.items()},
            "auto_bias": float(np.median(signed)), "failed": failed,
            "auto_ms": (float(np.median(chosen)), float(min(chosen)), float(max(chosen)))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one seed per case")
    ap.add_argument("--rates", default="1200,5000,50000")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    seeds = (0,) if args.quick else (0, 1, 2)
    t0 = time.perf_counter()
    cases = contacts()
    lines = ["# a_max: automatic window vs fixed windows", "", machine(), "",
             f"{len(cases) * len(seeds)} traces per rate ({len(FOAMS)} foams on a half-space and "
             f"{len(BLOCK_FOAMS)} on the reference 100 mm block x {len(VELOCITIES)} velocities "
             f"x {len(seeds)} seeds), 2 um noise, "
             "16 bit / 50 mm; relative a_max error median / max.", ""]
    header = "| rate | automatic (signed median; window median [min-max] ms) | best fixed | " + \
             " | ".join(f"{ms:g} ms" for ms in FIXED_MS) + " |"
    lines += [header, "|" + "---|" * (3 + len(FIXED_MS))]
    failures: list[str] = []
    for fs in (float(x) for x in args.rates.split(",")):
        res = study(fs, cases, seeds)
        e = res["err"]

        def cell(a):
            if np.isnan(a).any():
                return "n/a"
            return f"{100 * np.median(a):.2f} / {100 * a.max():.2f} %"

        fixed = {k: v for k, v in e.items() if k != "auto" and not np.isnan(v).any()}
        best = min(fixed, key=lambda k: (np.median(fixed[k]), fixed[k].max()))
        am = res["auto_ms"]
        lines.append(f"| {fs / 1e3:g} kHz | {cell(e['auto'])} ({100 * res['auto_bias']:+.2f} %; "
                     f"{am[0]:.1f} [{am[1]:.1f}-"
                     f"{am[2]:.1f}]) | {best}: {cell(fixed[best])} | "
                     + " | ".join(cell(e[f'{ms:g} ms']) for ms in FIXED_MS) + " |")
        print(lines[-1], flush=True)
        failures += [f"{fs / 1e3:g} kHz: {f}" for f in res["failed"]]
    if failures:
        lines += ["", "Traces the analysis refused (left out of every column):", ""]
        lines += [f"- {f}" for f in failures]
    lines += ["", f"run time {time.perf_counter() - t0:.0f} s"]
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "window_accuracy.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
