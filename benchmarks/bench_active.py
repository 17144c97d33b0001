"""The active-set PI engine (issue 17, ``gearpi.pi.active``) against the dense one, side by
side in one process.

    .venv/bin/python benchmarks/bench_active.py [--case A:F2:10 D:F1:1 ...]
        [--threshold 1e-8] [--no-dense]

Each ``CASE:PRESET:END`` runs the paper's config (examples/paper.toml) in that case with that
noise preset at its defaults (grid, dt, adaptive box: gearpi.defaults) to END t_p, first the
dense engine, then the active set with ``[pi] active_threshold = --threshold``; numba is
compiled beforehand by a small run of each. Prints one Markdown row per case: nodes, active
nodes (mean over the steps, final), wall time of each engine and their ratio, peak traced
memory of each run (``tracemalloc``: numpy's arrays included; the process's ``ru_maxrss`` is
printed at the end), the dropped mass and the L1 distance between the two runs' x1 and x2
marginals at END (trapezoid on the saved grid). The load average is printed at start and end:
the machine is shared.
"""

from __future__ import annotations

import argparse
import os
import resource
import time
import tracemalloc
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def run(sets: list[str]):
    from gearpi.config import load_config
    from gearpi.pi import solve_pi

    cfg = load_config(ROOT / "examples" / "paper.toml", sets)
    tracemalloc.start()
    t0 = time.perf_counter()
    ds = solve_pi(cfg, progress=False)
    wall = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return ds, wall, peak


def l1(a, b, ax) -> float:
    x = a[ax].values
    return float((x[1] - x[0]) * np.abs(a[f"pdf_{ax}"].values[-1]
                                        - b[f"pdf_{ax}"].values[-1]).sum())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--case", nargs="+", default=["A:F2:10", "D:F1:1"])
    ap.add_argument("--threshold", type=float, default=1e-8)
    ap.add_argument("--no-dense", action="store_true", help="the active engine only")
    args = ap.parse_args()
    now = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    print(f"# load at start: {os.getloadavg()}; {now}")
    warm = ["time.end=0.05", "grid.x1={min=-2.5, max=3.5, n=41}",
            "grid.x2={min=-2.5, max=2.5, n=41}", "grid.x3={min=-5, max=5, n=7}"]
    run([*warm, "pi.active_threshold=0.0"])
    run([*warm, "pi.active_threshold=1e-8"])
    print("| case | nodes | active mean / final | dense s | active s | ratio | "
          "peak MiB dense / active | dropped | L1 x1 | L1 x2 |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for spec in args.case:
        case, preset, end = spec.split(":")
        sets = [f"model.case='{case}'", f"noise.preset='{preset}'", f"time.end={end}",
                f"time.save=[{end}]"]
        act, ta, pa = run([*sets, f"pi.active_threshold={args.threshold!r}"])
        n = int(np.prod(act.attrs["grid_shape"]))
        an = act["step_active_nodes"].values
        drop = float(act["step_loss_dropped"].sum())
        if args.no_dense:
            print(f"| {case}-{preset} {end} t_p | {n:,} | {an.mean() / n:.2f} / "
                  f"{an[-1] / n:.2f} | - | {ta:.0f} | - | - / {pa / 2**20:.0f} | {drop:.1e} "
                  "| - | - |", flush=True)
            continue
        dense, td, pd = run([*sets, "pi.active_threshold=0.0"])  # case D's default: active
        print(f"| {case}-{preset} {end} t_p | {n:,} | {an.mean() / n:.2f} / {an[-1] / n:.2f} "
              f"| {td:.0f} | {ta:.0f} | {td / ta:.2f} | {pd / 2**20:.0f} / {pa / 2**20:.0f} "
              f"| {drop:.1e} | {l1(dense, act, 'x1'):.1e} | {l1(dense, act, 'x2'):.1e} |",
              flush=True)
        print("#   active: x {time_x_step_s:.1f} s (masks {time_active_masks_s:.1f}, prefilter "
              "{time_active_prefilter_s:.1f}, pullback {time_active_pullback_s:.1f}), z "
              "{time_z_step_s:.1f} s; dense: x {dx:.1f} s, z {dz:.1f} s".format(
                  **act.attrs, dx=dense.attrs["time_x_step_s"], dz=dense.attrs["time_z_step_s"]),
              flush=True)
    print(f"# load at end: {os.getloadavg()}; ru_maxrss "
          f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**10:.0f} MiB")


if __name__ == "__main__":
    main()
