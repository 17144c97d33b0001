"""PI's step: how far a longer fixed step moves PI's answer, and what it saves (issue 17).

    .venv/bin/python benchmarks/bench_pi_step.py [--runs A:F1 A:F2 ... D:F3] [--end 10]
        [--factor 2 | --defaults] [--samples 1000000] [--set KEY=VALUE ...]
        [--long-set KEY=VALUE ...] [--cache DIR] [--json FILE]
    .venv/bin/python benchmarks/bench_pi_step.py --chain [--presets F1 F2 ...]
        [--steps 100 50 33 25] [--chains frozen matched] [--case A]

``--chain``: the chain's own error on the linear model (backlash off, case A), no PI: its
exact moments (:func:`gearpi.exact.chain_moments`) at ``t_p / n`` against the SDE's
(:func:`gearpi.exact.gaussian_moments`), as the L1 distance of the Gaussian x1 and x2
marginals at 1, 5 and 10 t_p.

For each ``CASE:PRESET`` of ``examples/paper.toml``: PI at t_p/100 (``pi.dt = 0.01``, the
former default step) on its default grid, then PI on the same grid with the step ``--factor``
times longer (and ``--long-set``'s overrides, e.g. ``pi.substeps=2``: RK4 sub-steps per
pullback); with ``--defaults`` the second run is PI at gearpi's current defaults instead
(whose grid may differ: case D's x3 rule follows the step). Both are cached by config in
``--cache`` (:func:`bench_pi_vs_mcs.cached_solve`), so a run is computed once.

Printed per run: the grid, both wall times and their ratio, and the L1 distance between the
two runs' x1 and x2 marginals at the end (PI against PI: no sampling noise). By the triangle
inequality PI's L1 to the truth at the longer step is at most its L1 at the default step plus
that distance. Where gearpi's reference MCS of ``--samples`` paths is already in the cache
(``bench_pi_vs_mcs.py`` made it), both runs' L1 against it is printed too, with its sampling
noise; it is not computed here.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from bench_pi_vs_mcs import ROOT, cached_solve, distances, read_cached_run
from gearpi.analysis import l1_distance


def chain_table(presets: list[str], steps: list[int], chains: list[str] = ("frozen",),
                case: str = "A") -> None:
    """Print the chain's L1 error on the linear model per preset, step and ``[pi] chain``
    (``--chain``)."""
    from gearpi.config import load_config
    from gearpi.exact import chain_moments, gaussian_marginal_pdf, gaussian_moments
    from gearpi.schedule import fixed_schedule

    print(f"case {case}", flush=True)
    print("| preset | dt | chain | L1 x1 at 1 / 5 / 10 t_p | L1 x2 at 1 / 5 / 10 t_p |",
          flush=True)
    print("|---|---|---|---|---|", flush=True)
    for preset, n, chain in ((p, n, c) for p in presets for n in steps for c in chains):
        cfg = load_config(ROOT / "examples" / "paper.toml", [
            f"model.case={case!r}", "model.backlash.enabled=false",
            f"noise.preset={preset!r}", "time.end=10", "time.save=[1, 5, 10]",
            f"pi.dt={1 / n!r}", f"pi.chain={chain!r}"])
        st = fixed_schedule(cfg)
        mc, pc = chain_moments(cfg, st)
        out = {0: [], 1: []}
        for period in (1, 5, 10):
            k = int(np.argmin(np.abs(st - st[-1] * period / 10)))
            me, pe = gaussian_moments(cfg, [st[k]])
            for a in (0, 1):
                x = me[0][a] + np.linspace(-8, 8, 4001) * np.sqrt(pe[0][a, a])
                p = gaussian_marginal_pdf(mc[k][a], pc[k][a, a], x)
                q = gaussian_marginal_pdf(me[0][a], pe[0][a, a], x)
                out[a].append(l1_distance(p, q, x))
        print(f"| {preset} | t_p/{n} | {chain} | " + " / ".join(f"{v:.1e}" for v in out[0])
              + " | "
              + " / ".join(f"{v:.1e}" for v in out[1]) + " |", flush=True)


def main() -> None:
    from gearpi.config import load_config
    from gearpi.grid import resolve_grid

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", nargs="+", default=["A:F2"])
    ap.add_argument("--end", type=float, default=10.0, help="end time (t_p)")
    ap.add_argument("--factor", type=float, default=2.0, help="the longer step / t_p/100")
    ap.add_argument("--defaults", action="store_true",
                    help="the second run at gearpi's defaults, not the same grid")
    ap.add_argument("--samples", type=int, default=1_000_000, help="the cached reference's")
    ap.add_argument("--set", action="append", default=[], help="overrides for both runs")
    ap.add_argument("--long-set", action="append", default=[],
                    help="overrides for the longer-step run only (e.g. pi.substeps=2)")
    ap.add_argument("--cache", type=Path, default=ROOT / "out" / "bench-cache")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--chain", action="store_true", help="the chain's linear error table")
    ap.add_argument("--presets", nargs="+", default=["F1", "F2", "F3", "F_alpha1", "F_alpha2",
                                                     "F_alpha3", "F_beta1", "F_beta2",
                                                     "F_beta3"])
    ap.add_argument("--steps", nargs="+", type=int, default=[100, 50, 33, 25])
    ap.add_argument("--chains", nargs="+", default=["frozen"],
                    help="--chain: the [pi] chain values to tabulate (e.g. frozen matched)")
    ap.add_argument("--case", default="A", help="--chain: the loading case (A or B)")
    args = ap.parse_args()
    if args.chain:
        chain_table(args.presets, args.steps, args.chains, args.case)
        return
    toml = ROOT / "examples" / "paper.toml"
    print(f"# load average at start: {os.getloadavg()[0]:.1f}; "
          f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}", flush=True)
    print("| case | filter | grid | dt / t_p | PI s | long dt / t_p | PI s | time ratio | "
          "PI vs PI x1 | x2 | ref L1 x1 (bin avg) default | long | ref noise x1 | "
          "ref L1 x2 default | long | ref noise x2 |", flush=True)
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|", flush=True)
    rows = []
    for spec in args.runs:
        case, preset = spec.split(":")
        base = [f"model.case={case!r}", f"noise.preset={preset!r}",
                f"mcs.n_samples={args.samples}", "mcs.scheme='reference'", *args.set]
        if args.end != 10.0:
            base += [f"time.end={args.end}", f"time.save=[{args.end}]"]
        second = base
        base = [*base, "pi.dt=0.01"]
        cfg = load_config(toml, base)
        ref = read_cached_run(cfg, args.cache, "mcs")  # made by bench_pi_vs_mcs.py, if at all
        pi, wall, _ = cached_solve(cfg, args.cache, "pi")
        # the same grid (the default run's axes), the step longer
        grid = [f"grid.{a.name}={{min={float(a.min)!r}, max={float(a.max)!r}, n={a.n}}}"
                for a in resolve_grid(cfg).axes]
        dt = cfg.pi.dt
        cfg_long = load_config(toml, second if args.defaults
                               else [*base, *grid, f"pi.dt={dt * args.factor}",
                                     *args.long_set])
        pil, wall_l, _ = cached_solve(cfg_long, args.cache, "pi")
        row = {"case": case, "filter": preset, "grid": [int(v) for v in pi.attrs["grid_shape"]],
               "grid_long": [int(v) for v in pil.attrs["grid_shape"]],
               "dt_tp": dt, "pi_s": wall, "dt_long_tp": cfg_long.pi.dt, "pi_long_s": wall_l}
        for ax in ("x1", "x2"):
            x, p, q = pi[ax].values, pi[f"pdf_{ax}"].values[-1], pil[f"pdf_{ax}"].values[-1]
            if pil[ax].size != x.size or not np.allclose(pil[ax].values, x):
                q = np.interp(x, pil[ax].values, q, left=0.0, right=0.0)  # another grid
            row[f"pi_vs_pi_{ax}"] = l1_distance(p, q, x)
        if ref is not None:
            d0, d1 = distances(pi, ref, args.samples), distances(pil, ref, args.samples)
            row.update(ref_x1=d0["l1_bin_x1"], ref_long_x1=d1["l1_bin_x1"],
                       ref_noise_x1=d0["noise_x1"], ref_x2=d0["l1_bin_x2"],
                       ref_long_x2=d1["l1_bin_x2"], ref_noise_x2=d0["noise_x2"])
        rows.append(row)
        refc = " | ".join(f"{row[k]:.4f}" if k in row else "-" for k in
                          ("ref_x1", "ref_long_x1", "ref_noise_x1", "ref_x2", "ref_long_x2",
                           "ref_noise_x2"))
        grids = " x ".join(map(str, row["grid"]))
        if row["grid_long"] != row["grid"]:
            grids += f" (then {' x '.join(map(str, row['grid_long']))})"
        print(f"| {case} | {preset} | {grids} | {dt:g} | "
              f"{wall:.1f} | {cfg_long.pi.dt:g} | {wall_l:.1f} | {wall / wall_l:.2f} | "
              f"{row['pi_vs_pi_x1']:.4f} | {row['pi_vs_pi_x2']:.4f} | {refc} |", flush=True)
    print(f"# load average at end: {os.getloadavg()[0]:.1f}", flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
