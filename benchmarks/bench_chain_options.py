"""The chain's options (issue 17): RK4 sub-steps per pullback, and case C chains that do not
freeze the load's phase over a step. Results cached in ``out/bench-cache``.

    .venv/bin/python benchmarks/bench_chain_options.py linear [--pi]
    .venv/bin/python benchmarks/bench_chain_options.py steps --case A --preset F2 \
        --runs 100x1,50x2,25x4,50x1 [--methods rkm,pi] [--samples 100000]
    .venv/bin/python benchmarks/bench_chain_options.py casec --preset F2 \
        --runs 400:frozen,200:matched \
        [--methods rkm,pi] [--samples 100000]

``linear``: the linear model (backlash off, case A, F2) at 10 t_p. The chain's exact moments
(:func:`gearpi.exact.chain_moments`) against the SDE's (:func:`gearpi.exact.gaussian_moments`)
for ``dt = t_p / n`` and ``m`` sub-steps: the splitting error, no sampling noise; with ``--pi``
also PI on its default grid, the L1 of its x1 and x2 marginals against the chain's own
Gaussian (the interpolation error) and against the exact one, with the wall time.

``steps``: case A/B/D with backlash at 10 t_p, each run ``n x m`` (``dt = t_p / n``, ``m``
sub-steps) by MCS ``rkm`` (the chain) and PI, all against gearpi's reference MCS at
``t_p / 1000`` (4e5 paths): the L1 of the x1 and x2 marginals, with the L1 that sampling alone
gives to the pair.

``casec``: case C at 10 t_p, each run ``n:chain`` (``dt = t_p / n``, ``[pi] chain``) by MCS
``rkm`` and PI against the independent oracle's finest cached run (benchmarks/bench_truth.py;
the oracle at t_p/1000 for F1 and F2, t_p/2000 for F3), bin for bin on the default grid.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from bench_pi_vs_mcs import ROOT, cached_solve
from bench_truth import ALPHA, axis_spec, cached_oracle, load

sys.path.insert(0, str(ROOT / "tests"))
import independent_mcs as oracle  # noqa: E402

CACHE = ROOT / "out" / "bench-cache"
#: the oracle runs of BENCHMARKS.md "Case C against an independent oracle" (the finest step)
ORACLE = {"F1": (200_000, [500, 1000]), "F2": (400_000, [500, 1000]),
          "F3": (200_000, [1000, 2000])}


def _l1(p, q, h):
    return float(np.abs(np.asarray(p) - np.asarray(q)).sum() * h)


def linear(args) -> None:
    from gearpi.exact import chain_moments, gaussian_marginal_pdf, gaussian_moments
    from gearpi.schedule import fixed_schedule

    base = ["model.backlash.enabled=false", "model.case='A'", "noise.preset='F2'",
            "time.end=10", "time.save=[10]"]
    print("| dt | m | interpolations | rel. err Var x1 | rel. err Var x2 | err mean x1 |"
          + (" PI L1 x1 vs chain | x2 | PI L1 x1 vs exact | x2 | PI wall s |" if args.pi else ""))
    print("|---|---|---|---|---|---|" + ("---|---|---|---|---|" if args.pi else ""))
    for run in args.runs.split(","):
        n, m = (int(v) for v in run.split("x"))
        cfg = load("A", "F2", *base[1:], "model.backlash.enabled=false", f"pi.dt={1 / n}",
                   f"pi.substeps={m}")
        st = fixed_schedule(cfg)
        mc, Pc = chain_moments(cfg, st)
        me, Pe = gaussian_moments(cfg, [st[-1]])
        row = (f"| t_p/{n} | {m} | {st.size - 1} | {Pc[-1][0, 0] / Pe[0][0, 0] - 1:+.2e} | "
               f"{Pc[-1][1, 1] / Pe[0][1, 1] - 1:+.2e} | {mc[-1][0] - me[0][0]:+.1e} |")
        if args.pi:
            ds, wall, _ = cached_solve(cfg, args.cache, "pi")
            out = []
            for mom, P in ((mc[-1], Pc[-1]), (me[0], Pe[0])):
                for a, ax in enumerate(("x1", "x2")):
                    x = ds[ax].values
                    exact = gaussian_marginal_pdf(mom[a], P[a, a], x)
                    out.append(_l1(ds[f"pdf_{ax}"].values[-1], exact, x[1] - x[0]))
            row += " " + " | ".join(f"{v:.2e}" for v in out) + f" | {wall:.0f} |"
        print(row, flush=True)


def _row(name, ds, truth, n_truth, n, h, wall):
    out = []
    for ax in ("x1", "x2"):
        p = ds[f"pdf_{ax}"].values[-1]
        out += [oracle.l1(truth[f"pdf_{ax}"][-1], p, h[ax]),
                oracle.l1_noise(truth[f"pdf_{ax}"][-1], n_truth, h[ax], n)]
    print(f"| {name} | {out[0]:.4f} | {out[2]:.4f} | {out[1]:.4f} | {out[3]:.4f} | {wall:.0f} |",
          flush=True)


def steps(args) -> None:
    over = list(args.overrides)
    ref_cfg = load(args.case, args.preset, *over, "mcs.scheme='reference'", "mcs.dt=0.001",
                   f"mcs.n_samples={args.ref_samples}", "mcs.seed=5")
    ref, wall, _ = cached_solve(ref_cfg, args.cache, "mcs")
    truth = {f"pdf_{ax}": ref[f"pdf_{ax}"].values for ax in ("x1", "x2")}
    h = {ax: float(ref[ax].values[1] - ref[ax].values[0]) for ax in ("x1", "x2")}
    print(f"case {args.case}-{args.preset} at 10 t_p, against the reference MCS at t_p/1000 "
          f"({args.ref_samples} paths, {wall:.0f} s)\n")
    print("| run | L1 x1 | L1 x2 | noise x1 | noise x2 | wall s |\n|---|---|---|---|---|---|")
    for run in args.runs.split(","):
        n, m = (int(v) for v in run.split("x"))
        for meth in args.methods.split(","):
            cfg = load(args.case, args.preset, *over, f"pi.dt={1 / n}", f"pi.substeps={m}",
                       "mcs.scheme='rkm'", f"mcs.n_samples={args.samples}", "mcs.seed=17")
            ds, wall, _ = cached_solve(cfg, args.cache, "mcs" if meth == "rkm" else "pi")
            _row(f"{meth} t_p/{n} m={m}", ds, truth, args.ref_samples,
                 args.samples if meth == "rkm" else None, h, wall)


def casec(args) -> None:
    over = list(args.overrides)
    cfg0 = load("C", args.preset, *over)
    from gearpi.grid import resolve_grid

    grid = resolve_grid(cfg0)
    gm = cfg0.gear()
    model = {"zeta": gm.zeta, "F_m": gm.F_m, "F_ah": gm.F_ah, "Omega_h": gm.Omega_h,
             "lam": gm.noise_intensity, "mean": list(cfg0.initial.mean),
             "std": list(cfg0.initial.std), "alpha": ALPHA[args.preset]}
    n_o, st = ORACLE[args.preset]
    t0 = time.perf_counter()
    if not args.make_oracle:  # the oracle's runs take 5-11 min each: only from the cache
        import bench_truth

        def refuse(*a, **k):
            raise SystemExit("the oracle run is not in the cache; --make-oracle runs it")
        bench_truth.oracle = type("NoOracle", (), {"simulate": staticmethod(refuse)})
    truth = cached_oracle(args.cache, case="C", n_paths=n_o, n_per_period=st[-1],
                          save_periods=[1, 5, 10], seed=101 + len(st) - 1,
                          x1=axis_spec(grid["x1"]), x2=axis_spec(grid["x2"]), **model)
    h = {ax: float(truth[ax][1] - truth[ax][0]) for ax in ("x1", "x2")}
    print(f"case C-{args.preset} at 10 t_p against the oracle ({n_o} paths at t_p/{st[-1]}; "
          f"{time.perf_counter() - t0:.0f} s to load or make)\n")
    print("| run | L1 x1 | L1 x2 | noise x1 | noise x2 | wall s |\n|---|---|---|---|---|---|")
    for run in args.runs.split(","):
        n, chain = run.split(":")
        for meth in args.methods.split(","):
            cfg = load("C", args.preset, *over, f"pi.dt={1 / int(n)}", f"pi.chain='{chain}'",
                       "mcs.scheme='rkm'", f"mcs.n_samples={args.samples}", "mcs.seed=17")
            ds, wall, _ = cached_solve(cfg, args.cache, "mcs" if meth == "rkm" else "pi")
            assert np.allclose(ds.x1.values, truth["x1"])
            _row(f"{meth} t_p/{n} {chain}", ds, truth, n_o,
                 args.samples if meth == "rkm" else None, h, wall)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("study", choices=("linear", "steps", "casec"))
    ap.add_argument("--case", default="A")
    ap.add_argument("--preset", default="F2")
    ap.add_argument("--runs", default="100x1,50x1,50x2,25x1,25x4")
    ap.add_argument("--methods", default="rkm,pi")
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--ref-samples", type=int, default=400_000)
    ap.add_argument("--pi", action="store_true")
    ap.add_argument("--make-oracle", action="store_true")
    ap.add_argument("--set", action="append", default=[], dest="overrides")
    ap.add_argument("--cache", type=Path, default=CACHE)
    args = ap.parse_args()
    np.seterr(all="ignore")
    {"linear": linear, "steps": steps, "casec": casec}[args.study](args)


if __name__ == "__main__":
    main()
