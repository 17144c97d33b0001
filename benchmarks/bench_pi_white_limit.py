"""The 3D first-order-filter response tends to the 2D white-noise one as alpha -> infinity.

    .venv/bin/python benchmarks/bench_pi_white_limit.py [--alphas 2,8,32] [--dts 0.01,0.0025]
        [--end 2] [--case A] [--alpha-dt 0.1]

At fixed low-frequency PSD level: ``gamma = alpha`` gives ``S(0) = gamma^2 / (2 pi alpha^2) =
1 / (2 pi)``, the PSD of unit white noise, so ``lambda F_s -> lambda N_t``. The filter's
variance ``alpha / 2`` grows with alpha; its grid axis is +-5 stationary std (default). Prints
the L1 distance of the x1 and x2 marginals at ``--end`` t_p between each 3D run and the 2D
run (same (x1, x2) grid and dt, paper parameters otherwise), with wall times.

The chain freezes F_s over the gear step (:mod:`gearpi.model.sde`), so it tends to the white
limit only when also ``alpha dt -> 0``: hence the ``--dts``. ``--alpha-dt c`` instead gives
each alpha its own step ``dt = c / alpha`` (model time; the 2D run at the same dt, since PI's
interpolation error grows with the number of steps), so ``alpha dt`` stays fixed while alpha
grows; then the local slopes of log L1 against log alpha (between neighbouring alphas) are
printed: about -1 is the colored-noise correction (correlation time 1/alpha) dying out; a
slope near 0 or positive means L1 has reached PI's own error floor (which grows with the
number of steps, and the steps here grow with alpha).
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    from gearpi.analysis import l1_distance
    from gearpi.config import load_config
    from gearpi.pi import solve_pi

    ap = argparse.ArgumentParser()
    ap.add_argument("--alphas", default="2,8,32")
    ap.add_argument("--dts", default="0.01,0.0025")
    ap.add_argument("--end", type=float, default=2.0)
    ap.add_argument("--case", default="A")
    ap.add_argument("--alpha-dt", type=float, default=None,
                    help="fixed alpha * dt (model time) instead of --dts")
    ap.add_argument("--set", action="append", default=[], help="extra config overrides")
    args = ap.parse_args()
    alphas = [float(a) for a in args.alphas.split(",")]
    t_p = 2 * math.pi / load_config(ROOT / "examples" / "paper.toml").model.Omega_h
    if args.alpha_dt is None:
        runs = [(float(dt), a) for dt in args.dts.split(",") for a in alphas]
    else:
        runs = [(args.alpha_dt / (a * t_p), a) for a in alphas]
    print(f"load average at start: {os.getloadavg()[0]:.1f}\n")
    print("| dt (t_p) | alpha = gamma | alpha dt | 3D s | L1 x1 (3D vs 2D) | L1 x2 (3D vs 2D) |"
          "\n|---|---|---|---|---|---|", flush=True)
    whites, l1 = {}, []
    for dt, a in runs:
        base = [f"time.end={args.end}", f"model.case={args.case!r}", "noise.preset='none'",
                f"pi.dt={dt!r}", *args.set]
        if dt not in whites:
            whites[dt] = solve_pi(load_config(ROOT / "examples" / "paper.toml",
                                              [*base, "noise.kind='white'"]), progress=False)
        white = whites[dt]
        cfg = load_config(ROOT / "examples" / "paper.toml",
                          [*base, "noise.kind='first_order'", f"noise.alpha={a}",
                           f"noise.gamma={a}"])
        t0 = time.perf_counter()
        ds = solve_pi(cfg, progress=False)
        wall = time.perf_counter() - t0
        d = [l1_distance(ds[f"pdf_{x}"].values[-1], white[f"pdf_{x}"].values[-1],
                         ds[x].values) for x in ("x1", "x2")]
        l1.append(d)
        print(f"| {dt:.3g} | {a:g} | {a * dt * t_p:.3g} | {wall:.1f} | {d[0]:.4f} | "
              f"{d[1]:.4f} |", flush=True)
    if args.alpha_dt is not None and len(alphas) > 1:
        slopes = np.diff(np.log(np.array(l1)), axis=0) / np.diff(np.log(alphas))[:, None]
        for j, x in enumerate(("x1", "x2")):
            print(f"\nlocal slopes of log L1 against log alpha, {x}: "
                  + ", ".join(f"{v:.2f}" for v in slopes[:, j]))
    print(f"\nload average at end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
