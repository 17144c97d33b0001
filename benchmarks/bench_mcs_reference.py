"""The reference MCS's speed: gearpi's reference scheme now against gearpi at an earlier commit.

    .venv/bin/python benchmarks/bench_mcs_reference.py [--before REV] [--rounds 3] [--quick]

The reference scheme (``[mcs] scheme = "reference"``) is what every PI accuracy figure is
measured against: 1e6 paths at ``t_p/1000`` to 10 t_p, 1e10 sample-steps a run, so it sets the
wall time of the full paper set. This script times ``solve_mcs`` with it, histograms and counts
of the result contract included, on the paper's gear pair: cases A, C and D with filter F2
(3D) and case A with F_alpha2 (4D), ``2**18`` paths at ``t_p/1000`` over one mesh period,
compilation excluded (a warm-up run first).

``--before REV`` (default ``HEAD``) checks REV out into a temporary git worktree and times its
gearpi in the same way; the two are run alternately, ``--rounds`` times each, in subprocesses
on the same machine, and the best of each is reported with the ratio, and whether the two
gave the same mean of x1 at the end (bit for bit, where the change is a pure speed-up).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

RUNS = (("A", "F2"), ("C", "F2"), ("D", "F2"), ("A", "F_alpha2"))
PERIODS = 1.0
DT = 0.001  # the reference's default sub-step, t_p/1000


def measure(n: int) -> list[dict]:
    """Time each run of :data:`RUNS` with the gearpi importable here (one process)."""
    import numba as nb

    from gearpi.config import load_config
    from gearpi.mcs import solve_mcs

    out = []
    for case, preset in RUNS:
        cfg = load_config(ROOT / "examples" / "paper.toml", [
            f'model.case="{case}"', f'noise.preset="{preset}"', f"time.end={PERIODS}",
            'mcs.scheme="reference"', f"mcs.dt={DT}", f"mcs.n_samples={n}"])
        solve_mcs(cfg.model_copy(update={"mcs": cfg.mcs.model_copy(  # warm-up: compilation
            update={"n_samples": 1000})}), progress=False)
        t0 = time.perf_counter()
        ds = solve_mcs(cfg, progress=False)
        wall = time.perf_counter() - t0
        steps = int(ds.attrs["n_steps"])
        out.append({"run": f"{case}-{preset}", "n": n, "steps": steps, "wall": wall,
                    "rate": n * steps / wall, "mean_x1": float(ds["state_mean"].values[-1, 0]),
                    "threads": nb.get_num_threads()})
    return out


def _child(src: Path, n: int) -> list[dict]:
    env = dict(os.environ, PYTHONPATH=str(src))
    res = subprocess.run([sys.executable, __file__, "--child", str(n)], env=env, check=True,
                         capture_output=True, text=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", default="HEAD", help="the git revision to compare with")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="2**17 paths (two chunks)")
    ap.add_argument("--child", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(measure(args.child)))
        return
    n = 2**17 if args.quick else 2**18
    with tempfile.TemporaryDirectory() as tmp:
        wt = Path(tmp) / "before"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(wt),
                        args.before], check=True, capture_output=True)
        try:
            best: dict[str, dict[str, dict]] = {"before": {}, "now": {}}
            for _ in range(args.rounds):
                for label, src in (("before", wt / "src"), ("now", ROOT / "src")):
                    for r in _child(src, n):
                        b = best[label].get(r["run"])
                        if b is None or r["wall"] < b["wall"]:
                            best[label][r["run"]] = r
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(wt)],
                           check=False, capture_output=True)
    load = os.getloadavg()[0]
    print(f"reference scheme, {n} paths, t_p/{round(1 / DT)}, {PERIODS:g} t_p, best of "
          f"{args.rounds} (alternating), {best['now'][RUNS[0][0] + '-' + RUNS[0][1]]['threads']}"
          f" threads, load average at end {load:.1f}; before = {args.before}\n")
    print("| run | before s | now s | before sample-steps/s | now sample-steps/s | speed-up | "
          "same mean x1 |")
    print("|---|---:|---:|---:|---:|---:|---|")
    for case, preset in RUNS:
        key = f"{case}-{preset}"
        b, w = best["before"][key], best["now"][key]
        same = "bit for bit" if b["mean_x1"] == w["mean_x1"] else (
            f"{b['mean_x1']:.6g} / {w['mean_x1']:.6g}")
        print(f"| {key} | {b['wall']:.2f} | {w['wall']:.2f} | {b['rate']:.3g} | "
              f"{w['rate']:.3g} | {b['wall'] / w['wall']:.2f}x | {same} |")


if __name__ == "__main__":
    main()
