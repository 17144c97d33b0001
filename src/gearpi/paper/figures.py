"""Draw one catalogue figure from its runs' results (the plot functions are in
:mod:`gearpi.plot`); returns the PNG path and notes for the report."""

from __future__ import annotations

from pathlib import Path

from .. import plot
from ..model.presets import filter_preset
from .catalogue import MARGINAL_TIME, Figure, Level

PI4D_MISSING = "PI 4D run failed"


def _pairs(outcomes):
    """``preset -> {"pi": Outcome, "mcs": Outcome}`` (the MCS run at 10 t_p)."""
    pairs: dict = {}
    for o in outcomes:
        pairs.setdefault(o.run.preset, {})[o.run.method] = o
    return pairs


def _ds(o):
    return None if o is None else o.ds


def draw_figure(fig: Figure, outcomes, basins, level: Level, out: Path):
    """Draw ``fig`` into ``out/<stem>.png``; returns ``(path, notes)``.

    Parameters
    ----------
    fig : Figure
        The catalogue entry.
    outcomes : list of gearpi.paper.runner.Outcome
        The outcomes of its runs (:func:`gearpi.paper.catalogue.runs_for`).
    basins : gearpi.deterministic.BasinResult or None
        The deterministic attractors and basins (Fig. 2, and overlaid on the joint PDFs).
    level : Level
        The numerical level.
    out : pathlib.Path
        The output folder.

    Returns
    -------
    path : pathlib.Path
        The PNG written.
    notes : list of str
        Notes for the report (failed runs, what is shown instead).
    """
    notes: list[str] = []
    if fig.kind == "basins":
        f, _ = plot.fig02(basins)
    elif fig.kind == "psd":
        filters = {name: filter_preset(name) for name in fig.presets}
        f, _ = plot.psd_panel(filters, title=f"Fig. {fig.number}: {fig.caption}")
    elif fig.kind == "marginals":
        f = _marginals(fig, outcomes, notes)
    elif fig.kind == "joint":
        f = _joint(fig, outcomes, basins, level, notes)
    elif fig.kind == "marginals4d":
        f = _fourd(fig, outcomes, notes)
    else:  # pragma: no cover - the catalogue's kinds are fixed
        raise ValueError(f"unknown figure kind {fig.kind!r}")
    return plot.save(f, out / f"{fig.stem}.png"), notes


def _distances(pi, mcs, period=MARGINAL_TIME) -> dict:
    """``var -> "L1 = ..., noise ..."`` at ``period`` mesh periods (empty if one is missing)."""
    if pi is None or mcs is None:
        return {}
    from ..analysis import compare_rows

    return {r["pdf"]: f"L1 = {r['l1']:.3f}\n(MCS noise {r['noise_l1']:.3f})"
            for r in compare_rows(pi, mcs) if abs(r["period"] - period) < 1e-6}


def _missing(pairs, method):
    return [p for p, d in pairs.items() if _ds(d.get(method)) is None]


def _marginals(fig, outcomes, notes):
    pairs = _pairs(outcomes)
    rows = [(p, _ds(d.get("pi")), _ds(d.get("mcs"))) for p, d in pairs.items()]
    for method in ("pi", "mcs"):
        if miss := _missing(pairs, method):
            notes.append(f"{method.upper()} failed for {', '.join(miss)}")
    notes_by = {p: _distances(pi, mcs) for p, pi, mcs in rows}
    f, _ = plot.fig_marginals(fig.case, rows, MARGINAL_TIME, annotations=notes_by)
    return f


def _joint(fig, outcomes, basins, level, notes):
    """PI's stationary joint PDF; MCS where PI failed (then at its last save time)."""
    pairs = _pairs(outcomes)
    panels = []
    for preset, d in pairs.items():
        if _ds(d.get("pi")) is not None:
            panels.append((preset, d["pi"].ds, "PI"))
        elif _ds(d.get("mcs")) is not None:
            panels.append((preset, d["mcs"].ds, "MCS"))
            notes.append(f"{preset}: PI failed, MCS shown")
    notes.append(f"'stationary' = the PDF at t = {level.stationary_end} t_p (a whole number of "
                 "mesh periods, so the periodic response is sampled at phase 0), not a run to "
                 "[time] end = \"stationary\", which case A meets only after hundreds of "
                 "periods")
    attractors = basins.attractors if basins is not None else ()
    f, _ = plot.fig_joint(fig.case, panels, level.stationary_end, attractors)
    return f


def _fourd(fig, outcomes, notes):
    d = _pairs(outcomes)[fig.presets[0]]
    pi, mcs = _ds(d.get("pi")), _ds(d.get("mcs"))
    note = ""
    if pi is None:
        note = PI4D_MISSING
        err = d["pi"].error if d.get("pi") is not None else "no PI run"
        notes.append(f"{PI4D_MISSING} ({err}): MCS alone")
    f, _ = plot.fig_4d(fig.presets[0], MARGINAL_TIME, pi, mcs, note=note,
                       annotations=_distances(pi, mcs))
    return f
