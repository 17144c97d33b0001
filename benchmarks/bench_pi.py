"""Speed of the PI engine (issue 4): one step, a full run, and a straightforward scipy version.

    .venv/bin/python benchmarks/bench_pi.py [--repeats 50] [--scipy-steps 20] [--no-full]
                                            [--before] [--order 5] [--threads N]

Case A, filter F2, paper parameters, 121 x 81 x 31 nodes, dt = t_p/100, 10 t_p (1000 steps).

- one step: the engine's ``x_step`` (step constants, advective losses, prefilter + pullback),
  ``z_step`` (kernel product) and the bookkeeping, and the two kernels of ``x_step`` alone,
  each the minimum and median over ``--repeats`` calls (min: the least disturbed run on a
  shared machine); node updates per second = nodes / (sum of the minima). Timed with BLAS
  held to one thread, as inside a run (``gearpi.pi.solver.blas_threads``).
- ``--before``: the same, and the full run, also with the kernels as they were before the
  speed work (``pi_kernels_before.py``: pullback, prefilter, clip) and BLAS unlimited, timed
  alternately with the current ones in this process, with the ratios: on a shared machine
  only such side-by-side ratios mean much.
- full run: ``solve_pi`` wall time (numba compiled beforehand by a short warm-up run).
- scipy: the same chain done the direct way, ``scipy.ndimage.map_coordinates(order=3)`` over
  the whole 3D array at the pulled-back points (numpy RK4), then the filter kernel as point
  values of the Gaussian (trapezoid weights) applied by a matrix product; timed over
  ``--scipy-steps`` steps and scaled to 1000.
- memory: the engine's state arrays, in copies of the grid.

Prints markdown tables and the load average (start and end): timings on a shared machine are
noisy.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ISSUE_GRID = ("grid.x1={min=-2.5, max=3.5, n=121}", "grid.x2={min=-2.0, max=2.0, n=81}")
sys.path.insert(0, str(Path(__file__).resolve().parent))  # pi_kernels_before


def best(fs, repeats, block=5):
    """min and median seconds of each callable in ``fs``, called ``repeats`` times each in
    turns of ``block`` calls (after one warm-up call), so that all see the same machine load;
    turns rather than strict alternation, so that one variant's caches and BLAS threads
    disturb the other's calls less."""
    ts = [[] for _ in fs]
    for _ in range(0, repeats, block):
        for f, t in zip(fs, ts, strict=True):
            f()
            for _ in range(block):
                t0 = time.perf_counter()
                f()
                t.append(time.perf_counter() - t0)
    return [(min(t), float(np.median(t))) for t in ts]


@contextmanager
def kernels(which):
    """Run the block with the current kernels and BLAS held to one thread (``"now"``, as a run
    does) or with the kernels before the speed work and BLAS unlimited (``"before"``)."""
    from gearpi.pi import solver

    if which == "now":
        with solver.blas_threads(1):
            yield
        return
    import pi_kernels_before as old

    names = ("pullback", "prefilter_slices", "clip_and_mass")
    saved = {n: getattr(solver, n) for n in names}
    for n in names:
        setattr(solver, n, getattr(old, n))
    try:
        yield
    finally:
        for n, f in saved.items():
            setattr(solver, n, f)


def in_kernels(which, f):
    def g():
        with kernels(which):
            f()

    return g


def scipy_step_factory(cfg):
    """A direct scipy implementation of one Strang step Z(dt/2) X(dt) Z(dt/2) (case A)."""
    from scipy.ndimage import map_coordinates

    from gearpi.grid import resolve_grid
    from gearpi.model.gear import mesh_stiffness_array
    from gearpi.pi.solver import initial_density

    grid = resolve_grid(cfg)
    gp = cfg.gear().params()
    flt = cfg.noise_filter()
    a1, a2, a3 = grid["x1"], grid["x2"], grid["x3"]
    z = a3.nodes
    X1, X2 = np.meshgrid(a1.nodes, a2.nodes, indexing="ij")
    p = initial_density(cfg, grid)

    def kernel(h):
        Phi, Q = flt.transition(h)
        d = z[:, None] - Phi[0, 0] * z[None, :]
        K = np.exp(-0.5 * d * d / Q[0, 0]) / math.sqrt(2 * math.pi * Q[0, 0]) * a3.h
        K[:, [0, -1]] *= 0.5
        return K

    def accel(t, x1, x2, fs, k):
        f = np.where(x1 > 1, x1 - 1, np.where(x1 < -1, x1 + 1, 0.0))
        return gp.F_m + gp.lam * fs + gp.F_ah * gp.c * math.cos(gp.Omega_h * t) \
            - 2 * gp.zeta * x2 - k * f

    def step(p, t, dt):
        Kh = kernel(0.5 * dt)
        p = np.tensordot(Kh, p, axes=1)
        k = float(mesh_stiffness_array(np.array([t + 0.5 * dt]), gp)[0])
        fs = z[:, None, None]
        t1, h = t + dt, -dt
        x1, x2 = X1[None], X2[None]
        a1_, b1 = x2, accel(t1, x1, x2, fs, k)
        a2_, b2 = x2 + 0.5 * h * b1, accel(t1 + 0.5 * h, x1 + 0.5 * h * a1_, x2 + 0.5 * h * b1,
                                          fs, k)
        a3_, b3 = x2 + 0.5 * h * b2, accel(t1 + 0.5 * h, x1 + 0.5 * h * a2_, x2 + 0.5 * h * b2,
                                          fs, k)
        a4_, b4 = x2 + h * b3, accel(t, x1 + h * a3_, x2 + h * b3, fs, k)
        y1 = x1 + h / 6 * (a1_ + 2 * a2_ + 2 * a3_ + a4_)
        y2 = x2 + h / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
        S = z.size
        coords = np.stack([np.broadcast_to(np.arange(S)[:, None, None], y1.shape),
                           (y1 - a1.min) / a1.h, (y2 - a2.min) / a2.h])
        p = map_coordinates(p, coords, order=3, mode="constant") * math.exp(2 * gp.zeta * dt)
        return np.tensordot(Kh, p, axes=1)

    return p, step


def full_run(cfg, which):
    """A run's wall time and result; ``"before"`` skips the run's BLAS thread limit."""
    from gearpi.pi import PIEngine

    e = PIEngine(cfg)
    run = PIEngine.run if which == "now" else getattr(PIEngine.run, "__wrapped__", PIEngine.run)
    with kernels(which):
        t0 = time.perf_counter()
        ds = run(e, False)
        return time.perf_counter() - t0, ds


def main() -> None:
    from gearpi.config import load_config
    from gearpi.pi import PIEngine
    from gearpi.pi.pullback import step_constants

    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--scipy-steps", type=int, default=20)
    ap.add_argument("--no-full", action="store_true")
    ap.add_argument("--before", action="store_true")
    ap.add_argument("--order", type=int, default=5)
    ap.add_argument("--threads", type=int, default=None, help="numba threads (default: all)")
    args = ap.parse_args()
    import numba

    if args.threads:
        numba.set_num_threads(args.threads)

    # issue 4's benchmark grid, 121 x 81 x 31 (the default is now 241 x 161 x 31, for accuracy)
    cfg = load_config(ROOT / "examples" / "paper.toml", [f"pi.spline_order={args.order}",
                                                         *ISSUE_GRID])
    tp = 2 * math.pi / cfg.model.Omega_h
    dt = tp / 100
    print(f"machine: {os.cpu_count()} cores, numba threads {numba.get_num_threads()}, "
          f"load average {os.getloadavg()[0]:.1f}; spline order {args.order}\n")
    e = PIEngine(cfg)
    nodes = int(np.prod(e.grid.shape))
    e.x_step(0.0, dt)
    e.z_step(0.0, dt)
    a1, a2 = e.grid["x1"], e.grid["x2"]
    box = np.array([a1.min, a1.h, a2.min, a2.h])
    consts = step_constants(0.3, dt, e.fs, e.gp)
    jac = math.exp(2.0 * e.gp.zeta * dt)

    def pb():
        from gearpi.pi import solver

        solver.pullback(e.coef, e.q, box, box, 0.3, dt, e.fs, *consts, e.gp, jac, e.mode,
                        e.order)

    def pf():
        from gearpi.pi import solver

        solver.prefilter_slices(e.p, e.coef, e.f1, e.f2)

    parts = {"prefilter (in X)": pf, "pullback (in X)": pb,
             "X: x_step (constants, losses, prefilter, pullback)": lambda: e.x_step(0.3, dt),
             "Z: z_step (kernel product, slice masses)": lambda: e.z_step(0.3, dt),
             "clip + mass + renormalise": lambda: e.finish_step(0.3, dt, 1.0, {})}
    which = ("before", "now") if args.before else ("now",)
    res = {k: best([in_kernels(w, f) for w in which], args.repeats) for k, f in parts.items()}
    print(f"grid {e.grid.shape} = {nodes} nodes, {args.repeats} calls each (min / median ms)\n")
    head = " | ".join(f"{w} min | {w} median" for w in which)
    print(f"| part | {head} |" + (" before / now (min) |" if args.before else ""))
    print("|---" * (1 + 2 * len(which) + args.before) + "|")
    for name, r in res.items():
        cells = " | ".join(f"{1e3 * t[0]:.2f} | {1e3 * t[1]:.2f}" for t in r)
        print(f"| {name} | {cells} |" + (f" {r[0][0] / r[1][0]:.2f}x |" if args.before else ""))
    step = [sum(res[k][j][0] for k in list(res)[2:]) for j in range(len(which))]
    cells = " | ".join(f"**{1e3 * t:.2f}** | " for t in step)
    print(f"| **one step** (X + Z + clip) | {cells}|"
          + (f" **{step[0] / step[1]:.2f}x** |" if args.before else ""))
    total = step[-1]
    print(f"\nnode updates per second (one step, min): **{nodes / total:.3g}**"
          + (f" (before: {nodes / step[0]:.3g})" if args.before else "") + "\n")
    mem = sum(a.nbytes for a in (e.p, e.q, e.coef))
    print(f"state arrays (p, q, spline coefficients): {mem / 2**20:.1f} MiB = "
          f"{mem / (8 * nodes):.2f} copies of the grid\n")
    wall = None
    if not args.no_full:
        warm = load_config(ROOT / "examples" / "paper.toml",
                           ["time.end=0.05", f"pi.spline_order={args.order}", *ISSUE_GRID])
        for w in which:
            full_run(warm, w)
        for w in which:
            wall, ds = full_run(cfg, w)
            print(f"full run ({w}), case A, 10 t_p, {ds.attrs['n_steps']} steps: "
                  f"**{wall:.1f} s** ({ds.attrs['node_updates_per_s']:.3g} node updates/s over "
                  f"the steps; load {os.getloadavg()[0]:.1f})\n")
    p, step_fn = scipy_step_factory(cfg)
    p = step_fn(p, 0.0, dt)  # warm
    t0 = time.perf_counter()
    t = 0.0
    for _ in range(args.scipy_steps):
        p = step_fn(p, t, dt)
        t += dt
    ts = (time.perf_counter() - t0) / args.scipy_steps
    print(f"scipy map_coordinates version: {1e3 * ts:.1f} ms / step -> {1000 * ts:.0f} s "
          f"for 1000 steps (scaled from {args.scipy_steps}); engine one step "
          f"{1e3 * total:.2f} ms: **{ts / total:.0f}x**" +
          (f", full run {1000 * ts / wall:.0f}x" if wall else ""))
    print(f"\nload average at end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
