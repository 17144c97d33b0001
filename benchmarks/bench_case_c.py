"""Case C: which step the chain and the reference MCS need, and where PI's error grows.

    .venv/bin/python benchmarks/bench_case_c.py steps [--preset F3] [--samples 250000]
        [--ref-dt 0.001,0.0004] [--rkm-dt 0.00125,0.0005] [--cache DIR]
    .venv/bin/python benchmarks/bench_case_c.py growth [--preset F3] [--dt 0.00125]
        [--samples 400000] [--cache DIR]

``steps``: MCS "reference" runs at sub-steps ``--ref-dt`` and MCS "rkm" runs (PI's chain) at
steps ``--rkm-dt`` (t_p), 10 t_p, paper parameters on a fixed 241 x 161 histogram grid; prints
the L1 distance of the x1 and x2 marginals between every pair, and the L1 of the sampling noise
of one run (two independent runs differ by ~sqrt(2) times that from noise alone).

``growth``: PI against its own chain (MCS rkm, same dt) at 2, 4, ..., 10 t_p on case C's default
box with 31 x3 nodes, with the fixed and with the adaptive (x1, x2) box (``[pi] adapt_box``):
the L1 of the x1, x2, x3 marginals per save time, PI's mass and its clipped mass per period.

Every run is cached in ``--cache`` (keyed by method and full config), so the tables can be
rebuilt without recomputing.
"""

from __future__ import annotations

import argparse
from itertools import combinations
from pathlib import Path

import numpy as np

from bench_pi_vs_mcs import ROOT, cached_solve

HIST_GRID = ("grid.x1={min=-2.5,max=3.5,n=241}", "grid.x2={min=-2.0,max=2.0,n=161}")
GROWTH_GRID = ("grid.x1={min=-2.69,max=3.48,n=241}", "grid.x2={min=-2.32,max=2.15,n=161}",
               "grid.x3={min=-5,max=5,n=31}")
SAVES = (2, 4, 5, 6, 7, 8, 9, 10)
#: the box tail these studies were measured with (session 2's default; case C's is now 1e-6)
BOX_TAIL = "pi.box_tail=1e-9"


def load(*overrides: str):
    from gearpi.config import load_config

    return load_config(ROOT / "examples" / "paper.toml", list(overrides))


def l1_row(a, b, axes=("x1", "x2"), k: int = -1) -> list[str]:
    from gearpi.analysis import l1_distance

    return [f"{l1_distance(a[f'pdf_{ax}'].values[k], b[f'pdf_{ax}'].values[k], a[ax].values):.4f}"
            for ax in axes]


def steps(args) -> None:
    from gearpi.analysis import sampling_l1

    base = ["model.case='C'", f"noise.preset='{args.preset}'", *HIST_GRID, "pi.dt=0.01",
            "pi.adapt_box=false", BOX_TAIL, f"mcs.n_samples={args.samples}"]
    runs = {}
    for dt in args.ref_dt.split(","):
        cfg = load(*base, "mcs.scheme='reference'", "mcs.seed=5", f"mcs.dt={dt}")
        runs[f"reference h = t_p/{round(1 / float(dt))}"] = cached_solve(cfg, args.cache)[0]
    for dt in args.rkm_dt.split(","):
        cfg = load(*base, "mcs.scheme='rkm'", "mcs.seed=3", f"pi.dt={dt}")
        runs[f"rkm dt = t_p/{round(1 / float(dt))}"] = cached_solve(cfg, args.cache)[0]
    print(f"case C, {args.preset}, 10 t_p, {args.samples} samples per run\n")
    print("| run | run | L1 x1 | L1 x2 |\n|---|---|---|---|")
    for (ka, a), (kb, b) in combinations(runs.items(), 2):
        print(f"| {ka} | {kb} | " + " | ".join(l1_row(a, b)) + " |")
    one = next(iter(runs.values()))
    print(f"\nsampling L1 of one run (x1): "
          f"{sampling_l1(one.pdf_x1.values[-1], args.samples, one.x1.values):.4f}")


def growth(args) -> None:
    from gearpi.analysis import sampling_l1

    save = "[" + ",".join(str(s) for s in SAVES) + "]"
    base = ["model.case='C'", f"noise.preset='{args.preset}'", "time.end=10",
            f"time.save={save}", f"pi.dt={args.dt}", BOX_TAIL, *GROWTH_GRID]
    chain_cfg = load(*base, f"mcs.n_samples={args.samples}", "mcs.scheme='rkm'", "mcs.seed=7",
                     "pi.adapt_box=false")
    chain = cached_solve(chain_cfg, args.cache)[0]
    t_p = chain_cfg.time_scale  # [time] unit = "periods": one mesh period
    print(f"case C, {args.preset}, dt = t_p/{round(1 / args.dt)}, PI on 241 x 161 x 31 "
          f"against MCS rkm ({args.samples} paths)\n")
    print("| box | t / t_p | L1 x1 | L1 x2 | L1 x3 | MCS noise x1 | PI clipped mass in the "
          "period | PI wall s |\n|---|---|---|---|---|---|---|---|")
    for box in ("false", "true"):
        pi, wall, _ = cached_solve(load(*base, f"pi.adapt_box={box}"), args.cache, "pi")
        t = pi.step_t.values / t_p
        for k, s in enumerate(SAVES):
            clipped = pi.step_clipped_mass.values[(t > s - 1) & (t <= s)].sum()
            noise = sampling_l1(chain.pdf_x1.values[k], args.samples, chain.x1.values)
            print(f"| {'adaptive' if box == 'true' else 'fixed'} | {s} | "
                  + " | ".join(l1_row(chain, pi, ("x1", "x2", "x3"), k))
                  + f" | {noise:.4f} | {clipped:.2e} | {wall:.0f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("study", choices=("steps", "growth"))
    ap.add_argument("--preset", default="F3")
    ap.add_argument("--samples", type=int, default=None)
    ap.add_argument("--ref-dt", default="0.001,0.0004")
    ap.add_argument("--rkm-dt", default="0.00125,0.0005")
    ap.add_argument("--dt", type=float, default=0.00125)
    ap.add_argument("--cache", type=Path, default=ROOT / "out" / "bench-cache")
    args = ap.parse_args()
    if args.samples is None:
        args.samples = 250_000 if args.study == "steps" else 400_000
    np.seterr(all="ignore")
    (steps if args.study == "steps" else growth)(args)


if __name__ == "__main__":
    main()
