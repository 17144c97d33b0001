"""``report.html``: one self-contained page (images embedded as base64) with every figure, the
parameters it used, the PI vs MCS distances (L1, Hellinger, the L1 that MCS sampling noise
alone explains), the runtimes, and the assumptions made where the paper is silent or
contradicts itself. Also ``distances.md``, the distance table as Markdown."""

from __future__ import annotations

import base64
import datetime as _dt
import html
import math
from pathlib import Path

from .. import __version__
from ..analysis import compare_rows
from .catalogue import MARGINAL_TIME
from .figures import PI4D_MISSING

#: where the paper is silent or contradicts itself, and what gearpi does (docs/model.md)
ASSUMPTIONS = (
    ("Excitation convention",
     "Eq. (1) writes F_ah cos(Omega t) (c = 1), eqs. (3)-(6) and (A11) write F_ah Omega_h^2 "
     "cos(...) (c = Omega_h^2). Only c = 1 reproduces section 5.1 (two period-1 attractors, "
     "about 96 % of the initial PDF in the single-sided impact basin; Fig. 2 below measures "
     "it); with c = Omega_h^2 only the no-impact attractor exists. We use excitation = "
     "\"force\" (c = 1)."),
    ("Eq. (11) typo",
     "Eq. (11) writes dx3 = -alpha x3 dt, which would let G decay to 0 undriven; we use eq. "
     "(10): dG = -alpha F dt, dF = (G - beta F) dt + gamma dW."),
    ("Filter presets",
     "The paper gives its filter values only as curves. Our presets all have unit variance of "
     "F_s (\"equal energy\", checked numerically on Figs. 3, 12, 16): F1-F3 first order with "
     "alpha = 0.2, 1, 5 and gamma = sqrt(2 alpha); F_alpha1-3 with beta = 0.5, gamma = 1, "
     "alpha = 0.25, 1, 2.25; F_beta1-3 with alpha = 1.5, beta = 0.25, 0.5, 1, gamma = "
     "sqrt(2 beta). lambda = 0.05 throughout."),
    ("Initial filter state",
     "Eq. (20) gives the initial PDF of (x1, x2) only (Gaussian, mean 0, std (0.5, 0.25)); "
     "the filter states start from their stationary law, independent of (x1, x2)."),
    ("The Markov chain (Strang splitting)",
     "PI and the MCS 'rkm' scheme share the chain Z(dt/2) X(dt) Z(dt/2): Z the filter's exact "
     "Gaussian transition, X one RK4 step of the gear with F_s frozen. The paper's eq. (16) "
     "(RK4, then the noise) is first order in dt: on the linear model at dt = t_p/100 it misses "
     "Var(x1) at 10 t_p by 9 %, the Strang chain by 0.08 % (src/gearpi/model/sde.py). The MCS "
     "shown here is the independent 'reference' scheme, so PI vs MCS measures all of PI's "
     "error."),
    ("Stationary response",
     "The paper's Figs. 8-11 show the 'stationary' joint PDF without saying when it is "
     "reached. gearpi has a criterion, [time] end = \"stationary\" (the joint PDF's L1 change "
     "per mesh period below tol), but case A keeps drifting for hundreds of periods (about 360 "
     "to reach tol = 1e-4), too long for this report: we show the PDF at a fixed time, a whole "
     "number of mesh periods (phase 0 of the periodic response), stated per figure. The full "
     "set draws them at the marginals' 10 t_p from the same runs: no time of tens of periods "
     "is stationary in case A, and case C's PI cost grows as t^3 (its load phase lambda F_s t "
     "makes the step shrink as 1/t^2 and the x3 nodes grow as t)."),
    ("Time stepping",
     "The paper uses adaptive steps (eq. 21); the figures here use fixed steps (the option "
     "[pi] stepping = \"adaptive\" exists); the step is stated per figure."),
)


def distance_rows(outcomes) -> list[dict]:
    """PI vs MCS distances for every filter preset of a figure with both results.

    Parameters
    ----------
    outcomes : list of gearpi.paper.runner.Outcome
        The outcomes of a figure's runs.

    Returns
    -------
    list of dict
        The rows of :func:`gearpi.analysis.compare_rows` (``period`` in mesh periods, L1,
        Hellinger, ``noise_l1``) with ``preset`` added.
    """
    pairs: dict = {}
    for o in outcomes:
        if o.ds is not None:
            pairs.setdefault(o.run.preset, {})[o.run.method] = o.ds
    rows = []
    for preset, d in pairs.items():
        if "pi" in d and "mcs" in d:
            rows += [{"preset": preset, **r} for r in compare_rows(d["pi"], d["mcs"])]
    return rows


def _img(png: Path) -> str:
    data = base64.b64encode(png.read_bytes()).decode("ascii")
    return (f'<img src="data:image/png;base64,{data}" alt="{html.escape(png.name)}" '
            'style="max-width:100%">')


def _table(head: list[str], rows: list[list]) -> str:
    th = "".join(f"<th>{html.escape(h)}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>"
                   for r in rows)
    return f"<table><thead><tr>{th}</tr></thead><tbody>{body}</tbody></table>"


def _num(x: float, fmt: str = ".4f") -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


def _dist_table(rows) -> str:
    return _table(["filter", "t / t_p", "PDF", "L1", "Hellinger", "L1 from MCS sampling noise"],
                  [[r["preset"], f"{r['period']:g}", r["pdf"], _num(r["l1"]),
                    _num(r["hellinger"]), _num(r["noise_l1"])] for r in rows])


def _params(fo, level) -> str:
    runs = [o.run for o in fo.outcomes]
    if not runs:
        if fo.figure.kind == "basins":
            return (f"<p>Deterministic gear of section 5.1 (zeta = 0.05, F_m = 0.3, F_ah = 0.1, "
                    f"Omega_h = 0.65, square-wave stiffness 0.8/1.2, excitation c = 1); "
                    f"{level.basins[0]} x {level.basins[1]} initial conditions over +-4 std "
                    "of the initial PDF.</p>")
        return f"<p>Filters: {', '.join(fo.figure.presets)} (see the legend).</p>"
    cfg = runs[0].cfg
    m = cfg.model
    grid = " x ".join(f"{name} [{ax.min:.3g}, {ax.max:.3g}] n={ax.n}" for name in
                      ("x1", "x2", "x3", "x4") if (ax := getattr(cfg.grid, name)) is not None)
    graded = " (the longest; graded by the load phase)" if cfg.pi.graded else ""
    active = (f"threshold {cfg.pi.active_threshold:g}" if cfg.pi.active_threshold else "off")
    items = [
        f"case {m.case}, filters {', '.join(fo.figure.presets)}, zeta = {m.zeta}, F_m = {m.F_m}, "
        f"F_ah = {m.F_ah}, Omega_h = {m.Omega_h}, lambda = {m.noise_intensity}, excitation "
        f"{m.excitation}, stiffness {m.stiffness.kind} {m.stiffness.low}/{m.stiffness.high}",
        f"initial PDF: mean {list(cfg.initial.mean)}, std {list(cfg.initial.std)}, filter "
        "stationary",
        f"grid: {grid}",
        f"PI: {cfg.pi.stepping} dt = {cfg.pi.dt:.6g} t_p{graded}, {cfg.pi.substeps} RK4 "
        f"sub-step(s), chain {cfg.pi.chain}, pullback {cfg.pi.pullback}, B-spline order "
        f"{getattr(cfg.pi, 'spline_order', 3)}, adaptive box "
        f"{'on' if cfg.pi.adapt_box else 'off'}, active set {active}; save times "
        f"{cfg.time.save} t_p",
        f"MCS: {cfg.mcs.n_samples} samples, scheme {cfg.mcs.scheme}, dt = "
        f"{'default' if cfg.mcs.dt is None else cfg.mcs.dt} t_p, "
        f"seed {cfg.mcs.seed}; save times "
        f"{next((o.run.cfg.time.save for o in fo.outcomes if o.run.method == 'mcs'), '-')} t_p",
    ]
    return "<ul>" + "".join(f"<li>{html.escape(i)}</li>" for i in items) + "</ul>"


def _runs(fo) -> str:
    rows = []
    for o in fo.outcomes:
        if o.error:
            state = f"{o.status}: {o.error}"
        elif o.cached:
            state = (f"reused from cache (computed in {_num(o.seconds, '.1f')} s, CPU "
                     f"{_num(o.cpu_s, '.1f')} s)")
        else:
            state = f"computed in {o.seconds:.1f} s (CPU {_num(o.cpu_s, '.1f')} s)"
        if o.status == "warning":
            state += f"; {o.message}"
        mass = "-" if o.ds is None else " / ".join(f"{m:.4f}" for m in o.ds["mass"].values)
        rows.append([o.run.label, state, mass, f"results/{o.path.name}"])
    return _table(["run", "runtime", "mass on the grid at the save times", "file"],
                  rows) if rows else ""


def _figure_section(fo, level) -> str:
    f = fo.figure
    parts = [f'<section id="fig{f.number:02d}"><h2>Fig. {f.number}: {html.escape(f.caption)}'
             "</h2>"]
    if any(PI4D_MISSING in n for n in fo.notes):
        parts.append(f'<p class="warn">{PI4D_MISSING}: this figure shows MCS alone.</p>')
    if fo.png is not None and fo.png.is_file():
        parts.append(_img(fo.png))
    else:
        parts.append(f'<p class="warn">no figure: {html.escape(str(fo.error))}</p>')
    parts.append(_params(fo, level))
    rows = distance_rows(fo.outcomes)
    if rows and f.kind != "joint":
        parts.append("<h3>PI vs MCS</h3>" + _dist_table(rows))
    parts.append(_runs(fo))
    parts += [f"<p class='note'>{html.escape(n)}</p>" for n in fo.notes]
    parts.append(f"<p class='note'>figure time {fo.seconds:.1f} s</p></section>")
    return "\n".join(parts)


CSS = """body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.5em 0;font-size:90%}td,th{border:1px solid #bbb;
padding:2px 6px;text-align:right}th{background:#eee}section{margin-bottom:2.5em}
.warn{color:#a00;font-weight:bold}.note{color:#555;font-size:90%}"""


def all_distance_rows(summary) -> list[dict]:
    """Distances of every PI/MCS pair of the set, each pair once, with its case.

    Parameters
    ----------
    summary : gearpi.paper.runner.Summary
        The run of the set.

    Returns
    -------
    list of dict
        The rows of :func:`gearpi.analysis.compare_rows` (``period`` in mesh periods, L1,
        Hellinger, ``noise_l1``) with ``preset`` added and ``case``.
    """
    seen, rows = set(), []
    for fo in summary.figures:
        for r in distance_rows(fo.outcomes):
            case = fo.figure.case
            key = (case, r["preset"], r["period"], r["pdf"])
            if key not in seen:
                seen.add(key)
                rows.append({"case": case, **r})
    return rows


def markdown_distances(rows) -> str:
    """The distance table as Markdown (for the README).

    Parameters
    ----------
    rows : list of dict
        Rows of :func:`all_distance_rows`.

    Returns
    -------
    str
        The table, one line per row.
    """
    lines = ["| case | filter | t / t_p | PDF | L1 | Hellinger | L1 from MCS noise |",
             "|---|---|---:|---|---:|---:|---:|"]
    lines += [f"| {r['case']} | {r['preset']} | {r['period']:g} | {r['pdf']} | {_num(r['l1'])}"
              f" | {_num(r['hellinger'])} | {_num(r['noise_l1'])} |" for r in rows]
    return "\n".join(lines)


def markdown_summary(rows, period: float = 10.0) -> str:
    """One line per (case, filter) at ``period`` mesh periods: L1 of the x1, x2 and joint
    PDFs, Hellinger of x1, and the L1 that MCS sampling noise explains for x1 (Markdown).

    Parameters
    ----------
    rows : list of dict
        Rows of :func:`all_distance_rows`.
    period : float
        The time, in mesh periods, of the rows shown.

    Returns
    -------
    str
        The Markdown table.
    """
    by: dict = {}
    for r in rows:
        if abs(r["period"] - period) < 1e-6:
            by.setdefault((r["case"], r["preset"]), {})[r["pdf"]] = r
    lines = ["| case | filter | L1 x1 | L1 x2 | L1 (x1, x2) | Hellinger x1 | L1 x1 from MCS "
             "noise |", "|---|---|---:|---:|---:|---:|---:|"]
    for (case, preset), d in by.items():
        x1, x2, j = d.get("x1"), d.get("x2"), d.get("x1_x2")
        lines.append(f"| {case} | {preset} | {_num(x1 and x1['l1'])} | {_num(x2 and x2['l1'])} "
                     f"| {_num(j and j['l1'])} | {_num(x1 and x1['hellinger'])} | "
                     f"{_num(x1 and x1['noise_l1'])} |")
    return "\n".join(lines)


def write_report(summary) -> Path:
    """Write ``report.html`` and ``distances.md`` into ``summary.out``; returns the HTML path.

    Parameters
    ----------
    summary : gearpi.paper.runner.Summary
        The run of the set.

    Returns
    -------
    pathlib.Path
        ``summary.out / "report.html"``.
    """
    s = summary
    rows = all_distance_rows(s)
    (s.out / "distances.md").write_text(
        f"PI vs MCS at {MARGINAL_TIME} t_p ({s.level.describe()})\n\n"
        + markdown_summary(rows, MARGINAL_TIME) + "\n\nAll save times and marginals\n\n"
        + markdown_distances(rows) + "\n", encoding="utf-8")
    now = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    head = [
        f"gearpi {__version__}, {now}; set <b>{html.escape(s.level.describe())}</b>",
        f"wall time {s.wall_s:.1f} s (expected {s.estimate_s:.0f} s), CPU time of the process "
        f"{s.cpu_s:.1f} s (all threads); {s.computed} runs "
        f"computed, {s.reused} reused from the cache",
        f"machine: {s.load.get('cpus')} CPUs; load average (1, 5, 15 min) at start "
        f"{s.load.get('start')}, at end {s.load.get('end')}",
    ]
    if s.level.note:
        head.insert(1, html.escape(s.level.note))
    if s.failed:
        head.append('<span class="warn">failures: ' + html.escape("; ".join(s.failed)) + "</span>")
    assumptions = "".join(f"<li><b>{html.escape(k)}.</b> {html.escape(v)}</li>"
                          for k, v in ASSUMPTIONS)
    toc = " ".join(f'<a href="#fig{f.figure.number:02d}">{f.figure.number}</a>'
                   for f in s.figures)
    body = [
        "<h1>Stochastic response of a gear pair under filtered noise: the paper's figures "
        "reproduced by gearpi</h1>",
        "<p>" + "<br>".join(head) + "</p>",
        f"<p>Figures: {toc}</p>",
        "<h2>Assumptions where the paper is silent or contradicts itself</h2>",
        f"<ul>{assumptions}</ul>",
        f"<h2>PI vs MCS at {MARGINAL_TIME} t_p</h2>",
        "<p>L1 = int |p_PI - p_MCS|, Hellinger = sqrt(1/2 int (sqrt p_PI - sqrt p_MCS)^2), "
        "on the grid (trapezoid rule); 'MCS noise' is the L1 that MCS sampling noise alone "
        "would give against the PI density (a perfect PI would show about this much). Every "
        "save time and marginal: at the end of the page.</p>",
        _summary_table(rows),
        *(_figure_section(fo, s.level) for fo in s.figures),
        "<h2>PI vs MCS, every save time and marginal</h2>",
        _dist_table_with_case(rows),
    ]
    page = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>gearpi paper report"
            f"</title><style>{CSS}</style></head><body>{''.join(body)}</body></html>")
    path = s.out / "report.html"
    tmp = path.with_suffix(".tmp")
    tmp.write_text(page, encoding="utf-8")
    tmp.replace(path)
    return path


def _summary_table(rows) -> str:
    """The HTML twin of :func:`markdown_summary`."""
    lines = markdown_summary(rows, MARGINAL_TIME).splitlines()
    cells = [[c.strip() for c in line.strip("|").split("|")] for line in lines]
    return _table(cells[0], cells[2:])


def _dist_table_with_case(rows) -> str:
    return _table(["case", "filter", "t / t_p", "PDF", "L1", "Hellinger",
                   "L1 from MCS sampling noise"],
                  [[r["case"], r["preset"], f"{r['period']:g}", r["pdf"], _num(r["l1"]),
                    _num(r["hellinger"]), _num(r["noise_l1"])] for r in rows])
