"""Tail measures of the paper's cases at 10 t_p where PI should beat MCS (issue 17): the
back-side impact probability P(x1 < -1) and the 0.01 % / 99.99 % quantiles of x1, PI at its
defaults against gearpi's reference MCS with enough paths to resolve them.

    .venv/bin/python benchmarks/bench_tails_paper.py [--case A] [--filter F2]
        [--samples 10000000] [--seed 1] [--scheme rkm|reference]

MCS: ``P(x1 < -1)`` counted along the paths (``p_backside_impact_counted``) with its 95 %
binomial interval; the quantiles from the histogram's piecewise-linear CDF on the configured
grid, with the 95 % interval of the order statistic (the CDF levels ``q -+ 1.96 sqrt(q (1 -
q) / n)``). PI: the same measures from its PDF (``gearpi.reliability``, PI's rules). Prints
each with the wall times.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

PAPER = str(Path(__file__).resolve().parents[1] / "examples" / "paper.toml")
Z95 = 1.959964


def main(argv=None) -> None:
    from gearpi import reliability as R
    from gearpi.api import solve
    from gearpi.config import load_config

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", default="A")
    ap.add_argument("--filter", default="F2")
    ap.add_argument("--samples", type=int, default=10_000_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--scheme", default="rkm", choices=("rkm", "reference"),
                    help="MCS scheme: rkm, PI's own chain (PI's discretization error alone), "
                         "or the reference (finer steps: the chain's error too)")
    args = ap.parse_args(argv)
    ov = [f"model.case='{args.case}'", f"noise.preset='{args.filter}'", "time.end=10",
          "time.save=[10]", f"mcs.n_samples={args.samples}", f"mcs.seed={args.seed}",
          f"mcs.scheme='{args.scheme}'"]
    cfg = load_config(PAPER, ov)
    t0 = time.perf_counter()
    pi = solve(cfg, "pi", progress=False)
    t_pi = time.perf_counter() - t0
    t0 = time.perf_counter()
    mc = solve(cfg, "mcs", progress=False)
    t_mc = time.perf_counter() - t0
    n = args.samples
    print(f"case {args.case}-{args.filter} at 10 t_p: PI {pi.attrs['grid_shape']} "
          f"{t_pi:.1f} s; MCS ({args.scheme}) {n} paths "
          f"{t_mc:.1f} s")
    p_pi = float(R.p_backside_impact(pi)[-1])
    p_mc = float(mc.p_backside_impact_counted.values[-1])
    se = math.sqrt(p_mc * (1.0 - p_mc) / n)
    print(f"P(x1 < -1): PI {p_pi:.6g}, MCS {p_mc:.6g} (95 %: {p_mc - Z95 * se:.6g} - "
          f"{p_mc + Z95 * se:.6g}), PI - MCS = {(p_pi - p_mc) / se:+.2f} standard errors")
    x_mc, pdf_mc = mc.x1.values, mc.pdf_x1.values[-1]
    x_pi, pdf_pi = pi.x1.values, pi.pdf_x1.values[-1]
    for q in (1e-4, 1.0 - 1e-4):
        dq = Z95 * math.sqrt(q * (1.0 - q) / n)
        lo, mid, hi = R.quantiles(pdf_mc[None, :], x_mc, [q - dq, q, q + dq], "histogram")[0]
        qpi = float(R.quantiles(pdf_pi[None, :], x_pi, [q], R.default_rule(pi))[0, 0])
        print(f"x1 quantile {q:.4%}: PI {qpi:.5f}, MCS {mid:.5f} (95 %: {lo:.5f} - "
              f"{hi:.5f}){'' if lo <= qpi <= hi else '  PI outside'}")


if __name__ == "__main__":
    sys.exit(main())
