"""First passage and tails (issue 18): PI's tails against the exact Gaussian, PI's survival
against MCS counting.

    .venv/bin/python benchmarks/bench_first_passage.py tails [--start paper|stationary]
    .venv/bin/python benchmarks/bench_first_passage.py survival
        --case A|B|C|D|A-contact|...|D-contact|linear05 [--end 10] [--samples 1000000]
        [--seeds 1 2 ...] [--set grid.x1.n=481 ...]
    .venv/bin/python benchmarks/bench_first_passage.py rare [--level 0.93] [--grids 161 321]
    .venv/bin/python benchmarks/bench_first_passage.py stationary [--case linear05|A|...]
        [--samples 200000] [--seed 9] [--long 40] [--long-samples 100000] [--long-seed 5]
    .venv/bin/python benchmarks/bench_first_passage.py meantime [--case A] [--end 300]
        [--samples 1000000] [--seeds 1 2] [--window 100] [--tol 1e-3]
        [--pi "grid.x1.n=481 ..." ...] [--reference MEAN SE]

``tails``: the linear model (backlash off, constant stiffness, F_ah = 0, F2 filter), PI with
its defaults (quintic, dt = t_p / 100) at 1, 5, 10 t_p on a grid that holds 1e-8 tails;
prints PI's relative error of P(x1 > a) and P(x1 < a') at the levels where the exact chain's
tails (:func:`gearpi.exact.chain_moments`) are 1e-3 .. 1e-8, with the spline rule of PI's
``exceedance`` and with the piecewise-linear rule. ``--start paper``: the paper's initial
PDF (x1 std 0.5, x2 std 0.25) on 361 x 373 x 41 over x1 [-3.75, 4.35], x2 [-4.2, 4.2], x3
+-7 std (the tails at 1 t_p come from the initial PDF's 7-std tails and their orbit);
``stationary``: from N(0.3, 0.11^2) x N(0, 0.11^2) on the fast test's 81 x 77 x 41 grid.

``survival``: PI (default grid, or ``--set`` overrides) against MCS-rkm (same chain)
counting first passages, pooled over ``--seeds``; prints S at every period with the pooled
paths' 95 % Wilson band. ``A``-``D``: the paper's cases, first back-side impact;
``A-contact`` .. ``D-contact``: the cases' first loss of contact from an initial PDF in
contact;
``linear05``: the linear model from near its stationary law, x1 > 0.5.

``rare``: a first passage of probability ~1e-6 (the linear model, x1 above 5.7 std):
PI's estimate on two grids, Rice's rate as a check, and the MCS paths and time the same
relative error would need.

``stationary``: the mean time to the event of ``--case`` (default ``linear05``) with
``time.end = "stationary"`` (``time.tol = 1e-3``): PI, MCS-rkm (its events carried from
period to period), and an independent MCS run followed to ``--long`` periods; prints each
E[T] with its standard errors (MCS: the paths' sampling error,
``fp_mean_time_sampling_stderr``, and the tail rate's spread, ``fp_mean_time_stderr``).

``meantime``: a reference for a mean time whose survival settles slowly (case A's first
back-side impact: S = 0.10 at 200 t_p, decaying 0.23 % a period): MCS-rkm followed to
``--end`` periods, pooled over ``--seeds``, E[T] with the tail's rate over the last
``--window`` periods (where its hazard is flat) and over the library's 3, each with its
sampling error (:func:`gearpi.first_passage.mean_time_sampling_stderr`); the pooled
survival's rate per decade of periods shows where it is flat. Then PI with
``time.end = "stationary"`` (``time.tol = --tol``, 200 periods at most) once per ``--pi``
group of overrides ("" is the default grid), its E[T] against the reference in the
reference's standard errors. ``--reference MEAN SE`` (in t_p) skips the MCS runs.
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


#: the survival cases: the paper's cases A-D, first back-side impact; case A's first loss of
#: contact from an initial PDF in contact (PI's contact_loss needs every path armed at t = 0:
#: x1 ~ N(1.4, 0.06^2) puts 1e-11 of the mass at x1 <= 1); the linear model at 1.75 std
SURVIVAL_CASES = {
    "A": ("first_passage.event='back_impact'",),
    "B": ("model.case='B'", "first_passage.event='back_impact'"),
    "C": ("model.case='C'", "first_passage.event='back_impact'"),
    "D": ("model.case='D'", "first_passage.event='back_impact'"),
    "A-contact": ("first_passage.event='contact_loss'", "initial.mean=[1.4,0.0]",
                  "initial.std=[0.06,0.06]"),
    "B-contact": ("model.case='B'", "first_passage.event='contact_loss'",
                  "initial.mean=[1.4,0.0]", "initial.std=[0.06,0.06]"),
    "C-contact": ("model.case='C'", "first_passage.event='contact_loss'",
                  "initial.mean=[1.4,0.0]", "initial.std=[0.06,0.06]"),
    "D-contact": ("model.case='D'", "first_passage.event='contact_loss'",
                  "initial.mean=[1.4,0.0]", "initial.std=[0.06,0.06]"),
    "linear05": (*LINEAR, *STARTS["stationary"], "first_passage.event='above'",
                 "first_passage.level=0.5"),
}


def _timed(cfg, method: str):
    """``solve(cfg, method)`` without a bar, and its wall time (s)."""
    from gearpi.api import solve

    t0 = time.perf_counter()
    ds = solve(cfg, method, progress=False)
    return ds, time.perf_counter() - t0


def _pooled_mcs(overrides: list, seeds: list):
    """MCS runs of the paper's config with ``overrides``, one per seed: (the last run, the
    pooled first-passage counts per step, their wall time in all)."""
    from gearpi.config import load_config

    counts, t_mc, mc = None, 0.0, None
    for seed in seeds:
        mc, wall = _timed(load_config(PAPER, [*overrides, f"mcs.seed={seed}"]), "mcs")
        t_mc += wall
        c = mc.first_passage_count.values.astype(np.int64)
        counts = c if counts is None else counts + c
    return mc, counts, t_mc


def survival(case: str, end: float, samples: int, seeds: list, pi_sets: list) -> None:
    """PI against MCS-rkm pooled over ``seeds`` (``samples`` paths each): S at every
    period with the pooled paths' 95 % Wilson band; ``pi_sets``: overrides for PI only."""
    from gearpi.config import load_config
    from gearpi.first_passage import wilson_interval

    base = [*SURVIVAL_CASES[case], f"time.end={end}", 'mcs.scheme="rkm"',
            f"mcs.n_samples={samples}"]
    cfg = load_config(PAPER, [*base, *pi_sets])
    pi, t_pi = _timed(cfg, "pi")
    mc, counts, t_mc = _pooled_mcs(base, seeds)
    n = samples * len(seeds)
    alive = n - np.cumsum(counts)
    print(f"PI {pi.attrs['grid_shape']} {t_pi:.1f} s; MCS {len(seeds)} x {samples} paths "
          f"{t_mc:.1f} s")
    t_p = cfg.gear().t_p
    print("t/t_p  PI        MCS       95 % band          PI - MCS")
    for k in range(0, int(end) + 1):
        j = int(np.argmin(np.abs(mc.fp_time.values - k * t_p)))
        jp = int(np.argmin(np.abs(pi.fp_time.values - k * t_p)))
        lo, hi = wilson_interval(alive[j], n, 0.95)
        s_pi, s_mc = float(pi.survival[jp]), alive[j] / n
        flag = "" if lo <= s_pi <= hi else "  outside"
        print(f"{k:5d}  {s_pi:.5f}  {s_mc:.5f}  {float(lo):.5f}-{float(hi):.5f}  "
              f"{s_pi - s_mc:+.5f}{flag}")
    print(f"PI mean time to the event {pi.attrs['fp_mean_time'] / t_p:.4f} t_p "
          f"(+- {pi.attrs['fp_mean_time_stderr'] / t_p:.2g})")


def stationary(samples: int, seed: int, long: float, long_samples: int, long_seed: int,
               case: str = "linear05") -> None:
    from gearpi.api import solve
    from gearpi.config import load_config

    ov = (*SURVIVAL_CASES[case], 'mcs.scheme="rkm"')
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


def _mcs_mean_time(ov: tuple, end: float, samples: int, seeds: list,
                   window: int) -> tuple[float, float]:
    """``meantime``'s MCS reference: (E[T], its sampling se), model time, tail rate over the
    last ``window`` periods."""
    from gearpi.config import load_config
    from gearpi.first_passage import RATE_PERIODS, mean_time_sampling_stderr, mean_time_to_event

    base = [*ov, f"time.end={end}", f"mcs.n_samples={samples}"]
    mc, counts, t_mc = _pooled_mcs(base, seeds)
    times = mc.fp_time.values
    t_p, n = load_config(PAPER, base).gear().t_p, samples * len(seeds)
    s = 1.0 - np.cumsum(counts) / n
    marks = [int(np.argmin(np.abs(times - k * t_p))) for k in range(0, int(end) + 1, 10)]
    rates = -np.log(s[marks[1:]] / s[marks[:-1]]) / 10
    print(f"MCS-rkm {len(seeds)} x {samples} paths to {end:g} t_p: {t_mc:.0f} s; "
          f"S(end) {s[-1]:.5f}")
    print("rate per period over each 10 periods: " + " ".join(f"{r:.5f}" for r in rates))
    for w in (RATE_PERIODS, window):
        m = mean_time_to_event(times, s, t_p, w)
        se = mean_time_sampling_stderr(times, counts, n, t_p, w)
        print(f"MCS E[T], tail rate over the last {w} periods: {m['mean'] / t_p:.3f} t_p "
              f"(sampling se {se / t_p:.3f}; integral {m['integral'] / t_p:.3f}, tail "
              f"{m['tail'] / t_p:.3f}, rate {m['rate'] * t_p:.5f} a period)")
        ref = (m["mean"], se)
    return ref


def meantime(case: str, end: float, samples: int, seeds: list, window: int,
             pi_groups: list, tol: float = 1e-3, reference: list | None = None) -> None:
    from gearpi.config import load_config

    ov = (*SURVIVAL_CASES[case], 'mcs.scheme="rkm"')
    if reference:
        t_p = load_config(PAPER, list(ov)).gear().t_p
        ref = (reference[0] * t_p, reference[1] * t_p)
    else:
        ref = _mcs_mean_time(ov, end, samples, seeds, window)
    for group in pi_groups:
        extra = group.split()
        cfg = load_config(PAPER, [*ov, "time.end='stationary'", f"time.tol={tol}",
                                  "time.max_periods=200", *extra])
        t_p = cfg.gear().t_p
        ds, wall = _timed(cfg, "pi")
        a = ds.attrs
        print(f"PI {a['grid_shape']} {' '.join(extra) or '(defaults)'}: E[T] "
              f"{a['fp_mean_time'] / t_p:.3f} t_p (tail se {a['fp_mean_time_stderr'] / t_p:.2g}),"
              f" {a['stationary_periods']} periods, {wall:.0f} s; against MCS "
              f"{(a['fp_mean_time'] / ref[0] - 1):+.2%}, "
              f"{(a['fp_mean_time'] - ref[0]) / ref[1]:+.1f} se")


def rare(level: float, end: float, grids: list, mcs_paths: int) -> None:
    """A rare first passage: the linear model from near its stationary law (F2), x1 above
    ``level`` within ``end`` periods. PI's event probability ``P = 1 - S`` on each x1 node
    count of ``grids`` (161 x1 nodes and up: the density at the level is 1e-7 of its
    peak), its change between the finest two as PI's error estimate, Rice's upcrossing rate
    of the stationary Gaussian as a check of the magnitude, and the MCS paths and time a
    binomial estimate of ``P`` needs for the same relative error (the time at the MCS rate
    measured on ``mcs_paths`` paths of the same run)."""
    from gearpi.api import solve
    from gearpi.config import load_config

    ov = [*LINEAR, *STARTS["stationary"], "first_passage.event='above'",
          f"first_passage.level={level}", f"time.end={end}", 'mcs.scheme="rkm"']
    out = []
    for n1 in grids:
        cfg = load_config(PAPER, [*ov, f"grid.x1.n={n1}"])
        t0 = time.perf_counter()
        ds = solve(cfg, "pi", progress=False)
        wall = time.perf_counter() - t0
        p = ds.attrs["fp_initial"] + float(ds.step_first_passage.values.sum())
        out.append((n1, p, wall))
        print(f"PI {ds.attrs['grid_shape']}: P(T <= {end:g} t_p) = {p:.6e}, {wall:.1f} s")
    rel = abs(out[-1][1] / out[-2][1] - 1.0)
    print(f"PI's change between the two finest grids: {rel:.2%} (its error estimate)")
    # Rice: stationary Gaussian x1 (mean m, std s1) and x2 (std s2): nu+ = s2 / (2 pi s1)
    # exp(-(a - m)^2 / (2 s1^2)) per unit time; discrete monitoring misses a few per cent
    cfg = load_config(PAPER, [*ov, f"mcs.n_samples={mcs_paths}", "mcs.seed=1"])
    t0 = time.perf_counter()
    mc = solve(cfg, "mcs", progress=False)
    t_mc = time.perf_counter() - t0
    steps = mc.fp_time.size - 1
    rate = mcs_paths * steps / t_mc
    x1 = mc.x1.values
    pdf = mc.pdf_x1.values[-1]
    h = x1[1] - x1[0]
    mean = float((x1 * pdf).sum() * h)
    s1 = float(np.sqrt(((x1 - mean) ** 2 * pdf).sum() * h))
    x2 = mc.x2.values
    q = mc.pdf_x2.values[-1]
    s2 = float(np.sqrt((x2**2 * q).sum() * (x2[1] - x2[0])))
    t_end = end * cfg.gear().t_p
    nu = s2 / (2 * np.pi * s1) * np.exp(-0.5 * ((level - mean) / s1) ** 2)
    print(f"Rice (stationary Gaussian, MCS moments m {mean:.4f}, s1 {s1:.4f}, s2 {s2:.4f}): "
          f"1 - exp(-nu t) = {-np.expm1(-nu * t_end):.3e}")
    p = out[-1][1]
    n_need = (1.0 - p) / (p * rel * rel)
    print(f"MCS rate {rate:.3g} path-steps/s ({mcs_paths} paths x {steps} steps in "
          f"{t_mc:.1f} s); a binomial estimate of P = {p:.3g} to {rel:.2%} needs "
          f"{n_need:.3g} paths, {n_need * steps / rate:.3g} s; PI took {out[-1][2]:.1f} s")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("tails")
    a.add_argument("--start", choices=tuple(STARTS), default="paper")
    b = sub.add_parser("survival")
    b.add_argument("--case", choices=tuple(SURVIVAL_CASES), default="A")
    b.add_argument("--end", type=float, default=10.0)
    b.add_argument("--samples", type=int, default=1_000_000)
    b.add_argument("--seeds", type=int, nargs="+", default=[1])
    b.add_argument("--set", dest="pi_sets", action="append", default=[],
                   help="a config override for PI only (e.g. grid.x1.n=481)")
    c = sub.add_parser("stationary")
    c.add_argument("--samples", type=int, default=200_000)
    c.add_argument("--seed", type=int, default=9)
    c.add_argument("--long", type=float, default=40.0)
    c.add_argument("--long-samples", type=int, default=100_000)
    c.add_argument("--long-seed", type=int, default=5)
    c.add_argument("--case", choices=tuple(SURVIVAL_CASES), default="linear05")
    m = sub.add_parser("meantime")
    m.add_argument("--case", choices=tuple(SURVIVAL_CASES), default="A")
    m.add_argument("--end", type=float, default=300.0)
    m.add_argument("--samples", type=int, default=1_000_000)
    m.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    m.add_argument("--window", type=int, default=100)
    m.add_argument("--tol", type=float, default=1e-3)
    m.add_argument("--reference", type=float, nargs=2, default=None,
                   help="the MCS reference E[T] and its se (t_p): no MCS runs")
    m.add_argument("--pi", dest="pi_groups", action="append", default=[],
                   help='PI overrides, space separated, one run per --pi ("" = defaults)')
    r = sub.add_parser("rare")
    r.add_argument("--level", type=float, default=0.93)
    r.add_argument("--end", type=float, default=10.0)
    r.add_argument("--grids", type=int, nargs="+", default=[161, 321])
    r.add_argument("--mcs-paths", type=int, default=200_000)
    args = ap.parse_args(argv)
    if args.cmd == "rare":
        rare(args.level, args.end, args.grids, args.mcs_paths)
        return
    if args.cmd == "tails":
        tails(args.start)
    elif args.cmd == "meantime":
        meantime(args.case, args.end, args.samples, args.seeds, args.window, args.pi_groups,
                 args.tol, args.reference)
    elif args.cmd == "stationary":
        stationary(args.samples, args.seed, args.long, args.long_samples, args.long_seed,
                   args.case)
    else:
        survival(args.case, args.end, args.samples, args.seeds, args.pi_sets)


if __name__ == "__main__":
    sys.exit(main())
