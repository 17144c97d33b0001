"""Figures of the first-passage results (issue 18): survival and hazard over time, and the
survival and mean time to the event along a swept parameter.

Each panel function takes a result with ``survival(fp_time)`` (:mod:`gearpi.first_passage`)
and ``ax=None`` (a new Agg figure when None) and returns ``(fig, ax)``; time in mesh periods.
:func:`fig_first_passage_sweep` takes a :func:`gearpi.sweep.run_sweep` result.
"""

from __future__ import annotations

import numpy as np

from .plot import MCS_STYLE, PI_STYLE, new_axes


def _periods(ds) -> np.ndarray:
    """``fp_time`` in mesh periods (``fp_time`` stays in model time in a physical-units
    file; ``t_p`` there is in ms, hence the model-units ``t_p``)."""
    from .units import to_dimensionless

    return ds["fp_time"].values / float(to_dimensionless(ds).attrs["t_p"])


def _style(ds) -> dict:
    method = ds.attrs.get("method", "pi")
    line = {"color": MCS_STYLE["color"], "lw": 1.2} if method == "mcs" else PI_STYLE
    return {**line, "label": method.upper()}


def survival_panel(ds, ax=None, log: bool = False):
    """Survival ``S(t) = P(T > t)`` of ``ds`` (MCS: with its Wilson band) on ``ax``.

    Parameters
    ----------
    ds : xarray.Dataset
        A result with ``survival(fp_time)`` (``fp_time`` in model time, ``t_p`` attribute).
    ax : matplotlib.axes.Axes, optional
        Where to draw (default: a new figure).
    log : bool
        Logarithmic survival axis.

    Returns
    -------
    fig : matplotlib.figure.Figure
        The figure of ``ax``.
    ax : matplotlib.axes.Axes
        The axes drawn on; time in mesh periods.
    """
    fig, ax = new_axes(ax=ax)
    t = _periods(ds)
    ax.plot(t, ds["survival"].values, **_style(ds))
    if "survival_lower" in ds:
        ax.fill_between(t, ds["survival_lower"].values, ds["survival_upper"].values,
                        color="0.6", alpha=0.3, lw=0, label="95 % band")
    if log:
        ax.set_yscale("log")
    ax.set_xlabel("$t / t_p$")
    ax.set_ylabel("survival $S(t) = P(T > t)$")
    ax.set_title(ds.attrs.get("fp_event", ""), fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return fig, ax


def hazard_panel(ds, ax=None):
    """Hazard ``h(t) = f(t) / S(t)`` per mesh period (``t_p h``) of ``ds`` on ``ax``
    (parameters as :func:`survival_panel`, without ``log``).

    Parameters
    ----------
    ds : xarray.Dataset
        A result with ``hazard(fp_time)`` (``fp_time`` in model time, ``t_p`` attribute).
    ax : matplotlib.axes.Axes, optional
        Where to draw (default: a new figure).

    Returns
    -------
    fig : matplotlib.figure.Figure
        The figure of ``ax``.
    ax : matplotlib.axes.Axes
        The axes drawn on; time in mesh periods, hazard in events per mesh period.
    """
    fig, ax = new_axes(ax=ax)
    t = _periods(ds)
    t_p = float(ds["fp_time"].values[-1] / t[-1]) if t[-1] > 0 else 1.0
    ax.plot(t[1:], t_p * ds["hazard"].values[1:], **_style(ds))
    if "hazard_lower" in ds:
        ax.fill_between(t[1:], t_p * ds["hazard_lower"].values[1:],
                        t_p * ds["hazard_upper"].values[1:], color="0.6", alpha=0.3, lw=0,
                        label="95 % band")
    ax.set_xlabel("$t / t_p$")
    ax.set_ylabel("hazard $t_p\\, h(t)$ (events per period)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return fig, ax


def fig_first_passage(ds):
    """Survival (left) and hazard (right) of one result; returns ``(fig, axes)`` (2,).

    Parameters
    ----------
    ds : xarray.Dataset
        A result with ``survival`` and ``hazard`` (:func:`survival_panel`).

    Returns
    -------
    fig : matplotlib.figure.Figure
        The new figure.
    axes : numpy.ndarray of matplotlib.axes.Axes
        The survival and hazard panels, shape ``(2,)``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9.0, 3.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    survival_panel(ds, ax=axes[0])
    hazard_panel(ds, ax=axes[1])
    return fig, axes


def fig_first_passage_sweep(ds, dim: str = "Omega_h"):
    """The survival at the end time (left; MCS with its 95 % band) and the mean time to the
    event ``E[T] / t_p`` with one standard error (right, logarithmic) against the swept
    ``dim`` of a sweep of first-passage runs; a point whose survival settled (``E[T] =
    inf``: the event may never come) is drawn as a triangle on the top edge.

    Parameters
    ----------
    ds : xarray.Dataset
        A :func:`gearpi.sweep.run_sweep` result of runs with ``[first_passage]``
        (``survival_end``, ``mean_time_to_event``, ``mean_time_to_event_stderr``, ``t_p``),
        with the one swept dimension ``dim``.
    dim : str
        The swept dimension on the horizontal axis.

    Returns
    -------
    fig : matplotlib.figure.Figure
        The new figure.
    axes : numpy.ndarray of matplotlib.axes.Axes
        The survival and mean-time panels, shape ``(2,)``.

    Raises
    ------
    ValueError
        ``ds`` is not a sweep of first-passage runs, or has swept dimensions besides ``dim``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if "mean_time_to_event" not in ds:
        raise ValueError("fig_first_passage_sweep: not a sweep of [first_passage] runs (no "
                         "mean_time_to_event)")
    if ds["mean_time_to_event"].dims != (dim,):
        raise ValueError(f"fig_first_passage_sweep: the sweep's dimensions are "
                         f"{ds['mean_time_to_event'].dims}; select all but {dim!r} first")
    x = ds[dim].values
    style = _style(ds)
    fig = Figure(figsize=(9.0, 3.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    ax = axes[0]
    ax.plot(x, ds["survival_end"].values, marker=".", **style)
    if "survival_end_lower" in ds:
        ax.fill_between(x, ds["survival_end_lower"].values, ds["survival_end_upper"].values,
                        color="0.6", alpha=0.3, lw=0, label="95 % band")
    ax.set_ylabel("survival at the end time")
    ax.set_title(ds.attrs.get("fp_event", ""), fontsize=9)
    ax = axes[1]
    t_p = ds["t_p"].values
    mean = ds["mean_time_to_event"].values / t_p
    se = ds["mean_time_to_event_stderr"].values / t_p
    finite = np.isfinite(mean)
    ax.errorbar(x[finite], mean[finite], yerr=np.nan_to_num(se[finite]), marker=".",
                capsize=2, **style)
    settled = np.isposinf(mean)
    if settled.any():
        ax.plot(x[settled], np.ones(settled.sum()), "^", color=style["color"],
                transform=ax.get_xaxis_transform(), clip_on=False,
                label="$E[T] = \\infty$ (settled)")
    ax.set_yscale("log")
    ax.set_ylabel("mean time to the event $E[T] / t_p$")
    for a in axes:
        a.set_xlabel(ds[dim].attrs.get("long_name", dim) if dim != "Omega_h"
                     else "mesh frequency $\\Omega_h$")
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    return fig, axes
