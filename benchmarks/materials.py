"""Materials benchmark: Dirichlet-fit cost (uncached / cached) and error against terms/decade.

Run: ``python benchmarks/materials.py [--repeats N] [--out results.md]``.

Prints the machine, library versions and date, then
1. the error of the NNLS fit against terms per decade for PL, SRKV and LOG on 1e-3..1e3 tau;
2. the wall time of ``Material.dirichlet`` uncached (cache cleared) and cached, median of
   repeated warm runs, on a solver-like window and on wide windows;
3. the cost of R(t) by fit + exact interconversion (SRKV, LOG) and by Mittag-Leffler (PL),
   and of evaluating J(t) and its series.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np
from _machine import machine as _machine  # noqa: E402  (benchmarks/ is on sys.path)

from labqc.materials import SRKV, LogCreep, PowerLaw
from labqc.materials import dirichlet as dmod
from labqc.materials.registry import model_info


def machine() -> str:
    """Date, CPU, versions (benchmarks/_machine.py)."""
    return _machine('scipy')


def median_time(fn, repeats: int, inner: int = 1, setup=None) -> float:
    """Median wall time of ``fn`` [s] over ``repeats`` runs of ``inner`` calls (warm)."""
    if setup:
        setup()
    fn()  # warm up
    out = []
    for _ in range(repeats):
        if setup:
            setup()
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        out.append((time.perf_counter() - t0) / inner)
    return statistics.median(out)


def error_vs_terms(lines: list[str]) -> None:
    lines.append("### Fit error against terms per decade (window 1e-3..1e3 tau)\n")
    lines.append("| model | shape | " + " | ".join(f"{m}/dec" for m in dmod.TERMS_PER_DECADE)
                 + " |")
    lines.append("|---|---|" + "---|" * len(dmod.TERMS_PER_DECADE))
    for name, shape in (("PL", 0.3), ("PL", 0.5), ("PL", 0.01), ("SRKV", 0.5), ("SRKV", 0.97),
                        ("SRKV", 0.999), ("LOG", 1.0), ("LOG", 25.0), ("LOG", 1000.0)):
        info = model_info(name)
        row = []
        for m in dmod.TERMS_PER_DECADE:
            J_i, _, _, err = dmod._fit_once(lambda x, s=(shape,): info.dimless_J(x, s),
                                            info.dimless_J0((shape,)), 1e-3, 1e3, m, info.fluid,
                                            info.lam_top)
            row.append(f"{err:.1e} ({J_i.size})")
        lines.append(f"| {name} | {shape:g} | " + " | ".join(row) + " |")
    lines.append("\nEntries: max relative error (number of non-zero terms).\n")


def fit_timing(lines: list[str], repeats: int) -> None:
    lines.append("### `Material.dirichlet` wall time (median of warm runs)\n")
    lines.append("| material | window [s] | rtol | terms/dec | terms | max_rel_error "
                 "| uncached [ms] | cached [us] |")
    lines.append("|---|---|---|---|---|---|---|---|")
    mats = [SRKV(E_inf=165e3, gamma=0.97, tau=0.76), SRKV(E_inf=165e3, gamma=0.999, tau=0.76),
            LogCreep(E0=45e6, lam=25.0, tau=1.6e-3), PowerLaw(E0=1e5, beta=0.3, tau=0.05)]
    windows = [(1e-5, 0.2), (1e-6, 1e2)]
    for m in mats:
        for (a, b) in windows:
            for rtol in (1e-3, 1e-4, 1e-6):
                d = m.dirichlet(a, b, rtol)
                unc = median_time(lambda m=m, a=a, b=b, r=rtol: m.dirichlet(a, b, r), repeats,
                                  setup=dmod.clear_cache)
                m.dirichlet(a, b, rtol)
                hit = median_time(lambda m=m, a=a, b=b, r=rtol: m.dirichlet(a, b, r), repeats,
                                  inner=200)
                lines.append(f"| {m!r} | {a:g}..{b:g} | {rtol:g} | {d.terms_per_decade} | "
                             f"{d.n_terms} | {d.max_rel_error:.1e} | {unc * 1e3:.2f} | "
                             f"{hit * 1e6:.1f} |")
    lines.append("")


def other_timing(lines: list[str], repeats: int) -> None:
    lines.append("### Other costs (median of warm runs)\n")
    lines.append("| operation | time |")
    lines.append("|---|---|")
    t = np.logspace(-5, 0, 1000)
    for m in (SRKV(E_inf=165e3, gamma=0.97, tau=0.76), LogCreep(E0=45e6, lam=25.0, tau=1.6e-3)):
        unc = median_time(lambda m=m: m.R(t), max(3, repeats // 3), setup=dmod.clear_cache)
        hit = median_time(lambda m=m: m.R(t), repeats)
        lines.append(f"| {m.name} R(t), 1000 times 1e-5..1 s, uncached (fit + interconversion) "
                     f"| {unc * 1e3:.1f} ms |")
        lines.append(f"| {m.name} R(t), 1000 times, cached | {hit * 1e3:.2f} ms |")
    p = PowerLaw(E0=1e5, beta=0.3, tau=0.05)
    tt = np.logspace(-6, 3, 10000)
    ml = median_time(lambda: p.R(tt), repeats)
    lines.append(f"| PL R(t) (Mittag-Leffler, Talbot N=24), per point | "
                 f"{ml / tt.size * 1e9:.0f} ns |")
    m = SRKV(E_inf=165e3, gamma=0.97, tau=0.76)
    d = m.dirichlet(1e-5, 0.2, 1e-4)
    jt = median_time(lambda: m.J(tt), repeats)
    js = median_time(lambda: d.J(tt), repeats)
    lines.append(f"| SRKV J(t) closed form, per point | {jt / tt.size * 1e9:.0f} ns |")
    lines.append(f"| SRKV series J(t) ({d.n_terms} terms), per point | "
                 f"{js / tt.size * 1e9:.0f} ns |")
    lines.append("")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--out", default=None, help="also write the markdown tables to this file")
    args = ap.parse_args(argv)
    lines = [f"Machine: {machine()}\n"]
    error_vs_terms(lines)
    fit_timing(lines, args.repeats)
    other_timing(lines, args.repeats)
    text = "\n".join(lines)
    print(text)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
