"""Figures of the paper, one function per figure.

Every function takes the data it draws and ``ax=None`` (a new Agg figure when None; the
figure is built without pyplot, so no GUI backend is touched) and returns ``(fig, ax)``.
Axis labels use the paper's symbols: ``q = x1``, ``dq/dt = x2``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib import patheffects
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Patch

#: colour of attractor ``k`` (and of its basin) in every figure
ATTRACTOR_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple",
                    "tab:brown", "tab:pink", "tab:olive")
UNASSIGNED_COLOR = "0.85"
KIND_LABELS = {"no_impact": "no impact", "single_sided_impact": "single-sided impact",
               "double_sided_impact": "double-sided impact", "no_backlash": "linear model"}


def new_axes(figsize=(6.4, 4.8), ax=None):
    """``(fig, ax)``: ``ax``'s figure, or a new Agg figure with one axes."""
    if ax is not None:
        return ax.figure, ax
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot()


def save(fig, path: str | Path, dpi: int = 150) -> Path:
    """Write ``fig`` to ``path`` (folders created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path


def _color(k: int) -> str:
    return ATTRACTOR_COLORS[k % len(ATTRACTOR_COLORS)]


def _attractor_label(a) -> str:
    return f"{KIND_LABELS.get(a.kind, a.kind)}, period {a.period} $t_p$"


def _backlash_lines(ax):
    for x in (-1.0, 1.0):
        ax.axvline(x, color="0.3", lw=0.8, ls="--", zorder=1)


def fig02a_attractors(result, ax=None):
    """Fig. 2a: phase portraits ``(q, dq/dt)`` of the deterministic attractors of
    :func:`gearpi.deterministic.compute_basins` (``result``), their Poincare points at
    ``t = k t_p`` (dots) and the backlash boundaries ``q = +-1`` (dashed)."""
    fig, ax = new_axes(ax=ax)
    _backlash_lines(ax)
    for k, a in enumerate(result.attractors):
        ax.plot(a.orbit.x1, a.orbit.x2, color=_color(k), lw=1.6, label=_attractor_label(a))
        ax.plot(a.points[:, 0], a.points[:, 1], "o", color=_color(k), mec="k", ms=5)
    ax.axvspan(-1.0, 1.0, color="0.93", zorder=0, label="backlash $|q| \\leq 1$")
    ax.set_xlabel("$q$")
    ax.set_ylabel("$\\mathrm{d}q/\\mathrm{d}t$")
    g = result.gear
    ax.set_title(f"Attractors ($\\zeta$ = {g.zeta}, $F_m$ = {g.F_m}, $F_{{ah}}$ = {g.F_ah}, "
                 f"$\\Omega_h$ = {g.Omega_h}, {g.excitation})", fontsize=10)
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    return fig, ax


def fig02b_basins(result, ax=None, contour_sigmas=(1.0, 2.0, 3.0)):
    """Fig. 2b: basins of attraction on the grid of initial conditions (one colour per
    attractor, grey: unassigned), the attractors, and contours of the initial Gaussian PDF,
    eq. (20), at ``contour_sigmas`` (Mahalanobis radii)."""
    fig, ax = new_axes(ax=ax)
    n = len(result.attractors)
    cmap = ListedColormap([UNASSIGNED_COLOR] + [_color(k) for k in range(n)])
    ax.pcolormesh(result.x1, result.x2, result.labels.T + 1, cmap=cmap, vmin=-0.5,
                  vmax=n + 0.5, shading="nearest", alpha=0.55, rasterized=True)
    _backlash_lines(ax)
    stroke = [patheffects.Stroke(linewidth=2.6, foreground="k"), patheffects.Normal()]
    for k, a in enumerate(result.attractors):
        ax.plot(a.orbit.x1, a.orbit.x2, color=_color(k), lw=1.4, path_effects=stroke)
    (m1, m2), (s1, s2) = result.initial_mean, result.initial_std
    g1, g2 = np.meshgrid(result.x1, result.x2, indexing="ij")
    r2 = ((g1 - m1) / s1) ** 2 + ((g2 - m2) / s2) ** 2
    cs = ax.contour(g1, g2, r2, levels=[s * s for s in contour_sigmas], colors="k",
                    linewidths=0.9)
    ax.clabel(cs, fmt={s * s: f"{s:g}$\\sigma$" for s in contour_sigmas}, fontsize=7)
    handles = [Patch(color=_color(k), alpha=0.55,
                     label=f"{KIND_LABELS.get(a.kind, a.kind)}: {100 * a.fraction:.1f} %")
               for k, a in enumerate(result.attractors)]
    if result.unassigned_fraction > 0:
        handles.append(Patch(color=UNASSIGNED_COLOR,
                             label=f"unassigned: {100 * result.unassigned_fraction:.1f} %"))
    handles.append(ax.plot([], [], "k-", lw=0.9, label="initial PDF contours")[0])
    handles.append(ax.plot([], [], "-", color="0.6", lw=1.4, path_effects=stroke,
                           label="attractors")[0])
    ax.legend(handles=handles, loc="upper left", fontsize=8, framealpha=0.9,
              title="basin: share of initial PDF", title_fontsize=8)
    ax.set_xlim(result.x1[0], result.x1[-1])
    ax.set_ylim(result.x2[0], result.x2[-1])
    ax.set_xlabel("$q$ at $t = 0$")
    ax.set_ylabel("$\\mathrm{d}q/\\mathrm{d}t$ at $t = 0$")
    ax.set_title(f"Basins of attraction ({result.x1.size} x {result.x2.size} initial "
                 "conditions) and the initial PDF", fontsize=10)
    return fig, ax


# -- response-PDF figures (Figs. 3-19) ---------------------------------------------------------
#: PI is drawn as a line, MCS as markers, in these colours, in every figure
PI_STYLE = {"color": "tab:blue", "lw": 1.6, "label": "PI"}
MCS_STYLE = {"color": "tab:red", "ls": "none", "marker": "o", "ms": 3.0, "mfc": "none",
             "mew": 0.8, "label": "MCS"}
#: one colour per filter preset (PSD figures)
FILTER_COLORS = ("tab:blue", "tab:orange", "tab:green")


def axis_label(name: str, n_filter: int = 1) -> str:
    """The paper's symbol of state ``name`` (``x1 = q``, ``x2 = dq/dt``, then the filter:
    first order ``x3 = F_s``; second order ``x3 = G``, ``x4 = F_s``)."""
    sym = {"x1": "q", "x2": "\\dot q",
           "x3": "F_s" if n_filter == 1 else "G", "x4": "F_s"}[name]
    return f"$x_{name[1]} = {sym}$"


def _at(ds, var: str, period: float):
    """``ds[var]`` at the save time nearest ``period`` mesh periods (values, time in t_p)."""
    from .units import mesh_period

    t, t_p = ds.time.values, mesh_period(ds)
    i = int(abs(t / t_p - period).argmin())
    return ds[var].values[i], float(t[i] / t_p)


def filter_energy(flt, omega_max: float = math.inf) -> float:
    """``int S(w) dw`` over ``(-omega_max, omega_max)`` by adaptive quadrature: the variance
    of ``F_s`` (eqs. 9, 12), so "equal energy" is checked numerically, not assumed."""
    from scipy.integrate import quad

    half, _ = quad(lambda w: float(flt.psd(w)), 0.0, omega_max, limit=400)
    return 2.0 * half


def psd_panel(filters: dict, ax=None, omega_max: float = 4.0, title: str | None = None):
    """PSDs ``S(w)`` of the named filters (``name -> NoiseFilter``) for ``w`` in
    ``[0, omega_max]``, each labelled with its parameters and its numerically integrated
    energy ``int S dw`` over the real line."""
    fig, ax = new_axes(ax=ax)
    w = np.linspace(0.0, omega_max, 801)
    energies = []
    for k, (name, flt) in enumerate(filters.items()):
        e = filter_energy(flt)
        energies.append(e)
        beta = f", $\\beta$ = {flt.beta:g}" if flt.kind == "second_order" else ""
        pars = f"$\\alpha$ = {flt.alpha:g}{beta}, $\\gamma$ = {flt.gamma:.3g}"
        ax.plot(w, flt.psd(w), color=FILTER_COLORS[k % 3], lw=1.6,
                label=f"{_preset_tex(name)}: {pars}; $\\int S\\,d\\omega$ = {e:.4f}")
    spread = max(energies) - min(energies)
    ax.text(0.98, 0.6, f"equal energy, checked numerically:\n"
            f"max - min of $\\int_{{-\\infty}}^{{\\infty}} S\\,d\\omega$ = {spread:.1e}",
            transform=ax.transAxes, ha="right", va="top", fontsize=8,
            bbox={"fc": "white", "ec": "0.7"})
    ax.set_xlabel("$\\omega$")
    ax.set_ylabel("$S(\\omega)$ (two-sided)")
    ax.set_xlim(0, omega_max)
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=8, loc="upper right")
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title, fontsize=10)
    return fig, ax


def _preset_tex(name: str) -> str:
    """``F_alpha1`` -> ``$F_{\\alpha 1}$``."""
    if name.startswith("F_"):
        greek, num = name[2:-1], name[-1]
        return f"$F_{{\\{greek} {num}}}$"
    return f"$F_{name[1:]}$"


def marginal_panel(var: str, period: float, pi=None, mcs=None, ax=None, n_filter: int = 1,
                   title: str | None = None, annotation: str | None = None):
    """Marginal PDF ``p(var)`` at ``period`` mesh periods: PI (line) and MCS (markers); either
    may be None. ``annotation`` (e.g. the L1 distance) is written in the upper left corner."""
    fig, ax = new_axes(ax=ax)
    for ds, style in ((pi, PI_STYLE), (mcs, MCS_STYLE)):
        if ds is not None:
            p, _ = _at(ds, f"pdf_{var}", period)
            ax.plot(ds[var].values, p, **style)
    ax.set_xlabel(axis_label(var, n_filter))
    ax.set_ylabel(f"$p(x_{var[1]})$")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    if annotation:
        ax.text(0.02, 0.97, annotation, transform=ax.transAxes, ha="left", va="top", fontsize=7,
                color="0.25")
    if title:
        ax.set_title(title, fontsize=9)
    return fig, ax


def joint_panel(ds, period: float, ax=None, attractors=(), title: str | None = None):
    """Joint PDF ``p(x1, x2)`` of ``ds`` at ``period`` mesh periods (square-root colour
    scale so both attractors' peaks show), with deterministic attractor orbits (dashed) and
    their Poincare points at whole mesh periods (dots) overlaid."""
    from matplotlib.colors import PowerNorm

    fig, ax = new_axes(ax=ax)
    p, _ = _at(ds, "pdf_x1_x2", period)
    mesh = ax.pcolormesh(ds.x1.values, ds.x2.values, np.clip(p, 0, None).T, shading="gouraud",
                         cmap="magma_r", norm=PowerNorm(0.5, vmin=0.0), rasterized=True)
    fig.colorbar(mesh, ax=ax, label="$p(x_1, x_2)$", shrink=0.85)
    stroke = [patheffects.Stroke(linewidth=2.4, foreground="w"), patheffects.Normal()]
    for k, a in enumerate(attractors):
        ax.plot(a.orbit.x1, a.orbit.x2, color=_color(k), lw=1.1, ls="--", path_effects=stroke,
                label=f"deterministic: {KIND_LABELS.get(a.kind, a.kind)}")
        ax.plot(a.points[:, 0], a.points[:, 1], "o", color=_color(k), mec="w", ms=6,
                label="its state at $t = k t_p$" if k == 0 else None)
    _backlash_lines(ax)
    ax.set_xlabel(axis_label("x1"))
    ax.set_ylabel(axis_label("x2"))
    if attractors:
        ax.legend(fontsize=7, loc="lower right", framealpha=0.85)
    if title:
        ax.set_title(title, fontsize=9)
    return fig, ax


def _grid_figure(nrows: int, ncols: int, width: float = 4.0, height: float = 3.0):
    fig = Figure(figsize=(width * ncols, height * nrows), layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, squeeze=False)


def fig_marginals(case: str, rows, period: float, variables=("x1", "x2", "x3"),
                  note: str = "", annotations=None):
    """Figs. 4-7: one row per filter (``rows`` = ``[(preset, pi_ds | None, mcs_ds)]``), one
    column per marginal of ``variables`` at ``period`` mesh periods; ``annotations[preset]
    [var]``: text for the panel (distances)."""
    fig, axes = _grid_figure(len(rows), len(variables), 3.6, 2.7)
    annotations = annotations or {}
    for r, (preset, pi, mcs) in enumerate(rows):
        for c, var in enumerate(variables):
            marginal_panel(var, period, pi, mcs, ax=axes[r, c],
                           title=f"case {case}, {_preset_tex(preset)}, t = {period:g} $t_p$",
                           annotation=annotations.get(preset, {}).get(var))
    fig.suptitle(f"Marginal PDFs, case {case}, t = {period:g} $t_p$: PI (line) vs MCS "
                 f"(markers){note}", fontsize=11)
    return fig, axes


def fig_joint(case: str, panels, period: float, attractors=(), note: str = ""):
    """Figs. 8-11: the joint PDF of ``(x1, x2)`` at ``period`` mesh periods for each
    ``(preset, ds, method)`` of ``panels``, deterministic attractors overlaid."""
    fig, axes = _grid_figure(1, len(panels), 4.4, 3.6)
    for c, (preset, ds, method) in enumerate(panels):
        _, t = _at(ds, "pdf_x1_x2", period)
        joint_panel(ds, period, ax=axes[0, c], attractors=attractors,
                    title=f"case {case}, {_preset_tex(preset)}, {method}, t = {t:g} $t_p$")
    fig.suptitle(f"Stationary (periodic) joint PDF, case {case}, sampled at t = {period:g} "
                 f"$t_p${note}", fontsize=11)
    return fig, axes


def fig_4d(preset: str, period: float, pi=None, mcs=None, note: str = "", annotations=None):
    """Figs. 13-15, 17-19: the four marginals (PI line, MCS markers) and the joint PDFs of
    ``(x1, x2)`` of PI and MCS at ``period`` mesh periods, second-order filter ``preset``;
    ``annotations[var]``: text for the panel (distances)."""
    fig, axes = _grid_figure(2, 3, 4.3, 3.0)
    annotations = annotations or {}
    for k, var in enumerate(("x1", "x2", "x3", "x4")):
        marginal_panel(var, period, pi, mcs, ax=axes.flat[k], n_filter=2,
                       title=f"case A, {_preset_tex(preset)}, t = {period:g} $t_p$",
                       annotation=annotations.get(var))
    for ax, ds, name in ((axes[1, 1], pi, "PI"), (axes[1, 2], mcs, "MCS")):
        if ds is None:
            ax.text(0.5, 0.5, f"{name}: not available\n{note}", ha="center", va="center",
                    transform=ax.transAxes, fontsize=9, wrap=True)
            ax.set_axis_off()
            continue
        joint_panel(ds, period, ax=ax, title=f"joint PDF, {name}, t = {period:g} $t_p$")
    fig.suptitle(f"4D problem, case A, filter {_preset_tex(preset)}, t = {period:g} $t_p$: "
                 f"PI (line) vs MCS (markers){' - ' + note if note else ''}", fontsize=11)
    return fig, axes


def fig02(result):
    """Fig. 2: a) attractors (:func:`fig02a_attractors`) and b) basins with the initial PDF
    (:func:`fig02b_basins`) side by side."""
    fig, axes = _grid_figure(1, 2, 6.4, 4.8)
    fig02a_attractors(result, ax=axes[0, 0])
    fig02b_basins(result, ax=axes[0, 1])
    axes[0, 0].set_title("a) " + axes[0, 0].get_title(), fontsize=9)
    axes[0, 1].set_title("b) " + axes[0, 1].get_title(), fontsize=9)
    return fig, axes


def fig_result(ds, index: int = -1, units: str = "model"):
    """One result at one save time: the marginal PDF of every state and the joint PDF of
    (x1, x2).

    Parameters
    ----------
    ds : xarray.Dataset
        A result, in model or in physical units (a file written with ``--units physical``).
    index : int
        Save-time index (``-1``: the last).
    units : {"model", "physical"}
        Units of the figure, whatever the units of ``ds``: ``"model"`` (dimensionless) or
        ``"physical"``, micrometres, mm/s, N m and ms (:func:`gearpi.units.to_physical`: PDFs
        divided by the Jacobian, so each still integrates to 1; needs ``[physical]``).

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : numpy.ndarray of Axes, shape (1, n_states + 1)
        One marginal per state, then the joint PDF with its colour bar.

    Raises
    ------
    gearpi.errors.UnitsError
        ``units = "physical"`` for a result without a ``[physical]`` section.
    """
    from .units import axis_label as physical_label
    from .units import mesh_period, pretty_unit, to_dimensionless, to_physical

    physical = units == "physical"
    ds = to_physical(ds) if physical else to_dimensionless(ds)
    periods = float(ds.time.values[index] / mesh_period(ds))
    title = f"{ds.attrs['method'].upper()}, case {ds.attrs.get('case', '?')}, " \
            f"t = {periods:.4g} $t_p$"
    if physical:
        title += f" = {float(ds.time.values[index]):.4g} ms"
    names = [n for n in ("x1", "x2", "x3", "x4") if f"pdf_{n}" in ds]
    n_filter = sum(n in ("x3", "x4") for n in names)

    def label(n):
        return physical_label(ds, n) if physical else axis_label(n, n_filter)

    style = {**(MCS_STYLE if ds.attrs["method"] == "mcs" else PI_STYLE),
             "label": ds.attrs["method"].upper()}
    fig, axes = _grid_figure(1, len(names) + 1)
    for ax, n in zip(axes[0], names, strict=False):
        ax.plot(ds[n].values, ds[f"pdf_{n}"].values[index], **style)
        ax.set_xlabel(label(n))
        ax.set_ylabel(f"$p$ [{pretty_unit(ds[f'pdf_{n}'].attrs.get('units', '1'))}]"
                      if physical else f"$p(x_{n[1]})$")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    ax = axes[0, -1]
    mesh = ax.pcolormesh(ds["x1"].values, ds["x2"].values, ds["pdf_x1_x2"].values[index].T,
                         shading="auto", cmap="viridis")
    unit = pretty_unit(ds["pdf_x1_x2"].attrs.get("units", "1")) if physical else ""
    fig.colorbar(mesh, ax=ax, label="$p(x_1, x_2)$" + (f" [{unit}]" if unit else ""))
    ax.set_xlabel(label("x1"))
    ax.set_ylabel(label("x2"))
    fig.suptitle(title)
    return fig, axes
