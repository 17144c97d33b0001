"""Distances between response PDFs, and the part of a distance that sampling noise explains.

All integrals use the trapezoid weights of the grid (the rule of the result contract,
``docs/results.md``): ``w_i = h`` inside, ``h/2`` at the two end nodes.

Sampling noise of an MCS histogram (:func:`sampling_l1`). A bin ``i`` of width ``h`` holds
``n_i ~ Binomial(N, pi_i)`` samples and the histogram density is ``p_hat_i = n_i / (N h)``.
Against the true bin average ``p_i = pi_i / h`` its expected L1 distance is

    E[L1] = sum_i w_i E|p_hat_i - p_i| = sum_i (w_i / (N h)) E|n_i - N pi_i|,

with de Moivre's exact mean absolute deviation of the binomial
``E|n - N pi| = 2 nu (1 - pi) P(n = nu)``, ``nu = floor(N pi) + 1`` (for ``N pi`` large this
is the normal value ``sqrt(2 N pi (1 - pi) / pi_const)``). Between two independent histograms of
``N_a`` and ``N_b`` samples: where both expected counts are below ``NORMAL_MIN_COUNT`` (most
bins of a joint histogram) the counts are Poisson, ``a ~ P(N_a pi)``, ``b ~ P(N_b pi)``, and
``E|a/N_a - b/N_b|`` is summed exactly over both laws (truncated 12 standard deviations out);
elsewhere the difference is taken as normal with variance ``pi (1 - pi) (1/N_a + 1/N_b)``, so
``E|.| = sqrt(2 var / pi_const)`` (approximate where only one expected count is small).
``pi_i`` is unknown: it is estimated by the histogram itself (plug-in; the other side's
values when that side is not MCS). This is the L1 a perfect method would still show.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr
from scipy.stats import binom

from .grid import trapezoid_weights
from .io import ResultError

#: coordinate values of two results must agree to this relative tolerance to be compared
COORD_RTOL = 1e-9
#: expected count from which a bin's two-sample difference is taken as normal
NORMAL_MIN_COUNT = 30.0


def _weights(*coords) -> np.ndarray:
    w = trapezoid_weights(coords[0])
    for c in coords[1:]:
        w = np.multiply.outer(w, trapezoid_weights(c))
    return w


def l1_distance(p, q, *coords) -> float:
    """``int |p - q|`` on the grid ``coords`` (one array per axis of ``p``); in [0, 2] for
    normalised densities."""
    return float((np.abs(np.asarray(p) - np.asarray(q)) * _weights(*coords)).sum())


def hellinger_distance(p, q, *coords) -> float:
    """Hellinger distance ``sqrt(1/2 int (sqrt p - sqrt q)^2)``; in [0, 1] for normalised
    densities (negative values, e.g. of PI's interpolation, are clipped to 0)."""
    sp, sq = (np.sqrt(np.clip(np.asarray(a, dtype=float), 0.0, None)) for a in (p, q))
    return float(math.sqrt(0.5 * ((sp - sq) ** 2 * _weights(*coords)).sum()))


def binomial_mad(n: int, prob) -> np.ndarray:
    """Exact ``E|X - n p|`` for ``X ~ Binomial(n, p)`` (de Moivre), elementwise in ``p``."""
    prob = np.clip(np.asarray(prob, dtype=float), 0.0, 1.0)
    nu = np.floor(n * prob) + 1.0
    mad = 2.0 * nu * (1.0 - prob) * binom.pmf(nu, n, prob)
    return np.where(nu > n, 0.0, mad)


def sampling_l1(p_hat, n_samples: int, *coords, n_other: int | None = None,
                p_true=None) -> float:
    """Expected L1 distance due to sampling noise alone (module docstring).

    ``p_hat``: histogram density on the nodes ``coords`` of an MCS run of ``n_samples``.
    Against an exact density (``n_other=None``): de Moivre's exact binomial deviation per bin,
    with bin probabilities from ``p_true`` if given, else the plug-in ``p_hat``. Against a
    second, independent MCS histogram of ``n_other`` samples: normal approximation.
    """
    p_hat = np.asarray(p_hat, dtype=float)
    cell = np.prod([(c[-1] - c[0]) / (len(c) - 1) for c in coords])
    prob = np.clip((p_hat if p_true is None else np.asarray(p_true, dtype=float)) * cell, 0, 1)
    w = _weights(*coords)
    if n_other is None:
        dev = binomial_mad(n_samples, prob) / n_samples
    else:
        var = prob * (1.0 - prob) * (1.0 / n_samples + 1.0 / n_other)
        dev = np.sqrt(2.0 * var / math.pi)
        sparse = prob * max(n_samples, n_other) < NORMAL_MIN_COUNT  # bounds the exact sum
        dev[sparse] = poisson_difference_mad(prob[sparse], n_samples, n_other)
    return float((w / cell * dev).sum())


def poisson_difference_mad(prob, n_a: int, n_b: int) -> np.ndarray:
    """``E|a/n_a - b/n_b|`` for independent ``a ~ Poisson(n_a p)``, ``b ~ Poisson(n_b p)``,
    for each ``p`` of ``prob`` (exact sum over both laws, truncated where the tails are
    below 1e-30): one matrix product over the distinct values of ``prob``."""
    prob = np.asarray(prob, dtype=float).ravel()
    if prob.size == 0:
        return prob
    # a plug-in histogram has few distinct bin probabilities (count / n): each once
    prob, back = np.unique(prob, return_inverse=True)
    return _poisson_difference_mad(prob, n_a, n_b)[back.ravel()]


def _poisson_difference_mad(prob, n_a: int, n_b: int) -> np.ndarray:
    from scipy.stats import poisson

    lam = max(n_a, n_b) * prob.max()
    k = np.arange(int(lam + 12.0 * math.sqrt(lam) + 40.0))
    pa = poisson.pmf(k[None, :], n_a * prob[:, None])
    pb = poisson.pmf(k[None, :], n_b * prob[:, None])
    dist = np.abs(k[:, None] / n_a - k[None, :] / n_b)
    return ((pa @ dist) * pb).sum(axis=1)


# -- comparing two result files -------------------------------------------------------------
def _pdf_names(ds: xr.Dataset) -> list[str]:
    return [v for v in ("pdf_x1", "pdf_x2", "pdf_x3", "pdf_x4", "pdf_x1_x2") if v in ds]


def _common_times(a: xr.Dataset, b: xr.Dataset) -> list[tuple[int, int]]:
    pairs = []
    for i, t in enumerate(a.time.values):
        j = np.flatnonzero(np.isclose(b.time.values, t, rtol=COORD_RTOL, atol=COORD_RTOL))
        if j.size:
            pairs.append((i, int(j[0])))
    if not pairs:
        raise ResultError(f"compare: no common save time (A: {a.time.values.tolist()}, "
                          f"B: {b.time.values.tolist()})")
    return pairs


def _axis_set(name: str, nodes) -> str:
    """The ``--set`` override that puts an axis on these ``nodes`` (``[grid]`` key)."""
    return f"grid.{name}={{min={float(nodes[0])!r},max={float(nodes[-1])!r},n={len(nodes)}}}"


def _check_coords(a: xr.Dataset, b: xr.Dataset, names) -> None:
    for name in names:
        ca, cb = a[name].values, b[name].values
        if ca.shape != cb.shape or not np.allclose(ca, cb, rtol=COORD_RTOL, atol=COORD_RTOL):
            # re-binning onto other cells is not offered: where the PDF has structure as
            # narrow as a cell (case C's 10 t_p marginal) it alone moves L1 by ~0.03
            # (BENCHMARKS.md, "Case C against an independent oracle")
            raise ResultError(f"compare: grids differ on {name} (A: {ca.size} nodes in "
                              f"[{ca[0]:g}, {ca[-1]:g}], B: {cb.size} in [{cb[0]:g}, {cb[-1]:g}]); "
                              f"run B on A's cells: --set '{_axis_set(name, ca)}'")


def compare_rows(a: xr.Dataset, b: xr.Dataset) -> list[dict]:
    """Distances between the PDFs of two results, per save time and marginal.

    Parameters
    ----------
    a, b : xarray.Dataset
        Two results on the same grid, both in model or both in physical units (results in
        different unit systems are compared in model units; the distances are the same).

    Returns
    -------
    list of dict
        One row per (time, PDF) common to both: ``time`` (in the units of ``a.time``),
        ``period`` (``time`` in mesh periods), ``pdf`` (``"x1"`` ... ``"x1_x2"``), ``l1``
        (in [0, 2]), ``hellinger`` (in [0, 1]) and ``noise_l1``, the L1 expected from MCS
        sampling noise alone where a side is MCS (NaN otherwise).

    Raises
    ------
    gearpi.errors.ResultError
        Different grids, or no common save time.
    """
    from .units import mesh_period, to_dimensionless

    if a.attrs.get("units_system") != b.attrs.get("units_system"):  # compare in model units
        a, b = to_dimensionless(a), to_dimensionless(b)
    names = [v for v in _pdf_names(a) if v in b]
    _check_coords(a, b, sorted({d for v in names for d in a[v].dims if d != "time"}))
    mcs = {k: ds.attrs.get("method") == "mcs" for k, ds in (("a", a), ("b", b))}
    rows = []
    for i, j in _common_times(a, b):
        for v in names:
            pa, pb = a[v].values[i], b[v].values[j]
            coords = [a[d].values for d in a[v].dims if d != "time"]
            rows.append({
                "time": float(a.time.values[i]),
                "period": float(a.time.values[i] / mesh_period(a)) if "t_p" in a.attrs
                else math.nan,
                "pdf": v.removeprefix("pdf_"),
                "l1": l1_distance(pa, pb, *coords),
                "hellinger": hellinger_distance(pa, pb, *coords),
                "noise_l1": _noise(a, b, pa, pb, coords, mcs),
            })
    return rows


def _noise(a, b, pa, pb, coords, mcs) -> float:
    if mcs["a"] and mcs["b"]:
        return sampling_l1(pa, int(a.attrs["n_samples"]), *coords,
                           n_other=int(b.attrs["n_samples"]))
    if mcs["a"]:
        return sampling_l1(pa, int(a.attrs["n_samples"]), *coords, p_true=np.clip(pb, 0, None))
    if mcs["b"]:
        return sampling_l1(pb, int(b.attrs["n_samples"]), *coords, p_true=np.clip(pa, 0, None))
    return math.nan


def compare_results(a: xr.Dataset, b: xr.Dataset) -> str:
    """The table printed by ``gearpi compare``.

    Parameters
    ----------
    a, b : xarray.Dataset
        Two results on the same grid (:func:`compare_rows`).

    Returns
    -------
    str
        A header naming both methods, then a markdown table with one row per save time and
        PDF: the time in mesh periods and in the units of the files (``time [ms]`` for
        physical ones), L1, Hellinger and the L1 expected from MCS sampling noise where a
        side is MCS; a note when two MCS runs share their seed.
    """
    rows = compare_rows(a, b)
    head = (f"A: {a.attrs.get('method', '?')}"
            + (f" ({a.attrs['scheme']}, n={a.attrs['n_samples']})" if "n_samples" in a.attrs
               else "")
            + f"   B: {b.attrs.get('method', '?')}"
            + (f" ({b.attrs['scheme']}, n={b.attrs['n_samples']})" if "n_samples" in b.attrs
               else ""))
    unit = a.time.attrs.get("units", "1") if a.attrs.get("units_system") == \
        b.attrs.get("units_system") else "1"
    time = f"time [{unit}]" if unit != "1" else "time"
    lines = [head, "", f"| t / t_p | {time} | pdf | L1 | Hellinger | L1 from sampling noise |",
             "|---:|---:|---|---:|---:|---:|"]
    for r in rows:
        noise = "-" if math.isnan(r["noise_l1"]) else f"{r['noise_l1']:.4f}"
        lines.append(f"| {r['period']:.4g} | {r['time']:.6g} | {r['pdf']} | {r['l1']:.4f} "
                     f"| {r['hellinger']:.4f} | {noise} |")
    if all(ds.attrs.get("method") == "mcs" for ds in (a, b)) and \
            a.attrs.get("seed") == b.attrs.get("seed"):
        lines += ["", f"note: both MCS runs use seed {a.attrs.get('seed')}: their samples may be "
                  "shared, while the sampling-noise column assumes independent runs"]
    return "\n".join(lines)
