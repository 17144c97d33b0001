"""Run the figure set: the expected runtime first, then figure by figure with progress, the
results cached by config hash, and the report at the end.

Use::

    summary = run_paper("out/", QUICK)                 # every figure
    summary = run_paper("out/", QUICK, only=[4, 13])   # a subset
"""

from __future__ import annotations

import functools
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr

from ..api import solve, status_of
from ..config import config_from_dict
from .cache import CPU_ATTR, WALL_ATTR, ResultCache
from .catalogue import CATALOGUE, Figure, Level, Run, base_data, figure, runs_for

#: throughput for the runtime estimate when the cache holds no results to calibrate on:
#: PI node-steps per second and MCS sample-steps (reference scheme) per second, by state
#: dimension; measured on the full set's long runs on an idle 2-core machine, 18 Dec 2026
#: (PI at the defaults: A-F2 6.8e7, A-F_beta1 on 21 x 21 filter nodes 5.9e7; MCS 1e6 paths at
#: t_p/1000: 6.6e7; 4D at t_p/400: 5.7e7; the active set makes case D faster per grid node).
#: Results in the cache replace them (:func:`measured_rates`).
RATES = {("pi", 3): 6.0e7, ("pi", 4): 5.0e7, ("mcs", 3): 6.5e7, ("mcs", 4): 5.5e7}
#: seconds for the rest of a figure (drawing, saving; Fig. 2's basins per 1000 conditions) and
#: of a run beyond its node- or sample-steps (setup, kernels, writing: the quick set's small
#: runs took about 3 s each)
OVERHEAD_S = {"figure": 2.0, "basins_per_1000": 3.0, "run": 2.0}


@dataclass
class Outcome:
    """What became of one run: its result (None without one), the wall time of its
    computation (from the cache file when reused), whether it was reused, its ``status``
    (:data:`gearpi.api.STATUSES`) and one-line ``message``, and ``error``, the message of a run
    without a result (refused by a guard, or failed)."""

    run: Run
    path: Path
    ds: xr.Dataset | None = None
    seconds: float = 0.0
    cached: bool = False
    error: str | None = None
    cpu_s: float = float("nan")
    status: str = "ok"
    message: str = "ok"


@dataclass
class FigureOutcome:
    figure: Figure
    png: Path | None = None
    seconds: float = 0.0
    outcomes: list[Outcome] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    error: str | None = None


@dataclass
class Summary:
    """The whole set: per figure outcomes, the estimate, the measured wall time, the load."""

    level: Level
    out: Path
    figures: list[FigureOutcome]
    estimate_s: float
    wall_s: float = 0.0
    cpu_s: float = 0.0
    load: dict = field(default_factory=dict)
    computed: int = 0
    reused: int = 0
    report: Path | None = None

    @property
    def failed(self) -> list[str]:
        """Errors other than a missing 4D PI (which the figures handle by design)."""
        errs = [f"Fig. {f.figure.number}: {f.error}" for f in self.figures if f.error]
        errs += [f"{o.run.label}: {o.status}: {o.error}" for f in self.figures
                 for o in f.outcomes if o.error and not pi4d_missing(o)]
        return errs


def pi4d_missing(o: Outcome) -> bool:
    """A 4D PI run that failed (the engine for the second-order filter not available; not one
    a guard refused, which is reported).

    Parameters
    ----------
    o : Outcome
        The outcome of a run.

    Returns
    -------
    bool
        True for a failed PI run of a 4D (second-order filter) problem.
    """
    return o.status == "failed" and o.run.method == "pi" and o.run.dim == 4


# -- estimate --------------------------------------------------------------------------------
def run_units(run: Run) -> float:
    """The work of ``run``: PI node-steps (its grid's nodes times its steps, graded or not),
    MCS sample-steps (at its resolved sub-step).

    Parameters
    ----------
    run : Run
        The run.

    Returns
    -------
    float
        Node-steps (PI) or sample-steps (MCS).
    """
    from ..mcs.engine import step_times_for
    from ..problem import Problem
    from ..schedule import fixed_schedule

    problem = Problem.from_config(run.cfg)
    end = max(problem.save_times)
    if run.method == "pi":
        steps = (fixed_schedule(problem).size - 1 if problem.pi.stepping != "adaptive"
                 else end / problem.pi.dt)
        return math.prod(problem.grid.shape) * steps
    # the schedule's steps (case C's reference is graded as PI is: not end / dt)
    return problem.mcs.n_samples * (step_times_for(problem)[0].size - 1)


def run_cost_s(run: Run, rates: dict | None = None) -> float:
    """Expected seconds of ``run``: :data:`OVERHEAD_S` ``["run"]`` plus its work
    (:func:`run_units`) at ``rates`` (default :data:`RATES`).

    Parameters
    ----------
    run : Run
        The run.
    rates : dict, optional
        ``(method, dimension) ->`` node-steps or sample-steps per second.

    Returns
    -------
    float
        The expected wall time, s.
    """
    return OVERHEAD_S["run"] + run_units(run) / (rates or RATES)[(run.method, run.dim)]


def measured_rates(cache: ResultCache) -> dict:
    """:data:`RATES`, replaced by the median rate of the results already in the cache (each
    file holds its config and the wall time measured around its solver call, less
    :data:`OVERHEAD_S` ``["run"]``, at most half of it).

    Parameters
    ----------
    cache : ResultCache
        The result cache of the set.

    Returns
    -------
    dict
        ``(method, dimension) ->`` node-steps (PI) or sample-steps (MCS) per second.
    """
    import tomllib

    found: dict = {}
    for path in sorted(cache.folder.glob("*.nc")):
        try:
            with xr.open_dataset(path, engine="h5netcdf") as ds:
                method, wall, toml = ds.attrs["method"], ds.attrs[WALL_ATTR], ds.attrs["config"]
            run = Run(method, config_from_dict(tomllib.loads(toml)), "", "")
            units = run_units(run)
        except Exception:  # noqa: BLE001 - a file we cannot read does not calibrate
            continue
        if wall > 0:
            busy = max(wall - OVERHEAD_S["run"], 0.5 * wall)
            found.setdefault((method, run.dim), []).append(units / busy)
    return {**RATES, **{k: float(np.median(v)) for k, v in found.items()}}


def estimate_s(figs: Sequence[Figure], level: Level, cache: ResultCache) -> float:
    """Expected wall time of the set: runs not in the cache, counted once each (at the rates
    measured on the cached results, else :data:`RATES`), plus drawing.

    Parameters
    ----------
    figs : sequence of Figure
        The figures to produce.
    level : Level
        The numerical level.
    cache : ResultCache
        The result cache of the set.

    Returns
    -------
    float
        The expected wall time, s.
    """
    rates = measured_rates(cache)
    seen, total = set(), 0.0
    for fig in figs:
        total += OVERHEAD_S["figure"]
        if fig.kind == "basins":
            total += OVERHEAD_S["basins_per_1000"] * level.basins[0] * level.basins[1] / 1000
        for run in runs_for(fig, level):
            path = cache.path(run)
            if path in seen:
                continue
            seen.add(path)
            if not path.is_file() or cache.load(run) is None:
                total += run_cost_s(run, rates)
    return total


# -- running ---------------------------------------------------------------------------------
def execute(run: Run, cache: ResultCache, solver: Callable, memo: dict) -> Outcome:
    """The result of ``run``: from ``memo`` (this session), the cache, or the solver.

    Parameters
    ----------
    run : Run
        The run.
    cache : ResultCache
        The result cache of the set.
    solver : callable
        ``solver(cfg, method, progress=False)`` returning a result.
    memo : dict
        Outcomes of this session by result path; the new outcome is added.

    Returns
    -------
    Outcome
        The outcome (a solver error is caught and recorded, not raised).
    """
    path = cache.path(run)
    if path in memo:
        return memo[path]
    ds = cache.load(run)
    if ds is not None:
        out = Outcome(run, path, ds, float(ds.attrs.get(WALL_ATTR, float("nan"))), cached=True,
                      cpu_s=float(ds.attrs.get(CPU_ATTR, float("nan"))))
    else:
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            ds = solver(run.cfg, run.method, progress=False)
        except Exception as err:  # noqa: BLE001 - reported per run, the set goes on
            status, msg, _ = status_of(err)
            out = Outcome(run, path, None, time.perf_counter() - t0, error=msg, status=status,
                          message=msg)
            memo[path] = out
            return out
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        cache.store(run, ds, wall, cpu)
        out = Outcome(run, path, ds, wall, cpu_s=cpu)
    out.status, out.message, _ = status_of(ds)
    memo[path] = out
    return out


def basins_for(level: Level, cache: ResultCache):
    """Deterministic attractors and basins of the paper's gear (cached).

    Parameters
    ----------
    level : Level
        The numerical level.
    cache : ResultCache
        The result cache of the set.

    Returns
    -------
    result : gearpi.deterministic.BasinResult
        The attractors and basins on ``level.basins`` initial conditions.
    reused : bool
        Whether it came from the cache.
    """
    from ..deterministic import compute_basins

    cfg = config_from_dict(base_data("A", "F2", level, [10]))
    key = f"{level.basins}\n{cfg.model.model_dump_json()}\n{cfg.initial.model_dump_json()}"
    result = cache.load_object("basins", key)
    if result is None:
        result = compute_basins(cfg.gear(), cfg.initial.mean, cfg.initial.std, *level.basins)
        cache.store_object("basins", key, result)
        return result, False
    return result, True


def select(only: Sequence[int] | None) -> list[Figure]:
    """The catalogue entries numbered in ``only`` (all when None); ValueError if unknown.

    Parameters
    ----------
    only : sequence of int or None
        Figure numbers.

    Returns
    -------
    list of Figure
        The entries, in catalogue order.

    Raises
    ------
    ValueError
        A number not in the catalogue.
    """
    if not only:
        return list(CATALOGUE)
    wanted = {figure(n).number for n in only}
    return [f for f in CATALOGUE if f.number in wanted]


def _load() -> list[float]:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:  # pragma: no cover - not on every platform
        return []


def run_paper(out: str | Path, level: Level, *, only: Sequence[int] | None = None,
              solver: Callable | None = None, log: Callable[[str], None] = print,
              report: bool = True) -> Summary:
    """Produce the figures ``only`` (default ``level.figures``) of ``level`` in ``out``: the
    PNGs, the cached results in ``out/results``, and ``out/report.html``.
    ``solver(cfg, method, progress=)`` defaults to :func:`gearpi.api.solve`, under its guards:
    a run they refuse, or one they warn on, is reported with its message
    (``level.allow_loss``: a loss above the limit is then a warning). Progress goes to
    ``log``.

    Parameters
    ----------
    out : str or pathlib.Path
        The output folder (created).
    level : Level
        The numerical level.
    only : sequence of int, optional
        Figure numbers to produce (default the level's, ``level.figures``: all where None).
    solver : callable, optional
        ``solver(cfg, method, progress=)``; default :func:`gearpi.api.solve`.
    log : callable
        Receives the progress lines.
    report : bool
        Whether to write ``report.html`` and ``distances.md``.

    Returns
    -------
    Summary
        The figures' outcomes, the estimate, the measured times and the load.

    Raises
    ------
    ValueError
        A number of ``only`` not in the catalogue.
    """
    from .figures import draw_figure

    solver = functools.partial(solver or solve, allow_loss=level.allow_loss)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cache = ResultCache(out / "results")
    figs = select(only if only is not None else level.figures)
    est = estimate_s(figs, level, cache)
    summary = Summary(level, out, [], est, load={"start": _load(), "cpus": os.cpu_count()})
    log(f"gearpi paper ({level.describe()})")
    log(f"{len(figs)} figures; expected runtime about {_fmt(est)} on this machine "
        f"(load average {summary.load['start']}, {os.cpu_count()} CPUs)")
    t0, c0, memo = time.perf_counter(), time.process_time(), {}
    for k, fig in enumerate(figs, 1):
        fo = _one_figure(fig, level, cache, solver, memo, out, draw_figure, log,
                         f"[{k}/{len(figs)}]")
        summary.figures.append(fo)
    summary.wall_s = time.perf_counter() - t0
    summary.cpu_s = time.process_time() - c0
    summary.load["end"] = _load()
    outs = {o.path: o for f in summary.figures for o in f.outcomes}.values()
    summary.computed = sum(1 for o in outs if not o.cached and o.error is None)
    summary.reused = sum(1 for o in outs if o.cached)
    if report:
        from .report import write_report

        summary.report = write_report(summary)
        log(f"report: {summary.report}")
    log(f"done in {_fmt(summary.wall_s)} (expected {_fmt(est)}; CPU time "
        f"{_fmt(summary.cpu_s)}, load average now {summary.load['end']}): {summary.computed} runs "
        f"computed, {summary.reused} reused from {cache.folder}")
    return summary


def _one_figure(fig, level, cache, solver, memo, out, draw, log, tag) -> FigureOutcome:
    runs = runs_for(fig, level)
    log(f"{tag} Fig. {fig.number}: {fig.caption} ({len(runs)} runs)")
    t0 = time.perf_counter()
    fo = FigureOutcome(fig)
    for run in runs:
        known = cache.path(run) in memo
        o = execute(run, cache, solver, memo)
        fo.outcomes.append(o)
        if not known:
            state = ("reused" if o.cached else f"{o.status}: {o.error}" if o.error
                     else f"{o.seconds:.1f} s (CPU {o.cpu_s:.1f} s)")
            if o.status == "warning":
                state += f"; {o.message}"
            log(f"    {run.label}: {state}")
    try:
        basins = None
        if fig.kind in ("basins", "joint"):
            basins, reused = basins_for(level, cache)
            fo.notes.append("basins reused from cache" if reused else "basins computed")
        fo.png, notes = draw(fig, fo.outcomes, basins, level, out)
        fo.notes += notes
    except Exception as err:  # noqa: BLE001 - one broken figure must not lose the others
        fo.error = f"{type(err).__name__}: {err}".splitlines()[0]
    fo.seconds = time.perf_counter() - t0
    log(f"    -> {fo.png.name if fo.png else 'no figure: ' + str(fo.error)} "
        f"({fo.seconds:.1f} s)")
    return fo


def _fmt(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.1f} min"
