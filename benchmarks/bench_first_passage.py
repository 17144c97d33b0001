"""First passage and tails (issue 18): PI's tails against the exact Gaussian, PI's survival
against MCS counting.

    .venv/bin/python benchmarks/bench_first_passage.py tails [--start paper|stationary]
    .venv/bin/python benchmarks/bench_first_passage.py survival --case A|B|linear05
        [--end 10] [--samples 1000000] [--seed 1]
    .venv/bin/python benchmarks/bench_first_passage.py stationary [--samples 200000]
        [--seed 9] [--long 40] [--long-samples 100000] [--long-seed 5]

``tails``: the linear model (backlash off, constant stiffness, F_ah = 0, F2 filter), PI with
its defaults (quintic, dt = t_p / 100) at 1, 5, 10 t_p on a grid that holds 1e-8 tails;
prints PI's relative error of P(x1 > a) and P(x1 < a') at the levels where the exact chain's
tails (:func:`gearpi.exact.chain_moments`) are 1e-3 .. 1e-8, with the spline rule of PI's
``exceedance`` and with the piecewise-linear rule. ``--start paper``: the paper's initial
PDF (x1 std 0.5, x2 std 0.25) on 361 x 373 x 41 over x1 [-3.75, 4.35], x2 [-4.2, 4.2], x3
+-7 std (the tails at 1 t_p come from the initial PDF's 7-std tails and their orbit);
``stationary``: from N(0.3, 0.11^2) x N(0, 0.11^2) on the fast test's 81 x 77 x 41 grid.

``survival``: PI (default grid) against MCS-rkm (same chain) counting first passages;
prints S at every period with MCS's 95 % Wilson band. ``A``: the paper's case A, first
back-side impact; ``B``: the paper's case B (the same with the noise on the stiffness),
first back-side impact; ``linear05``: the linear model from near its stationary law, x1 > 0.5.

``stationary``: the mean time to the event of ``linear05`` with ``time.end = "stationary"``
(``time.tol = 1e-3``): PI, MCS-rkm (its events carried from period to period), and an
independent MCS run followed to ``--long`` periods; prints each E[T] with its standard
errors (MCS: the paths' sampling error, ``fp_mean_time_sampling_stderr``, and the tail
rate's spread, ``fp_mean_time_stderr``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy.stats import norm

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "examples" / "paper.toml"
LINEAR = ("model.backlash.enabled=false", "model.stiffness.kind='constant'", "model.F_ah=0.0")
STARTS = {
    "paper": ("grid.x1.min=-3.75", "grid.x1.max=4.35", "grid.x1.n=361", "grid.x2.min=-4.2",
              "grid.x2.max=4.2", "grid.x2.n=373", "grid.x3.min=-7", "grid.x3.max=7",
              "grid.x3.n=41"),
    "stationary": ("initial.mean=[0.3,0.0]", "initial.std=[0.11,0.11]", "grid.x1.min=-0.6",
                   "grid.x1.max=1.2", "grid.x1.n=81", "grid.x2.min=-0.85", "grid.x2.max=0.85",
                   "grid.x2.n=77", "grid.x3.min=-7", "grid.x3.max=7", "grid.x3.n=41"),
}
TAIL_P = np.array([1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8])


def tails(start: str) -> None:
    from gearpi import reliability as R
    from gearpi.api import solve
    from gearpi.config import load_config
    from gearpi.exact import chain_moments

    cfg = load_config(PAPER, [*LINEAR, "time.end=10", "time.save=[1,5,10]", *STARTS[start]])
    t0 = time.perf_counter()
    ds = solve(cfg, "pi", progress=False)
    print(f"PI {ds.attrs['grid_shape']}: {time.perf_counter() - t0:.1f} s, clipped "
          f"{ds.attrs['total_clipped_mass']:.2g}, lost {ds.attrs['total_loss']:.2g}")
    steps = np.concatenate([[0.0], ds.step_t.values])
    m, P = chain_moments(cfg, steps)
    t_p = cfg.gear().t_p
    print("t/t_p  rule       tail  " + " ".join(f"{p:>9.0e}" for p in TAIL_P))
    for j, t in enumerate(ds.time.values):
        if t == 0.0:
            continue
        i = int(np.argmin(np.abs(steps - t)))
        mu, sd = m[i, 0], np.sqrt(P[i, 0, 0])
        p, x = ds.pdf_x1.values[j], ds.x1.values
        for rule in (R.TAIL_RULE, "trapezoid"):
            up = R.exceedance(p, x, mu + sd * norm.isf(TAIL_P), rule) / TAIL_P - 1
            lo = R.cdf(p, x, mu - sd * norm.isf(TAIL_P), rule) / TAIL_P - 1
            for name, e in (("upper", up), ("lower", lo)):
                print(f"{t / t_p:5.0f}  {rule:9s}  {name}  " + " ".join(f"{v:+9.2e}" for v in e))


def survival(case: str, end: float, samples: int, seed: int) -> None:
    from gearpi.api import solve
    from gearpi.config import load_config

    ov = {"A": ("first_passage.event='back_impact'",),
          "B": ("model.case='B'", "first_passage.event='back_impact'"),
          "linear05": (*LINEAR, *STARTS["stationary"], "first_passage.event='above'",
                       "first_passage.level=0.5")}[case]
    cfg = load_config(PAPER, [*ov, f"time.end={end}", 'mcs.scheme="rkm"',
                              f"mcs.n_samples={samples}", f"mcs.seed={seed}"])
    t0 = time.perf_counter()
    pi = solve(cfg, "pi", progress=False)
    t_pi = time.perf_counter() - t0
    t0 = time.perf_counter()
    mc = solve(cfg, "mcs", progress=False)
    t_mc = time.perf_counter() - t0
    print(f"PI {pi.attrs['grid_shape']} {t_pi:.1f} s; MCS {samples} paths {t_mc:.1f} s")
    t_p = cfg.gear().t_p
    print("t/t_p  PI        MCS       band")
    for k in range(0, int(end) + 1):
        j = int(np.argmin(np.abs(mc.fp_time.values - k * t_p)))
        print(f"{k:5d}  {float(pi.survival[j]):.5f}  {float(mc.survival[j]):.5f}  "
              f"{float(mc.survival_lower[j]):.5f}-{float(mc.survival_upper[j]):.5f}")
    for name, ds in (("PI", pi), ("MCS", mc)):
        print(f"{name} mean time to the event {ds.attrs['fp_mean_time'] / t_p:.4f} t_p "
              f"(+- {ds.attrs['fp_mean_time_stderr'] / t_p:.2g})")


def stationary(samples: int, seed: int, long: float, long_samples: int, long_seed: int) -> None:
    from gearpi.api import solve
    from gearpi.config import load_config

    ov = (*LINEAR, *STARTS["stationary"], "first_passage.event='above'",
          "first_passage.level=0.5", 'mcs.scheme="rkm"')
    st = ("time.end='stationary'", "time.tol=1e-3", "time.max_periods=40")
    runs = (("PI stationary", "pi", (*st,)),
            (f"MCS stationary, {samples} paths, seed {seed}", "mcs",
             (*st, f"mcs.n_samples={samples}", f"mcs.seed={seed}")),
            (f"MCS to {long:g} t_p, {long_samples} paths, seed {long_seed}", "mcs",
             (f"time.end={long}", f"mcs.n_samples={long_samples}", f"mcs.seed={long_seed}")))
    for label, method, extra in runs:
        cfg = load_config(PAPER, [*ov, *extra])
        t_p = cfg.gear().t_p
        t0 = time.perf_counter()
        ds = solve(cfg, method, progress=False)
        wall = time.perf_counter() - t0
        a = ds.attrs
        se = (f", sampling se {a['fp_mean_time_sampling_stderr'] / t_p:.4f}"
              if "fp_mean_time_sampling_stderr" in a else "")
        print(f"{label}: E[T] {a['fp_mean_time'] / t_p:.5f} t_p (tail se "
              f"{a['fp_mean_time_stderr'] / t_p:.2g}{se}), periods "
              f"{a.get('stationary_periods', '-')}, S_end {float(ds.survival[-1]):.4g}, "
              f"{wall:.1f} s")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("tails")
    a.add_argument("--start", choices=tuple(STARTS), default="paper")
    b = sub.add_parser("survival")
    b.add_argument("--case", choices=("A", "B", "linear05"), default="A")
    b.add_argument("--end", type=float, default=10.0)
    b.add_argument("--samples", type=int, default=1_000_000)
    b.add_argument("--seed", type=int, default=1)
    c = sub.add_parser("stationary")
    c.add_argument("--samples", type=int, default=200_000)
    c.add_argument("--seed", type=int, default=9)
    c.add_argument("--long", type=float, default=40.0)
    c.add_argument("--long-samples", type=int, default=100_000)
    c.add_argument("--long-seed", type=int, default=5)
    args = ap.parse_args(argv)
    if args.cmd == "tails":
        tails(args.start)
    elif args.cmd == "stationary":
        stationary(args.samples, args.seed, args.long, args.long_samples, args.long_seed)
    else:
        survival(args.case, args.end, args.samples, args.seed)


if __name__ == "__main__":
    sys.exit(main())
