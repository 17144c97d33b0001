"""PI against Monte Carlo for the second-order filter presets (4D) and white noise (2D), 10 t_p.

    .venv/bin/python benchmarks/bench_pi_4d.py [--presets F_alpha1,...,F_beta3,white]
        [--grid 81,61,25,25 | default] [--case A] [--samples 1000000] [--mcs-dt 0.0025|default]
        [--end 10]
        [--filter-nodes 25,21,17] [--set section.key=value ...] [--cache DIR] [--json out.json]

Issue 5: case A with the second-order presets F_alpha1-3 (same width, PSD peaks at 0.5, 1,
1.5) and F_beta1-3 (same peak, widths differ) of ``gearpi.model.presets``, and the 2D white
noise system (``white``: ``noise.kind = "white"``, unit white noise), paper parameters
otherwise (``examples/paper.toml``). Per preset: the PI run on ``--grid`` (x1 in [-2, 3.5],
x2 in [-2, 2], the filter axes +-5 stationary std; ``--grid default``: gearpi's default grid
and box), an MCS ``"reference"`` run of
``--samples`` paths at ``--mcs-dt`` (t_p) on the same grid (histogram bins centred on the
nodes) and the distances of ``bench_pi_vs_mcs.distances`` at the end: L1 of the x1 and x2
marginals (PI node values, and PI bin averages), and the L1 the MCS sampling noise alone gives
(``gearpi.analysis.sampling_l1``). Target (issue 5): L1 <= 0.02 in x1 and x2.

``--filter-nodes N1,N2,...`` (with ``--grid default``): PI once per count, with ``N x N``
nodes on the filter plane (the (x1, x2) grid and every other setting at gearpi's defaults),
against the one reference run binned on the default grid (the x1 and x2 marginals count the
same samples whatever the filter plane's bins); a last column gives each run's L1 against the
first count's PI run (PI against PI: no sampling noise).

``--cache DIR`` keeps every result (``bench_pi_vs_mcs.cached_solve``, keyed by method and
full config), so a PI rerun (say with ``--set pi.adapt_box=true``) reuses the MCS runs. The
wall and CPU times printed are those of the runs that made the results.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from bench_pi_vs_mcs import cached_solve, distance_cells, distances
from gearpi.analysis import l1_distance

ROOT = Path(__file__).resolve().parents[1]
SECOND_ORDER = "F_alpha1,F_alpha2,F_alpha3,F_beta1,F_beta2,F_beta3"
#: the (x1, x2) box of the paper's grid (``gearpi.grid.resolve_grid`` defaults)
X1_BOX, X2_BOX = (-2.0, 3.5), (-2.0, 2.0)
#: target of issue 5 on the x1 and x2 marginals at 10 t_p
TARGET_L1 = 0.02


def grid_overrides(preset: str, n: list[int]) -> list[str]:
    """``[grid]`` overrides: (x1, x2) box with ``n[0], n[1]`` nodes; each filter axis +-5
    stationary std (``gearpi.grid.FILTER_HALF_WIDTH_STD``) with ``n[2], (n[3])`` nodes."""
    import numpy as np

    from gearpi.grid import FILTER_HALF_WIDTH_STD
    from gearpi.model.presets import filter_preset

    out = [f"grid.x1={{min={X1_BOX[0]}, max={X1_BOX[1]}, n={n[0]}}}",
           f"grid.x2={{min={X2_BOX[0]}, max={X2_BOX[1]}, n={n[1]}}}"]
    if preset != "white":
        std = np.sqrt(np.diag(filter_preset(preset).stationary_covariance()))
        half = std * FILTER_HALF_WIDTH_STD
        for name, s, k in zip(("x3", "x4")[:std.size], half, n[2:2 + std.size], strict=True):
            out.append(f"grid.{name}={{min={-float(s)!r}, max={float(s)!r}, n={k}}}")
    return out


def noise_overrides(preset: str) -> list[str]:
    if preset == "white":
        return ["noise.preset='none'", "noise.kind='white'"]
    return [f"noise.preset={preset!r}"]


def main() -> None:
    from gearpi.config import load_config

    ap = argparse.ArgumentParser()
    ap.add_argument("--presets", default=SECOND_ORDER + ",white")
    ap.add_argument("--grid", default="81,61,25,25",
                    help="nodes of x1, x2, x3, x4 on the fixed box, or 'default' (gearpi's "
                         "default grid)")
    ap.add_argument("--case", default="A")
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--mcs-dt", default="0.0025",
                    help="reference dt in t_p, or 'default' (the reference's own default "
                         "sub-step rule, graded in case C as PI's steps are)")
    ap.add_argument("--end", type=float, default=10.0, help="end time in t_p")
    ap.add_argument("--filter-nodes", default=None,
                    help="with --grid default: comma-separated node counts per filter axis, "
                         "one PI run each (PI against the first count's PI in a last column)")
    ap.add_argument("--set", action="append", default=[], help="extra PI config overrides")
    ap.add_argument("--cache", type=Path, default=ROOT / "out" / "bench-cache",
                    help="folder of results by config hash (reused when the config matches)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    n = None if args.grid == "default" else [int(v) for v in args.grid.split(",")]
    if args.filter_nodes is not None and n is not None:
        ap.error("--filter-nodes needs --grid default")
    filter_planes = ([None] if args.filter_nodes is None else
                     [int(v) for v in args.filter_nodes.split(",")])
    rows = []
    print(f"load average at start: {os.getloadavg()[0]:.1f}; PI overrides {args.set}\n",
          flush=True)
    print("| case | filter | grid | PI s | PI CPU s | MCS s | L1 x1 | L1 x2 | L1 x1 (bin avg) | "
          "L1 x2 (bin avg) | MCS noise x1 | MCS noise x2 | <= 0.02 |", flush=True)
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|", flush=True)
    for preset in args.presets.split(","):
        nn = None if n is None else n[:2] if preset == "white" else n
        grid = [] if nn is None else grid_overrides(preset, nn)
        base = [f"model.case={args.case!r}", *noise_overrides(preset),
                *grid, f"time.end={args.end}",
                f"mcs.n_samples={args.samples}", "mcs.scheme='reference'",
                *([] if args.mcs_dt == "default" else [f"mcs.dt={float(args.mcs_dt)}"])]
        mc, t_mc, _ = cached_solve(load_config(ROOT / "examples" / "paper.toml", base),
                                   args.cache, "mcs")
        first = None
        for plane in filter_planes:
            extra = [] if plane is None else [f"grid.x3={{n={plane}}}", f"grid.x4={{n={plane}}}"]
            cfg_pi = load_config(ROOT / "examples" / "paper.toml", [*base, *extra, *args.set])
            pi, t_pi, c_pi = cached_solve(cfg_pi, args.cache, "pi")
            row = {"case": args.case, "filter": preset, "grid": nn, "pi_s": t_pi,
                   "pi_cpu_s": c_pi, "mcs_s": t_mc, "samples": args.samples,
                   "pi_set": [*extra, *args.set], **distances(pi, mc, args.samples)}
            ok = max(row["l1_x1"], row["l1_x2"]) <= TARGET_L1
            first = pi if first is None else first
            vs_first = " / ".join(
                f"{l1_distance(pi[v].values[-1], first[v].values[-1], pi[ax].values):.4f}"
                for ax, v in (("x1", "pdf_x1"), ("x2", "pdf_x2")))
            row["l1_vs_first"] = vs_first
            rows.append(row)
            shape = pi.attrs["grid_shape"]
            print(f"| {args.case} | {preset} | {' x '.join(map(str, shape))} | {t_pi:.1f} | "
                  f"{c_pi:.1f} | {t_mc:.1f} | {distance_cells(row)} | "
                  f"{'yes' if ok else '**no**'} |" + (f" {vs_first} |" if plane else ""),
                  flush=True)
    print(f"\nload average at end: {os.getloadavg()[0]:.1f}", flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
