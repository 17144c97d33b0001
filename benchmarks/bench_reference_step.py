"""The reference scheme's step error, by coupling (:mod:`gearpi.mcs.step_bias`).

    .venv/bin/python benchmarks/bench_reference_step.py [--runs A-F2 D-F3 ...] [--n 100000]
        [--fine 1000] [--multiples 2 4 8 | --graded] [--end 10]

For each run (the paper's gear pair, ``examples/paper.toml``, case and filter preset), one
ensemble of the reference scheme at ``t_p / fine`` drives coarse ensembles at ``multiple``
times the step with its own noise, to ``--end`` mesh periods (saves at 1, 5 and the end).
Prints per run and coarse step: the L1 distance of the x1 and x2 marginals (on the run's
default PI grid's bins) from the fine ensemble's, beside the L1 the coupled pair shows with
no step error (``l1_coupled_noise``: a distance near it bounds the step error by it), the
L1 two independent ensembles of this size show (what a comparison without coupling could
resolve), the fraction of paths in another x1 bin, P(x1 < -1) and the back-side impacts per
path (down-crossings of x1 = -1, counted between sub-step ends) coarse against fine.
``--graded``: the one coarse run is the run's default reference schedule (case C: graded as
PI's steps are, :func:`gearpi.problem.reference_step_at`), on the fine one's nodes.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def run(case: str, preset: str, n: int, fine: int, multiples: list[int], end: float,
        graded: bool = False) -> dict:
    """The coupled ensembles of one run and its wall time."""
    import numba as nb

    from gearpi.analysis import sampling_l1
    from gearpi.config import load_config
    from gearpi.grid import resolve_grid
    from gearpi.mcs.engine import step_times_for
    from gearpi.mcs.step_bias import reference_step_bias
    from gearpi.problem import Problem

    saves = sorted({s for s in (1.0, 5.0, end) if s <= end})
    chunk = max(1000, -(-n // (4 * nb.get_num_threads())))  # 4 chunks a thread: balance
    over = [f'model.case="{case}"', f'noise.preset="{preset}"', f"time.end={end}",
            f"time.save={saves}", 'mcs.scheme="reference"', f"mcs.chunk_size={chunk}"]
    cfg = load_config(ROOT / "examples" / "paper.toml", [*over, f"mcs.dt={1.0 / fine}"])
    coarse = None
    if graded:  # the default reference schedule
        coarse = [step_times_for(Problem.from_config(
            load_config(ROOT / "examples" / "paper.toml", over)))[0]]
    t0 = time.perf_counter()
    out = reference_step_bias(cfg, () if graded else multiples, n_samples=n, coarse=coarse)
    out["wall"] = time.perf_counter() - t0
    out["t_p"] = float(out["dt"][0] * fine)
    grid = resolve_grid(cfg)
    # what two independent ensembles of n paths would differ by: their sampling noise
    out["l1_pair_noise"] = np.array([[
        sampling_l1(out["hist"][0, s, a, :grid[ax].n] / (n * grid[ax].h), n, grid[ax].nodes,
                    n_other=n) for a, ax in enumerate(("x1", "x2"))]
        for s in range(out["save"].size)])
    return out


def table(name: str, r: dict, fine: int, multiples: list[int]) -> str:
    """Markdown rows of one run: one per save time and coarse step."""
    rows = []
    n = r["n"]
    if not multiples:  # --graded: one coarse run, the default schedule
        multiples = ["graded"]
    for s, t in enumerate(r["save"]):
        tp = t / r["t_p"]
        for j, k in enumerate(multiples):
            l1, fl, pair = r["l1"][j, s], r["l1_coupled_noise"][j, s], r["l1_pair_noise"][s]
            b_f, b_c = r["below"][0, s] / n, r["below"][j + 1, s] / n
            rows.append(
                f"| {name} | {tp:g} | {_step(fine, k)} | {l1[0]:.4f} / {fl[0]:.4f} | "
                f"{l1[1]:.4f} / {fl[1]:.4f} | {pair[0]:.4f} / {pair[1]:.4f} | "
                f"{100 * r['flipped'][j, s, 0]:.2f} | {b_f:.5f} / {b_c:.5f} |")
    cr = r["crossings"] / n
    imp = " ".join(f"{_step(fine, k)}: {cr[j + 1, 0]:.5f} "
                   f"({100 * (cr[j + 1, 0] / cr[0, 0] - 1):+.2f} %)"
                   for j, k in enumerate(multiples))
    rows.append(f"| {name} | back-side impacts per path to the end | t_p/{fine}: {cr[0, 0]:.5f} "
                f"| {imp} | | | | |")
    return "\n".join(rows)


def _step(fine: int, k) -> str:
    """A coarse run's name: its step, or the default schedule's."""
    return "default (graded)" if k == "graded" else f"t_p/{fine // k}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", nargs="+", default=["A-F2", "A-F3", "B-F3", "D-F2", "D-F3"])
    ap.add_argument("--n", type=int, default=100_000, help="fine paths per run")
    ap.add_argument("--fine", type=int, default=1000, help="fine sub-step: t_p / FINE")
    ap.add_argument("--multiples", type=int, nargs="+", default=[2, 4, 8])
    ap.add_argument("--end", type=float, default=10.0, help="mesh periods")
    ap.add_argument("--graded", action="store_true",
                    help="the coarse run: the default reference schedule (graded in case C)")
    args = ap.parse_args()
    if args.graded:
        args.multiples = []
    import numba as nb

    what = "the default (graded)" if args.graded else f"x{args.multiples}"
    print(f"reference scheme, fine t_p/{args.fine}, coarse {what}, {args.n} paths, "
          f"{args.end:g} t_p, {nb.get_num_threads()} threads, load {os.getloadavg()[0]:.1f}\n")
    print("| run | t / t_p | coarse step | L1 x1 coupled / no-error level | L1 x2 coupled / "
          "no-error level | L1 x1 / x2 of two independent runs | paths in another x1 bin % | "
          "P(x1 < -1) fine / coarse |")
    print("|---|---|---|---|---|---|---|---|")
    for name in args.runs:
        case, preset = name.split("-", 1)
        r = run(case, preset, args.n, args.fine, args.multiples, args.end, args.graded)
        print(table(name, r, args.fine, args.multiples), flush=True)
        print(f"<!-- {name}: {r['wall']:.1f} s, load {os.getloadavg()[0]:.1f} -->", flush=True)


if __name__ == "__main__":
    main()
