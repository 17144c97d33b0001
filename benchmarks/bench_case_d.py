"""Case D: how PI's error falls with the (x1, x2) and x3 node counts on the adaptive box.

    .venv/bin/python benchmarks/bench_case_d.py [--runs F2:721x481x11,F1:721x481x31 ...]
        [--growth] [--cache DIR]

Each run: PI with the adaptive box and ``box_tail = 1e-6`` (case D's defaults) on the grid
``n1 x n2 x n3`` over x1 in [-2.5, 2.85], x2 in [-1.69, 1.52] (D-F2's default box), x3 in
+-5 std, at 10 t_p; against the reference MCS (1e6 paths, h = t_p/400) on the preset's default
fixed 361 x 241 grid, onto whose bins PI's PDFs are averaged. Prints the L1 of the x1, x2
marginals, the MCS sampling noise, the L1 of PI's x3 marginal against the exact stationary
N(0, 1), and PI's wall time. ``--growth`` instead: D-F2 on 361 x 241 x 31 with the fixed and
with the adaptive box at 1, 2, ..., 10 t_p, against MCS of PI's own chain ("rkm", 4e5 paths)
and the reference (4e5 paths): where the error builds up. Every run is cached in ``--cache``
(keyed by method and config).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from bench_pi_vs_mcs import ROOT, cached_solve

RUNS = ("F2:361x241x11,F2:361x241x15,F2:541x361x11,F2:721x481x11,F2:1081x721x11,"
        "F2:721x481x31,F1:721x481x11,F1:1081x721x11,F1:721x481x31,F3:1081x721x11,"
        "F3:1081x721x31,F3:1663x1001x15,F3:1921x1155x15")
#: the reference's config: the 361 x 241 fixed grid of the preset (old [pi] keys keep its hash)
REFERENCE = ("mcs.n_samples=1000000", "mcs.scheme='reference'", "mcs.dt=0.0025",
             "pi.adapt_box=false", "pi.box_tail=1e-9")


def load(*overrides: str):
    from gearpi.config import load_config

    return load_config(ROOT / "examples" / "paper.toml", list(overrides))


def row(preset: str, n1: int, n2: int, n3: int, cache: Path) -> str:
    from gearpi.analysis import l1_distance, sampling_l1
    from gearpi.grid import Axis
    from gearpi.pi.box import bin_average_matrix

    base = ["model.case='D'", f"noise.preset='{preset}'"]
    ref = cached_solve(load(*base, *REFERENCE), cache)[0]
    pi, wall, _ = cached_solve(load(*base, f"grid.x1={{min=-2.5,max=2.85,n={n1}}}",
                                    f"grid.x2={{min=-1.69,max=1.52,n={n2}}}",
                                    f"grid.x3={{min=-5,max=5,n={n3}}}"), cache, "pi")
    cells = []
    for ax in ("x1", "x2"):
        xs, xd = pi[ax].values, ref[ax].values
        A = bin_average_matrix(Axis(ax, xs[0], xs[-1], xs.size), Axis(ax, xd[0], xd[-1], xd.size))
        m = ref[f"pdf_{ax}"].values[-1]
        cells += [f"{l1_distance(A @ pi[f'pdf_{ax}'].values[-1], m, xd):.4f}",
                  f"{sampling_l1(m, 1_000_000, xd):.4f}"]
    x3 = pi.x3.values
    exact = np.exp(-0.5 * x3 ** 2) / np.sqrt(2.0 * np.pi)
    cells.append(f"{l1_distance(pi.pdf_x3.values[-1], exact, x3):.1e}")
    return f"| {preset} | {n1} x {n2} x {n3} | " + " | ".join(cells) + f" | {wall:.0f} |"


def growth(cache: Path) -> None:
    from gearpi.analysis import l1_distance, sampling_l1

    base = ["model.case='D'", "noise.preset='F2'", "time.save=[1,2,3,4,5,6,7,8,9,10]"]
    old = ["pi.adapt_box=false", "pi.box_tail=1e-9"]  # 361 x 241 x 31: the fixed-grid default
    rkm = cached_solve(load(*base, *old, "mcs.n_samples=400000", "mcs.scheme='rkm'",
                            "mcs.dt=0.01", "mcs.seed=3"), cache)[0]
    ref = cached_solve(load(*base, *old, "mcs.n_samples=400000", "mcs.scheme='reference'",
                            "mcs.dt=0.0025", "mcs.seed=4"), cache)[0]
    grid = ["grid.x1.n=361", "grid.x2.n=241", "grid.x3.n=31"]
    print("| box | t / t_p | L1 x1 vs own chain | L1 x1 vs reference | chain vs reference | "
          "MCS noise x1 | PI s |\n|---|---|---|---|---|---|---|", flush=True)
    for name, keys in (("fixed", old), ("adaptive", grid)):
        pi, wall, _ = cached_solve(load(*base, *keys), cache, "pi")
        x1 = pi.x1.values
        for k, t in enumerate(pi.time.values):
            a, b = (l1_distance(pi.pdf_x1.values[k], m.pdf_x1.values[k], x1) for m in (rkm, ref))
            c = l1_distance(rkm.pdf_x1.values[k], ref.pdf_x1.values[k], x1)
            noise = sampling_l1(rkm.pdf_x1.values[k], 400_000, x1)
            print(f"| {name} | {t / pi.attrs['t_p']:.0f} | {a:.4f} | {b:.4f} | {c:.4f} | "
                  f"{noise:.4f} | {wall:.0f} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", default=RUNS, help="PRESET:N1xN2xN3, comma separated")
    ap.add_argument("--growth", action="store_true", help="the error over time instead")
    ap.add_argument("--cache", type=Path, default=ROOT / "out" / "bench-cache")
    args = ap.parse_args()
    if args.growth:
        growth(args.cache)
        return
    print("| filter | grid | L1 x1 | MCS noise x1 | L1 x2 | MCS noise x2 | L1 x3 vs N(0,1) | "
          "PI s |\n|---|---|---|---|---|---|---|---|", flush=True)
    for run in args.runs.split(","):
        preset, counts = run.split(":")
        print(row(preset, *map(int, counts.split("x")), args.cache), flush=True)


if __name__ == "__main__":
    main()
