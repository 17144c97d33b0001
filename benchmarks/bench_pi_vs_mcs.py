"""PI against Monte Carlo ("reference" scheme) for cases A-D and the presets, at 10 t_p.

    .venv/bin/python benchmarks/bench_pi_vs_mcs.py [--cases ABCD] [--presets F1,F2,F3]
        [--samples 1000000] [--steppings fixed] [--mcs-dt 0.0025] [--json out.json]
        [--set KEY=VALUE ...] [--pi-set KEY=VALUE ...] [--mcs-set KEY=VALUE ...] [--cache DIR]

For each (case, preset, stepping): the PI run on the default grid of ``examples/paper.toml``,
an MCS "reference" run of ``--samples`` paths on the same grid (histogram bins centred on the
nodes), the L1 distances of the x1 and x2 marginals at the end time, and the L1 that the MCS
sampling noise alone would give (``gearpi.analysis.sampling_l1``, plug-in binomial). PI's node
values are also converted to bin averages (``p_i + (p_{i+1} - 2 p_i + p_{i-1}) / 24``, exact to
O(h^4)) before the second distance, since a histogram estimates bin averages, not point
values. Prints a markdown table; one row per finished run, so a long study can be watched.

The last columns put PI's time beside MCS's for the same accuracy: MCS's L1 against the truth
is its sampling noise, which falls as ``1 / sqrt(n)``, so the paths whose noise equals PI's L1
of x1 (bin averages, the like-for-like distance) are ``n = samples (noise_x1 / l1_bin_x1)^2``
and their time ``MCS s * n / samples`` (the
cached run's wall time, linear in the paths). PI's L1 here includes the reference's own noise,
so the target is a little looser than PI's true error and ``n`` a little small: MCS's side
is favoured.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def bin_average(p: np.ndarray) -> np.ndarray:
    """Node values -> averages over bins centred on the nodes (O(h^4), zero beyond the ends)."""
    q = np.pad(p, 1)
    return p + (q[2:] - 2.0 * p + q[:-2]) / 24.0


def read_cached_run(cfg, folder: Path, method: str = "mcs"):
    """The result of ``cfg`` solved by ``method`` stored in ``folder`` by
    :func:`cached_solve` (the same config), or None."""
    from gearpi.io import read_cached
    from gearpi.sweep import point_hash

    ds = read_cached(folder / f"{point_hash(cfg, method)}.nc", method)
    return ds if ds is not None and ds.attrs.get("config") == cfg.to_toml() else None


def cached_solve(cfg, folder: Path, method: str = "mcs"):
    """``(result, wall_s, cpu_s)`` of ``cfg`` solved by ``method`` ("mcs" or "pi"): from
    ``folder`` when a file with the same method and config is there
    (:func:`gearpi.io.read_cached`, keyed by :func:`gearpi.sweep.point_hash`), else computed
    and stored. The times are those of the run that made the file (CPU: all threads of the
    process; NaN in files written before it was recorded)."""
    import resource

    from gearpi.io import write_result
    from gearpi.mcs import solve_mcs
    from gearpi.pi import solve_pi
    from gearpi.sweep import point_hash

    def cpu():
        r = resource.getrusage(resource.RUSAGE_SELF)
        return r.ru_utime + r.ru_stime

    ds = read_cached_run(cfg, folder, method)
    if ds is None:
        path = folder / f"{point_hash(cfg, method)}.nc"
        t0, c0 = time.perf_counter(), cpu()
        ds = (solve_mcs if method == "mcs" else solve_pi)(cfg, progress=False)
        ds.attrs["wall_time_s"] = time.perf_counter() - t0
        ds.attrs["cpu_time_s"] = cpu() - c0
        folder.mkdir(parents=True, exist_ok=True)
        write_result(ds, path)
    return ds, float(ds.attrs["wall_time_s"]), float(ds.attrs.get("cpu_time_s", math.nan))


def cached_mcs(cfg, folder: Path):
    """The MCS result of ``cfg`` and its wall time (:func:`cached_solve`)."""
    ds, wall, _ = cached_solve(cfg, folder, "mcs")
    return ds, wall


#: the keys of :func:`distances`, in the tables' column order
DISTANCE_KEYS = ("l1_x1", "l1_x2", "l1_bin_x1", "l1_bin_x2", "noise_x1", "noise_x2")


def distance_cells(row: dict) -> str:
    """The distance columns of a markdown table row: ``a | b | ...`` (4 decimals)."""
    return " | ".join(f"{row[k]:.4f}" for k in DISTANCE_KEYS)


def distances(pi, mc, n_samples: int) -> dict:
    """At the last save time of both results: ``l1_x1, l1_x2`` (PI's node values
    against the MCS histogram), ``l1_bin_x1, l1_bin_x2`` (PI's bin averages,
    :func:`bin_average`) and ``noise_x1, noise_x2`` (the L1 of the MCS sampling noise alone,
    ``gearpi.analysis.sampling_l1``). A PI grid other than the MCS bins' is first averaged onto
    those bins (:func:`gearpi.pi.box.bin_average_matrix`); PDFs that are bin averages already
    (another grid, or an adaptive box) are not averaged again for ``l1_bin``."""
    from gearpi.analysis import l1_distance, sampling_l1
    from gearpi.grid import Axis
    from gearpi.pi.box import bin_average_matrix

    row = {}
    for ax in ("x1", "x2"):
        x = mc[ax].values
        p, m = pi[f"pdf_{ax}"].values[-1], mc[f"pdf_{ax}"].values[-1]
        xs = pi[ax].values
        same = xs.shape == x.shape and np.allclose(xs, x)
        if not same:  # a PI grid of its own (--pi-set): its bin averages on the MCS bins
            src, dst = Axis(ax, xs[0], xs[-1], xs.size), Axis(ax, x[0], x[-1], x.size)
            p = bin_average_matrix(src, dst) @ p
        # an adaptive box saves bin averages already (gearpi.pi.box): not averaged twice
        binned = not same or f"native_pdf_{ax}" in pi
        row[f"l1_{ax}"] = l1_distance(p, m, x)
        row[f"l1_bin_{ax}"] = l1_distance(p if binned else bin_average(p), m, x)
        row[f"noise_{ax}"] = sampling_l1(m, n_samples, x)
    return row


def main() -> None:
    from gearpi.config import load_config
    from gearpi.pi import solve_pi

    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", default="ABCD")
    ap.add_argument("--presets", default="F1,F2,F3")
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--steppings", default="fixed")
    ap.add_argument("--mcs-dt", type=float, default=None, help="reference dt in t_p")
    ap.add_argument("--set", action="append", default=[], help="extra config overrides")
    ap.add_argument("--pi-set", action="append", default=[],
                    help="overrides for the PI run only (the MCS result stays cached)")
    ap.add_argument("--mcs-set", action="append", default=[],
                    help="overrides for the MCS run only (e.g. histogram bins coarser than "
                         "PI's grid; PI's PDFs are averaged onto them)")
    ap.add_argument("--cache", type=Path, default=ROOT / "out" / "bench-cache",
                    help="folder of MCS results by config hash (reused when the config matches)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    rows = []
    print(f"load average at start: {os.getloadavg()[0]:.1f}", flush=True)
    print("| case | filter | stepping | PI s | MCS s | L1 x1 | L1 x2 | L1 x1 (bin avg) | "
          "L1 x2 (bin avg) | MCS noise x1 | MCS noise x2 | MCS paths for PI's L1 x1 (bin avg) | "
          "their MCS s | MCS s / PI s |", flush=True)
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|", flush=True)
    for case in args.cases:
        for preset in args.presets.split(","):
            base = [f"model.case={case!r}", f"noise.preset={preset!r}",
                    f"mcs.n_samples={args.samples}", "mcs.scheme='reference'", *args.set]
            if args.mcs_dt is not None:
                base.append(f"mcs.dt={args.mcs_dt}")
            cfg = load_config(ROOT / "examples" / "paper.toml", [*base, *args.mcs_set])
            mc, t_mc = cached_mcs(cfg, args.cache)
            for stepping in args.steppings.split(","):
                cfg_pi = load_config(ROOT / "examples" / "paper.toml",
                                     [*base, f"pi.stepping={stepping!r}", *args.pi_set])
                t0 = time.perf_counter()
                pi = solve_pi(cfg_pi, progress=False)
                t_pi = time.perf_counter() - t0
                row = {"case": case, "filter": preset, "stepping": stepping, "pi_s": t_pi,
                       "mcs_s": t_mc, "samples": args.samples,
                       **distances(pi, mc, args.samples)}
                n_same = args.samples * (row["noise_x1"] / row["l1_bin_x1"]) ** 2
                row.update(mcs_paths_same_l1=n_same, mcs_s_same_l1=t_mc * n_same / args.samples)
                rows.append(row)
                print(f"| {case} | {preset} | {stepping} | {t_pi:.1f} | {t_mc:.1f} | "
                      f"{distance_cells(row)} | {n_same:.3g} | {row['mcs_s_same_l1']:.1f} | "
                      f"{row['mcs_s_same_l1'] / t_pi:.2f} |", flush=True)
    print(f"load average at end: {os.getloadavg()[0]:.1f}", flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
