"""The stochastic frequency response (issue 7): x1 statistics of an ``Omega_h`` sweep.

:func:`stochastic_frequency_response` draws, against the swept ``Omega_h`` of a
:func:`gearpi.sweep.run_sweep` result at one save time, the mean, RMS and the 1 %, 50 %, 99 %
quantiles of ``x1`` (left axis) and ``P(contact loss) = P(x1 < 1)`` and ``P(back-side
impact) = P(x1 < -1)`` (right axis), next to the deterministic frequency response: the range
``[q_min, q_max]`` of every attractor found by :func:`gearpi.deterministic.compute_basins`
at each ``Omega_h`` (:func:`deterministic_response`), coloured by its kind.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import xarray as xr

from .plot import KIND_LABELS, new_axes

KIND_COLORS = {"no_impact": "tab:green", "single_sided_impact": "tab:orange",
               "double_sided_impact": "tab:red", "no_backlash": "tab:gray"}


def deterministic_response(base: dict, values: Sequence[float], key: str = "model.Omega_h",
                           n1: int = 11, n2: int = 9) -> list[dict]:
    """Attractors of the noise-free gear at each value of ``key`` over the raw config
    ``base``: rows ``{"value", "kind", "period", "q_min", "q_max", "fraction"}`` (``fraction``:
    initial-PDF mass in the basin, from an ``n1 x n2`` grid of initial conditions).

    Parameters
    ----------
    base : dict
        The raw configuration (parsed TOML).
    values : sequence of float
        The values of ``key`` (for the default key: ``Omega_h``, in units of ``omega_n``).
    key : str
        The dotted config key swept.
    n1, n2 : int
        Number of initial conditions along ``x1`` and ``x2``.

    Returns
    -------
    list of dict
        One row per attractor and value; ``q_min``, ``q_max`` in units of half the
        backlash, ``period`` in mesh periods, ``fraction`` in [0, 1].
    """
    from .deterministic import compute_basins
    from .sweep import Param, make_points

    rows = []
    for pt in make_points(base, [Param(key, tuple(float(v) for v in values))]):
        cfg = pt.cfg
        for a in compute_basins(cfg.gear(), cfg.initial.mean, cfg.initial.std, n1,
                                n2).attractors:
            rows.append({"value": pt.values[0], "kind": a.kind, "period": a.period,
                         "q_min": a.q_min, "q_max": a.q_max, "fraction": a.fraction})
    return rows


def _curve(ds: xr.Dataset, name: str, dim: str, save: int, **sel) -> np.ndarray:
    da = ds[name].isel(save=save, **sel)
    if da.dims != (dim,):
        raise ValueError(f"{name} has dims {da.dims} after selecting save = {save}: select "
                         f"the other swept dimensions first (allowed: only {dim!r} left)")
    return da.values


def stochastic_frequency_response(ds: xr.Dataset, *, dim: str = "Omega_h", save: int = -1,
                                  deterministic: list[dict] | None = None, ax=None):
    """Mean, RMS, 1/50/99 % quantiles of x1 and the contact probabilities against ``dim``.

    ``ds``: a sweep result with the single swept dimension ``dim`` left; ``save``: index of
    the save time drawn; ``deterministic``: rows of :func:`deterministic_response` drawn as
    vertical ``[q_min, q_max]`` bars. Returns ``(fig, (ax, ax_probability))``.

    Parameters
    ----------
    ds : xarray.Dataset
        A sweep result (:func:`gearpi.sweep.run_sweep`) with ``x1_quantile``, ``x1_mean``,
        ``x1_rms``, ``p_contact_loss`` and ``p_backside_impact``, x1 in units of half the
        backlash.
    dim : str
        The swept dimension on the horizontal axis.
    save : int
        Index of the save time drawn.
    deterministic : list of dict, optional
        Rows of :func:`deterministic_response`.
    ax : matplotlib.axes.Axes, optional
        The axes to draw on; None: a new Agg figure.

    Returns
    -------
    fig : matplotlib.figure.Figure
        The figure.
    axes : (matplotlib.axes.Axes, matplotlib.axes.Axes)
        The x1 axes and the twin probability axes.

    Raises
    ------
    ValueError
        Swept dimensions other than ``dim`` are left in ``ds``.
    """
    fig, ax = new_axes((7.2, 5.4), ax)
    x = ds[dim].values
    q = {p: _curve(ds, "x1_quantile", dim, save, quantile=k)
         for k, p in enumerate(ds["quantile"].values)}
    lo, mid, hi = (q[min(q, key=lambda p, t=t: abs(p - t))] for t in (0.01, 0.5, 0.99))
    ax.fill_between(x, lo, hi, color="tab:blue", alpha=0.2, lw=0, label="1 % - 99 % quantiles")
    ax.plot(x, mid, color="tab:blue", lw=1.5, label="median")
    ax.plot(x, _curve(ds, "x1_mean", dim, save), color="k", lw=1.5, label="mean")
    ax.plot(x, _curve(ds, "x1_rms", dim, save), color="k", ls="--", lw=1.2, label="RMS")
    for level in (-1.0, 1.0):
        ax.axhline(level, color="0.6", lw=0.8, ls=":")
    _deterministic(ax, deterministic or [], x)
    ax.set_xlabel(r"mesh frequency $\Omega_h$")
    ax.set_ylabel(r"$q = x_1$")
    ax2 = ax.twinx()
    ax2.plot(x, _curve(ds, "p_contact_loss", dim, save), color="tab:purple", marker=".",
             label=r"P(contact loss) = P($x_1$ < 1)")
    ax2.plot(x, _curve(ds, "p_backside_impact", dim, save), color="tab:red", marker=".",
             label=r"P(back-side impact) = P($x_1$ < -1)")
    ax2.set_ylim(0.0, 1.0)
    ax2.set_ylabel("probability")
    handles = [h for a in (ax, ax2) for h in a.get_legend_handles_labels()[0]]
    fig.legend(handles, [h.get_label() for h in handles], fontsize=7, ncols=3,
               loc="outside lower center")
    return fig, (ax, ax2)


def _deterministic(ax, rows: list[dict], x: np.ndarray) -> None:
    """Attractor ranges as vertical bars, shifted slightly per attractor so they don't hide
    each other; one legend entry per kind."""
    width = (x.max() - x.min()) / max(len(x), 1) if x.size > 1 else 0.05
    seen: dict[float, int] = {}
    labelled = set()
    for r in rows:
        k = seen.get(r["value"], 0)
        seen[r["value"]] = k + 1
        kind = r["kind"]
        label = f"deterministic: {KIND_LABELS.get(kind, kind)}" if kind not in labelled else None
        labelled.add(kind)
        ax.vlines(r["value"] + 0.15 * width * k, r["q_min"], r["q_max"], lw=3, alpha=0.6,
                  color=KIND_COLORS.get(kind, "tab:gray"), label=label)
