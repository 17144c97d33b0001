"""gearpi's MCS and PI against an independent Monte Carlo oracle (issue 20), bin for bin.

    .venv/bin/python benchmarks/bench_truth.py [--case C] [--preset F2] [--oracle-n 400000]
        [--oracle-steps 1000,2000] [--samples 100000] [--methods reference,rkm,pi]
        [--set KEY=VALUE ...] [--rebin] [--rebin-n 200000] [--cache DIR]

The oracle (``tests/independent_mcs.py``) shares nothing with gearpi but the equations: the
filter sampled exactly at every RK4 stage time, steps of ``t_p / n`` meeting the stiffness
switches. It is run at the steps ``--oracle-steps`` (per mesh period; the finest is the truth,
the others show it converged in its own step), with its x1 and x2 histograms on the bins of
gearpi's DEFAULT grid for the case (resolved from ``examples/paper.toml`` and ``--set``), so
gearpi's results on their default grid compare bin for bin: no re-binning. Each gearpi method
runs at its defaults (``--samples`` paths for MCS). Prints, at 1, 5 and 10 t_p, the L1 of the
x1 and x2 marginals of each run against the finest oracle and the L1 that the sampling noise
of the pair alone gives.

``--rebin``: also the x1 L1 of each gearpi run re-binned (exact cell overlap, the density
constant on each cell) onto 120 bins of width 0.05 on [-2.5, 3.5] against an oracle histogram
on those bins: the comparison that made gearpi look wrong in case C (the 10 t_p marginal has a
spike narrower than both cells).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np

from bench_pi_vs_mcs import ROOT, cached_solve

sys.path.insert(0, str(ROOT / "tests"))
import independent_mcs as oracle  # noqa: E402

SAVES = (1, 5, 10)
ALPHA = {"F1": 0.2, "F2": 1.0, "F3": 5.0}
REBIN = (-2.475, 3.475, 120)


def load(case, preset, *overrides):
    from gearpi.config import load_config

    save = "[" + ",".join(map(str, SAVES)) + "]"
    return load_config(ROOT / "examples" / "paper.toml",
                       [f"model.case='{case}'", f"noise.preset='{preset}'", "time.end=10",
                        f"time.save={save}", *overrides])


def axis_spec(ax) -> tuple[float, float, int]:
    return float(ax.nodes[0]), float(ax.nodes[-1]), int(ax.n)


def cached_oracle(folder: Path, **kw) -> dict:
    key = hashlib.sha1(json.dumps(kw, sort_keys=True).encode()).hexdigest()[:16]
    path = folder / f"oracle-{key}.npz"
    if path.exists():
        with np.load(path) as f:
            return {k: f[k] for k in f.files}
    t0 = time.perf_counter()
    res = oracle.simulate(**kw)
    res["wall_s"] = np.array(time.perf_counter() - t0)
    folder.mkdir(parents=True, exist_ok=True)
    np.savez(path, **{k: np.asarray(v) for k, v in res.items()})
    return res


def rebin(p, nodes, spec):
    """Cell-overlap re-binning of a density on cells centred on ``nodes`` onto the cells of
    ``spec`` = (first node, last node, n)."""
    h = nodes[1] - nodes[0]
    edges = np.concatenate([nodes - h / 2, [nodes[-1] + h / 2]])
    cdf = np.concatenate([[0.0], np.cumsum(p * h)])
    new = np.linspace(*spec[:2], spec[2])
    w = new[1] - new[0]
    new_edges = np.concatenate([new - w / 2, [new[-1] + w / 2]])
    return np.diff(np.interp(new_edges, edges, cdf)) / w


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", default="C")
    ap.add_argument("--preset", default="F2")
    ap.add_argument("--oracle-n", type=int, default=400_000)
    ap.add_argument("--oracle-steps", default="1000,2000")
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--methods", default="reference,rkm,pi")
    ap.add_argument("--set", action="append", default=[], dest="overrides")
    ap.add_argument("--rebin", action="store_true")
    ap.add_argument("--rebin-n", type=int, default=200_000)
    ap.add_argument("--cache", type=Path, default=ROOT / "out" / "bench-cache")
    args = ap.parse_args()
    np.seterr(all="ignore")
    from gearpi.grid import resolve_grid

    cfg = load(args.case, args.preset, *args.overrides)
    grid = resolve_grid(cfg)
    x1, x2 = axis_spec(grid["x1"]), axis_spec(grid["x2"])
    gm = cfg.gear()
    model = {"zeta": gm.zeta, "F_m": gm.F_m, "F_ah": gm.F_ah, "Omega_h": gm.Omega_h,
             "lam": gm.noise_intensity, "mean": list(cfg.initial.mean),
             "std": list(cfg.initial.std), "alpha": ALPHA[args.preset]}
    steps = [int(s) for s in args.oracle_steps.split(",")]
    orc = {}
    for k, n_pp in enumerate(steps):
        orc[n_pp] = cached_oracle(args.cache, case=args.case, n_paths=args.oracle_n,
                                  n_per_period=n_pp, save_periods=list(SAVES), seed=101 + k,
                                  x1=x1, x2=x2, **model)
        if args.rebin and n_pp == steps[-1]:
            orc[f"rebin{n_pp}"] = cached_oracle(
                args.cache, case=args.case, n_paths=args.rebin_n, n_per_period=n_pp,
                save_periods=list(SAVES), seed=201 + k, x1=REBIN, x2=x2, **model)
    truth = orc[steps[-1]]
    h = {ax: float(truth[ax][1] - truth[ax][0]) for ax in ("x1", "x2")}
    print(f"case {args.case}, {args.preset}, default grid x1 {x1}, x2 {x2}; oracle "
          f"{args.oracle_n} paths at t_p/{steps[-1]} "
          f"({float(truth['wall_s']):.0f} s); gearpi MCS {args.samples} paths\n")
    print("| run | t / t_p | L1 x1 | L1 x2 | noise x1 | noise x2 | mean x1 | var x1 | wall s |")
    print("|---|---|---|---|---|---|---|---|---|")

    def row(name, pdf1, pdf2, n, wall, s, mean=None, var=None):
        l1 = [oracle.l1(truth[f"pdf_{ax}"][s], p, h[ax]) for ax, p in (("x1", pdf1), ("x2", pdf2))]
        nz = [oracle.l1_noise(truth[f"pdf_{ax}"][s], args.oracle_n, h[ax], n)
              for ax in ("x1", "x2")]
        mv = "" if mean is None else f"{mean:.4f} | {var:.4f}"
        print(f"| {name} | {SAVES[s]} | {l1[0]:.4f} | {l1[1]:.4f} | {nz[0]:.4f} | {nz[1]:.4f} | "
              f"{mv or ' | '} | {wall:.0f} |", flush=True)

    for n_pp in steps:
        r = orc[n_pp]
        for s in range(len(SAVES)):
            n_other = args.oracle_n if n_pp != steps[-1] else None
            row(f"oracle t_p/{n_pp}", r["pdf_x1"][s], r["pdf_x2"][s], n_other,
                float(r["wall_s"]), s, r["mean_x1"][s], r["var_x1"][s])
    runs = {}
    for m in args.methods.split(","):
        if m == "pi":
            ds, wall, _ = cached_solve(cfg, args.cache, "pi")
            n = None
        else:
            c = load(args.case, args.preset, *args.overrides, f"mcs.scheme='{m}'",
                     f"mcs.n_samples={args.samples}", "mcs.seed=17")
            ds, wall, _ = cached_solve(c, args.cache, "mcs")
            n = args.samples
        runs[m] = (ds, n)
        assert np.allclose(ds.x1.values, truth["x1"]) and np.allclose(ds.x2.values, truth["x2"])
        for s in range(len(SAVES)):
            row(f"gearpi {m}", ds.pdf_x1.values[s], ds.pdf_x2.values[s], n, wall, s)
    if args.rebin:
        ref = orc[f"rebin{steps[-1]}"]
        w = (REBIN[1] - REBIN[0]) / (REBIN[2] - 1)
        print(f"\nre-binned onto {REBIN[2]} bins of width {w:.3f} (x1), against the oracle "
              "histogram on those bins\n\n| run | t / t_p | L1 x1 | noise x1 |\n|---|---|---|---|")
        for m, (ds, n) in runs.items():
            for s in range(len(SAVES)):
                p = rebin(ds.pdf_x1.values[s], ds.x1.values, REBIN)
                print(f"| gearpi {m} | {SAVES[s]} | {oracle.l1(ref['pdf_x1'][s], p, w):.4f} | "
                      f"{oracle.l1_noise(ref['pdf_x1'][s], args.rebin_n, w, n):.4f} |")


if __name__ == "__main__":
    main()
