"""The chain PI approximates (MCS ``rkm``, F_s frozen over each gear step) against the
reference MCS: how far the time discretisation alone is from the SDE, at PI's step lengths.

    .venv/bin/python benchmarks/bench_chain.py [--case C] [--preset F2] [--dts 0.01,0.0025]
        [--samples 250000] [--ref-samples 1000000] [--ref-dt 0.0025] [--set KEY=VALUE ...]
        [--cache DIR]

For each chain step (``pi.dt``, in t_p) an ``rkm`` run of ``--samples`` paths is compared with
one ``reference`` run (``--ref-samples`` paths at ``--ref-dt``) on the same grid at the end
time: L1 of the x1 and x2 marginals and the sampling-noise L1 of each run
(:func:`gearpi.analysis.sampling_l1`). MCS results are cached by config
(``bench_pi_vs_mcs.cached_mcs``). PI cannot be closer to the reference than its chain is.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from bench_pi_vs_mcs import ROOT, cached_mcs


def main() -> None:
    from gearpi.analysis import l1_distance, sampling_l1
    from gearpi.config import load_config

    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default="C")
    ap.add_argument("--preset", default="F2")
    ap.add_argument("--dts", default="0.01,0.0025", help="chain steps, in t_p")
    ap.add_argument("--samples", type=int, default=250_000)
    ap.add_argument("--ref-samples", type=int, default=1_000_000)
    ap.add_argument("--ref-dt", type=float, default=0.0025)
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--cache", type=Path, default=ROOT / "out" / "bench-cache")
    args = ap.parse_args()
    base = [f"model.case={args.case!r}", f"noise.preset={args.preset!r}", *args.set]
    toml = ROOT / "examples" / "paper.toml"
    ref, _ = cached_mcs(load_config(toml, [*base, f"mcs.n_samples={args.ref_samples}",
                                           "mcs.scheme='reference'", f"mcs.dt={args.ref_dt}"]),
                        args.cache)
    print(f"load average at start: {os.getloadavg()[0]:.1f}")
    print("| chain dt (t_p) | samples | L1 x1 | L1 x2 | noise x1 (ref / rkm) | rkm s |")
    print("|---|---|---|---|---|---|")
    for dt in args.dts.split(","):
        rkm, t = cached_mcs(load_config(toml, [*base, f"mcs.n_samples={args.samples}",
                                               "mcs.scheme='rkm'", "mcs.seed=3",
                                               f"pi.dt={dt}"]), args.cache)
        l1 = {}
        for ax in ("x1", "x2"):
            x = ref[ax].values
            l1[ax] = l1_distance(ref[f"pdf_{ax}"].values[-1], rkm[f"pdf_{ax}"].values[-1], x)
        x = ref["x1"].values
        n_ref = sampling_l1(ref["pdf_x1"].values[-1], args.ref_samples, x)
        n_rkm = sampling_l1(rkm["pdf_x1"].values[-1], args.samples, x)
        print(f"| {dt} | {args.samples} | {l1['x1']:.4f} | {l1['x2']:.4f} | "
              f"{n_ref:.4f} / {n_rkm:.4f} | {t:.0f} |", flush=True)


if __name__ == "__main__":
    main()
