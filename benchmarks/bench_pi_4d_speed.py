"""Speed and memory of the 4D PI engine (issue 5): one step by parts, and a full run.

    .venv/bin/python benchmarks/bench_pi_4d_speed.py [--preset F_alpha2] [--grid 81,61,25,25]
        [--repeats 10] [--end 10] [--no-full]

Case A, paper parameters, the second-order preset ``--preset`` on ``--grid`` nodes (x1 in
[-2, 3.5], x2 in [-2, 2], filter axes +-5 stationary std: ``bench_pi_4d.grid_overrides``),
dt = t_p/100. Issue 5's target: 81 x 61 x 25 x 25 to 10 t_p in <= 5 min on 2 cores, peak
memory <= 2 GiB.

- one step: ``x_step`` (prefilter + pullback of the 625 slices), ``z_step`` (the filter
  kernel in its banded form, eq. 2 of ``gearpi.pi.kernel2d``), the same product in the dense
  form ``K @ p`` (the form before the banded one), and the bookkeeping; min and median over
  ``--repeats`` calls, called alternately (``bench_pi.best``), BLAS held to one thread as in
  a run; node updates per second = nodes / (x + z + bookkeeping minima).
- full run: ``solve_pi`` wall and CPU time (all threads; numba compiled beforehand), node
  updates per second over the steps, and the process's peak resident set
  (``resource.getrusage``: ``ru_maxrss``, everything the process ever held).

Timings on a shared machine are noisy: the load average is printed at start and end.
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import time
from pathlib import Path

import numpy as np

from bench_pi import best
from bench_pi_4d import grid_overrides

ROOT = Path(__file__).resolve().parents[1]


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def step_table(cfg, dt: float, repeats: int) -> None:
    """Print the one-step table (module docstring)."""
    from gearpi.pi import PIEngine
    from gearpi.pi.kernel2d import gaussian_kernel_2d
    from gearpi.pi.solver import blas_threads

    e = PIEngine(cfg)
    nodes = int(np.prod(e.grid.shape))
    S = e.p.shape[0]
    with blas_threads(1):
        e.z_step(0.0, dt)
        e.x_step(0.0, dt)
        K = gaussian_kernel_2d(e.zop.z3, e.zop.z4, *e.zop.flt.transition(dt))
        W = e.zop.kernel(dt).W
        parts = {"X: x_step (prefilter + pullback)": lambda: e.x_step(0.3, dt),
                 f"Z: z_step, banded (W = {W} of {e.grid['x3'].n})": lambda: e.z_step(0.3, dt),
                 "Z dense: K @ p (before)": lambda: np.matmul(K, e.p.reshape(S, -1),
                                                               out=e.q.reshape(S, -1)),
                 "clip + mass + renormalise": lambda: e.finish_step(0.3, dt, 1.0, {})}
        res = dict(zip(parts, best(list(parts.values()), repeats), strict=True))
    print(f"grid {e.grid.shape} = {nodes} nodes, {repeats} calls each\n")
    print("| part | min (ms) | median (ms) |\n|---|---|---|")
    for name, (lo, med) in res.items():
        print(f"| {name} | {1e3 * lo:.1f} | {1e3 * med:.1f} |")
    keys = list(res)
    step = res[keys[0]][0] + res[keys[1]][0] + res[keys[3]][0]
    print(f"| **one step** (X + Z banded + clip) | **{1e3 * step:.1f}** | |")
    print(f"\nnode updates per second (one step, min): **{nodes / step:.3g}**; with the dense "
          f"Z: {nodes / (step - res[keys[1]][0] + res[keys[2]][0]):.3g}\n")


def main() -> None:
    import numba

    from gearpi.config import load_config
    from gearpi.pi import solve_pi

    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="F_alpha2")
    ap.add_argument("--grid", default="81,61,25,25")
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--end", type=float, default=10.0, help="full run end time (t_p)")
    ap.add_argument("--no-full", action="store_true")
    args = ap.parse_args()
    sets = [f"noise.preset={args.preset!r}", f"time.end={args.end}",
            *grid_overrides(args.preset, [int(v) for v in args.grid.split(",")])]
    cfg = load_config(ROOT / "examples" / "paper.toml", sets)
    dt = 2 * math.pi / cfg.model.Omega_h / 100
    print(f"machine: {os.cpu_count()} cores, numba threads {numba.get_num_threads()}, "
          f"load average {os.getloadavg()[0]:.1f}\n")
    step_table(cfg, dt, args.repeats)
    if not args.no_full:
        solve_pi(load_config(ROOT / "examples" / "paper.toml", [*sets, "time.end=0.02"]),
                 progress=False)
        t0, c0 = time.perf_counter(), _cpu_s()
        ds = solve_pi(cfg, progress=False)
        wall, cpu = time.perf_counter() - t0, _cpu_s() - c0
        print(f"full run, case A, {args.preset}, {args.end:g} t_p, {ds.attrs['n_steps']} steps: "
              f"**{wall:.1f} s** wall, {cpu:.1f} s CPU ({ds.attrs['node_updates_per_s']:.3g} "
              f"node updates/s over the steps; load {os.getloadavg()[0]:.1f})\n")
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    print(f"peak resident set of the process: **{rss:.2f} GiB**\n")
    print(f"load average at end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
