"""Parameter sweeps on dask.distributed (issue 7): one run per point, one NetCDF for all.

``gearpi sweep CONFIG.toml --param model.Omega_h=0.5:1.5:21 -o OUT.nc`` runs every point of
the Cartesian product of the ``--param`` ranges (``numpy.linspace(start, stop, n)`` each)
through :func:`gearpi.api.solve` with the overridden config, adds the reliability measures
(:func:`gearpi.reliability.add_reliability`) and stacks the marginals and measures with one
dimension per swept key (named by its last component, e.g. ``Omega_h``; the full dotted key
where two would clash). The time axis becomes ``save`` (index of the save time) with the model
time of each point in the variable ``time``, as sweeping ``Omega_h`` with times in periods
gives every point other model times.

Scheduling: a loopback ``LocalCluster`` (``host="127.0.0.1"``, one single-threaded process per
worker; dask also sets ``OMP/MKL/OPENBLAS_NUM_THREADS=1`` in its workers) or an existing
cluster by address; each task sets numba to one thread so workers do not oversubscribe cores.

Caching: every finished point is written to ``OUT.points/<hash>.nc`` next to the output, the
hash (SHA-256 of the method and the point's full TOML config) naming the point. A rerun reads
the cached points and computes only the missing ones; a point refused by a guard or failed is
reported (its message in ``point_error``), the others are kept, and the sweep file marks it in
``point_ok``. Every point's status (:data:`gearpi.api.STATUSES`: a guard's warning or refusal
is not "ok") and its one-line message are in ``point_status`` and ``point_message``.
"""

from __future__ import annotations

import copy
import itertools
import math
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np
import xarray as xr
from tqdm.auto import tqdm

from . import __version__
from .api import METHODS, solve, status_of
from .checkpoint import config_hash
from .cluster import dask_client
from .config import Config, apply_overrides, config_from_dict, load_config
from .errors import ConfigError, SweepError
from .first_passage import mean_time_stderr
from .grid import resolve_grid
from .io import read_cached, source_digest, write_result
from .reliability import add_reliability

Solver = Callable[[Config], xr.Dataset]

#: variables of a point result carried into the sweep file (those present in every point)
SWEEP_VARS = (
    "mass", "pdf_x1", "pdf_x2", "pdf_x3", "pdf_x4",
    "p_contact_loss", "p_backside_impact", "p_regime", "exceedance", "upcrossing_rate",
    "downcrossing_rate", "contact_loss_rate", "contact_loss_per_period",
    "contact_loss_last_period", "x1_quantile",
    "x1_mean", "x1_std", "x1_rms",
)
#: coordinates a point result shares with the others when their values agree
SHARED_COORDS = ("x1", "x2", "x3", "x4", "level", "quantile", "regime")
PARAM_FORMAT = "section.key=start:stop:n"
#: significant digits kept of a swept value
SIGNIFICANT = 12


@dataclass(frozen=True)
class Param:
    """One swept key: the dotted ``key`` (``"model.Omega_h"``) and its ``values``."""

    key: str
    values: tuple

    @property
    def path(self) -> list[str]:
        """The dotted key split: ``["model", "Omega_h"]``."""
        return self.key.split(".")


def parse_param(text: str) -> Param:
    """``"section.key=start:stop:n"`` -> :class:`Param` with ``numpy.linspace(start, stop,
    n)`` rounded to :data:`SIGNIFICANT` digits (0.85, not 0.8500000000000001: readable
    labels, stable hashes), integers when start and stop are integers and every value is
    one.

    Parameters
    ----------
    text : str
        One ``--param`` item, ``"section.key=start:stop:n"``.

    Returns
    -------
    Param
        The key and its ``n`` values.

    Raises
    ------
    gearpi.errors.SweepError
        Not of the form ``section.key=start:stop:n``, a bound that is not a finite number,
        or ``n`` not an integer >= 1.
    """
    where = f"--param {text!r}"
    if "=" not in text:
        raise SweepError(f"{where}: expected {PARAM_FORMAT}, e.g. model.Omega_h=0.5:1.5:21")
    key, spec = (s.strip() for s in text.split("=", 1))
    path = key.split(".")
    if len(path) < 2 or not all(p.strip() == p and p for p in path):
        raise SweepError(f"{where}: key {key!r} must be section.key, e.g. model.Omega_h")
    parts = spec.split(":")
    if len(parts) != 3:
        raise SweepError(f"{where}: value {spec!r} must be start:stop:n, e.g. 0.5:1.5:21")
    start, stop = (_number(key, name, s) for name, s in zip(("start", "stop"), parts[:2],
                                                              strict=True))
    try:
        n = int(parts[2])
    except ValueError:
        n = 0
    if n < 1 or parts[2].strip() != str(n):
        raise SweepError(f"--param {key}: n = {parts[2]!r}: allowed: an integer >= 1")
    values = np.linspace(start, stop, n)
    if all(isinstance(v, int) for v in (start, stop)) and np.all(values == np.round(values)):
        return Param(key, tuple(int(round(v)) for v in values))
    return Param(key, tuple(float(f"{v:.{SIGNIFICANT}g}") for v in values))


def _number(key: str, name: str, text: str):
    try:
        value = tomllib.loads(f"v = {text.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = None
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise SweepError(f"--param {key}: {name} = {text!r}: allowed: a finite number")
    return value


def dim_names(params: Sequence[Param]) -> list[str]:
    """Dimension per param: the key's last component, or the whole key (dots as ``_``) for
    keys whose last components clash.

    Parameters
    ----------
    params : sequence of Param
        The swept keys, in order.

    Returns
    -------
    list of str
        One dimension name per param.
    """
    last = [p.path[-1] for p in params]
    return [n if last.count(n) == 1 else p.key.replace(".", "_") for n, p in
            zip(last, params, strict=True)]


def check_params(params: Sequence[Param]) -> None:
    """Refuse an empty list of params or a key given twice.

    Parameters
    ----------
    params : sequence of Param
        The swept keys, in order.

    Raises
    ------
    gearpi.errors.SweepError
        No param, or a key given twice.
    """
    keys = [p.key for p in params]
    if not params:
        raise SweepError(f"--param is required: {PARAM_FORMAT}, e.g. model.Omega_h=0.5:1.5:21")
    for k in keys:
        if keys.count(k) > 1:
            raise SweepError(f"--param {k}: given twice; allowed: each key once")


# -- points -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Point:
    """One sweep point: its ``index`` in the param grid, ``values`` and validated ``cfg``."""

    index: tuple[int, ...]
    values: tuple
    cfg: Config
    label: str

    def hash(self, method: str) -> str:
        """The point's cache key (:func:`point_hash`).

        Parameters
        ----------
        method : str
            The method that computes the point.

        Returns
        -------
        str
            16 hex digits.
        """
        return point_hash(self.cfg, method)


def point_hash(cfg: Config, method: str) -> str:
    """16 hex digits of SHA-256 over the method and the full TOML config of the point.

    Parameters
    ----------
    cfg : gearpi.config.Config
        The point's configuration.
    method : str
        The method that computes it.

    Returns
    -------
    str
        16 hex digits.
    """
    return config_hash(cfg.to_toml(), method)[:16]


def _set(data: dict, path: list[str], value) -> dict:
    node = data
    for k in path[:-1]:
        node = node.setdefault(k, {})
        if not isinstance(node, dict):
            raise SweepError(f"--param {'.'.join(path)}: {k} is not a section")
    node[path[-1]] = value
    return data


def make_points(base: dict, params: Sequence[Param]) -> list[Point]:
    """Every point of the Cartesian product of ``params`` over the raw config ``base``
    (validated; a bad value is a :class:`SweepError` naming the point).

    Parameters
    ----------
    base : dict
        The raw configuration (parsed TOML).
    params : sequence of Param
        The swept keys, in order.

    Returns
    -------
    list of Point
        The points, in C order of the param grid (the last param fastest), on common
        ``(x1, x2)`` axes where the default grid would differ between points.

    Raises
    ------
    gearpi.errors.SweepError
        Bad params, a swept key under a value that is not a section, or a point whose
        configuration does not validate.
    """
    check_params(params)
    points = []
    for index in itertools.product(*(range(len(p.values)) for p in params)):
        values = tuple(p.values[i] for p, i in zip(params, index, strict=True))
        data = copy.deepcopy(base)
        for p, v in zip(params, values, strict=True):
            _set(data, p.path, v)
        label = ", ".join(f"{p.key}={v!r}" for p, v in zip(params, values, strict=True))
        try:
            cfg = config_from_dict(data)
        except ConfigError as err:
            raise SweepError(f"sweep point {label}: {err}") from None
        points.append(Point(index, values, cfg, label))
    return _common_xgrid(points)


def _common_xgrid(points: list[Point]) -> list[Point]:
    """Give every point the same (x1, x2) axes, so that their PDFs stack: where the default
    grid differs between points (its bounds follow each point's orbits and noise,
    :func:`gearpi.grid.default_xbox`), the union of the points' boxes with the largest node
    count. Axes given in full in the base config or swept are left as they are."""
    grids = [resolve_grid(pt.cfg) for pt in points]
    fixed = {}
    for name in ("x1", "x2"):
        axes = [g[name] for g in grids]
        if all(a == axes[0] for a in axes):
            continue
        fixed[name] = {"min": min(a.min for a in axes), "max": max(a.max for a in axes),
                       "n": max(a.n for a in axes)}
    if not fixed:
        return points
    out = []
    for pt in points:
        data = tomllib.loads(pt.cfg.to_toml())
        grid = data.setdefault("grid", {})
        for name, axis in fixed.items():
            given = getattr(pt.cfg.grid, name)
            if given is not None and None not in (given.min, given.max, given.n):
                continue  # given (or swept) in full: the user's axis
            grid[name] = {**axis, **{k: v for k, v in (given.model_dump() if given else {}
                                                       ).items() if v is not None}}
        out.append(Point(pt.index, pt.values, config_from_dict(data), pt.label))
    return out


def load_base(path: str | Path, overrides: Sequence[str] = ()) -> dict:
    """The raw config of ``path`` with ``--set`` overrides, validated (:class:`ConfigError`
    on bad input) but kept as a dict so a swept key may be any key, ``[physical]`` too.

    Parameters
    ----------
    path : str or pathlib.Path
        The TOML file.
    overrides : sequence of str
        ``"section.key=value"`` items (``--set``).

    Returns
    -------
    dict
        The parsed TOML with the overrides applied.

    Raises
    ------
    gearpi.errors.ConfigError
        The file or an override is not a valid configuration.
    """
    load_config(path, list(overrides))  # every error, one line, before any work
    data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    return apply_overrides(data, list(overrides))


# -- running ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class ApiSolver:
    """The default per-point solver: :func:`gearpi.api.solve` with ``method`` (picklable),
    under its guards (``allow_loss``: a loss above the limit is a warning, not a refusal)."""

    method: str = "pi"
    allow_loss: bool = False

    def __call__(self, cfg: Config) -> xr.Dataset:
        return solve(cfg, self.method, progress=False, allow_loss=self.allow_loss)


def require_method(method: str) -> None:
    """:class:`SweepError` unless ``method`` is one of :data:`gearpi.api.METHODS`.

    Parameters
    ----------
    method : str
        The method name.

    Raises
    ------
    gearpi.errors.SweepError
        An unknown method.
    """
    if method not in METHODS:
        raise SweepError(f"--method = {method!r}: allowed: {', '.join(METHODS)}")


def run_point(solver: Solver, cfg: Config, single_thread: bool = True):
    """The task of one point.

    Parameters
    ----------
    solver : callable
        ``cfg -> result Dataset`` (:class:`ApiSolver` by default).
    cfg : Config
        The point's config.
    single_thread : bool
        numba on one thread (the worker is one core).

    Returns
    -------
    tuple
        ``(status, dataset with the reliability measures)`` for a result (status ``"ok"`` or
        ``"warning"``), ``(status, one-line message)`` without one (``"refused"`` by a guard,
        ``"failed"``; :func:`gearpi.api.status_of`). Never raises. The measures are added
        here only to a custom solver's result that lacks them (the default solver's has
        them already: computed once).
    """
    if single_thread:
        import numba

        numba.set_num_threads(1)
    try:
        ds = solver(cfg)
        if "p_regime" not in ds:
            ds = add_reliability(ds)
    except Exception as err:  # every failure of a point is reported, never fatal
        status, message, _ = status_of(err)
        return status, message
    return status_of(ds)[0], ds


@dataclass
class SweepReport:
    """What a sweep did: the stacked ``dataset`` and the labels of the points ``computed``,
    read from the cache (``cached``) and without a result (``failed``: label -> message),
    each point's ``status`` (label -> :data:`gearpi.api.STATUSES`) and the messages of the
    points with a result and a warning (``warned``: label -> message)."""

    dataset: xr.Dataset | None
    output: Path
    computed: list[str] = field(default_factory=list)
    cached: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)
    status: dict[str, str] = field(default_factory=dict)
    warned: dict[str, str] = field(default_factory=dict)

    def summary(self) -> str:
        """One line: the point counts.

        Returns
        -------
        str
            Points computed, cached, failed (refused by a guard) and with warnings.
        """
        n = len(self.computed) + len(self.cached) + len(self.failed)
        refused = sum(1 for s in self.status.values() if s == "refused")
        return (f"sweep: {n} points: {len(self.computed)} computed, {len(self.cached)} cached, "
                f"{len(self.failed)} failed ({refused} refused by a guard), "
                f"{len(self.warned)} with warnings")


def cache_dir(output: str | Path) -> Path:
    """The folder of per-point results next to ``output``: ``OUT.nc`` -> ``OUT.points``.

    Parameters
    ----------
    output : str or pathlib.Path
        The sweep's output file.

    Returns
    -------
    pathlib.Path
        The folder (not created).
    """
    output = Path(output)
    return output.with_name(output.stem + ".points")


def _cached(path: Path, method: str) -> xr.Dataset | None:
    """The cached point at ``path`` if it is a readable result of ``method`` with the
    reliability measures, else None (computed again)."""
    ds = read_cached(path, method)
    return ds if ds is not None and "p_regime" in ds else None


def run_sweep(base: dict, params: Sequence[Param], output: str | Path, *, method: str = "pi",
              solver: Solver | None = None, workers: int | None = None,
              scheduler: str | None = None, progress: bool = True,
              allow_loss: bool = False) -> SweepReport:
    """Run (or complete) the sweep of ``params`` over the raw config ``base`` and write the
    stacked result to ``output``. Points already in :func:`cache_dir` are not run again.

    Parameters
    ----------
    base : dict
        The raw config (:func:`load_base`).
    params : sequence of Param
        The swept keys and their values (all combinations).
    output : str or Path
        The sweep NetCDF file.
    method : {"pi", "mcs"}
        The method of the default solver, and the name of the cached points.
    solver : callable, optional
        ``cfg -> result Dataset`` (default :class:`ApiSolver` ``(method, allow_loss)``; a
        custom solver passes the ``method`` its results carry).
    workers : int, optional
        Size of the loopback LocalCluster (default: cores, at most the points to run; ``0``:
        in this process, one point after the other).
    scheduler : str, optional
        Address of an existing cluster instead.
    progress : bool
        Show a progress bar.
    allow_loss : bool
        The default solver's: a point that lost more than the guard's limit through a face
        is then a warning, not refused.

    Returns
    -------
    SweepReport
        The stacked dataset and every point's status and message.

    Raises
    ------
    SweepError
        Bad sweep input (before any work).
    """
    if workers is not None and scheduler is not None:
        raise SweepError("--workers and --scheduler exclude each other; give one")
    if workers is not None and workers < 0:
        raise SweepError(f"workers = {workers}: allowed: >= 1, or 0 (in this process)")
    points = make_points(base, params)
    if solver is None:
        require_method(method)
        solver = ApiSolver(method, allow_loss)
    folder = cache_dir(output)
    folder.mkdir(parents=True, exist_ok=True)
    report = SweepReport(None, Path(output))
    results: dict[tuple, xr.Dataset] = {}
    todo = _read_cache(points, folder, method, report, results)
    bar = tqdm(total=len(todo), unit="point", desc="sweep", disable=not progress)
    done = partial(_done, report, results, folder, method, bar)
    try:
        if todo and workers == 0:
            for pt in todo:
                done(pt, *run_point(solver, pt.cfg, single_thread=False))
        elif todo:
            _run_dask(todo, solver, workers, scheduler, done)
    finally:
        bar.close()
    report.dataset = stack(points, params, results, report.failed, base, method,
                           report.status)
    write_result(report.dataset, output)
    return report


def _read_cache(points: list[Point], folder: Path, method: str, report: SweepReport,
                results: dict) -> list[Point]:
    """Put the points cached in ``folder`` into ``results`` and ``report``; the others, to
    run."""
    todo = []
    for pt in points:
        ds = _cached(folder / f"{pt.hash(method)}.nc", method)
        if ds is None:
            todo.append(pt)
        else:
            results[pt.index] = ds
            report.cached.append(pt.label)
            _record(report, pt, ds)
    return todo


def _done(report: SweepReport, results: dict, folder: Path, method: str, bar, pt: Point,
          status: str, value) -> None:
    """A point's task returned (:func:`run_point`): cache and record its result, or record
    why it has none; one line on the progress bar unless it is "ok"."""
    bar.update(1)
    if isinstance(value, xr.Dataset):
        write_result(value, folder / f"{pt.hash(method)}.nc")
        results[pt.index] = value
        report.computed.append(pt.label)
        _record(report, pt, value)
        if status == "warning":
            bar.write(f"point {pt.label}: {report.warned[pt.label]}")
    else:
        report.failed[pt.label] = value
        report.status[pt.label] = status
        bar.write(f"point {pt.label} {status}: {value}")


def _record(report: SweepReport, pt: Point, ds: xr.Dataset) -> None:
    """The status of a point with a result (computed or cached)."""
    status, message, _ = status_of(ds)
    report.status[pt.label] = status
    if status == "warning":
        report.warned[pt.label] = message


def _run_dask(todo: list[Point], solver: Solver, workers, scheduler, done) -> None:
    import os

    from dask.distributed import as_completed

    n = workers or max(1, min(os.cpu_count() or 1, len(todo)))
    with dask_client(n, scheduler) as client:
        futures = {client.submit(run_point, solver, pt.cfg, pure=False): pt for pt in todo}
        for fut in as_completed(futures):
            if fut.status == "error":  # the worker died (the task itself never raises)
                done(futures[fut], *status_of(fut.exception())[:2])
            else:
                done(futures[fut], *fut.result())


# -- stacking ---------------------------------------------------------------------------------
def _shared_coords(oks: list[xr.Dataset]) -> dict:
    """Coordinates equal in every point (values), by name."""
    out = {}
    for name in SHARED_COORDS:
        vals = [ds[name].values for ds in oks if name in ds.coords]
        if len(vals) == len(oks) and all(v.shape == vals[0].shape and np.array_equal(v, vals[0])
                                          for v in vals):
            out[name] = oks[0][name]
    return out


def stack(points: list[Point], params: Sequence[Param], results: dict, failed: dict,
          base: dict, method: str, status: dict | None = None) -> xr.Dataset:
    """One Dataset over the param grid: dims ``(*params, save, ...)``; failed or missing
    points are NaN with ``point_ok = False``; ``status``: label -> the status of a point
    without a result (``point_status``; a result's own is read from it).

    Parameters
    ----------
    points : list of Point
        The points (:func:`make_points`).
    params : sequence of Param
        The swept keys, in order.
    results : dict
        Point index -> its result.
    failed : dict of str to str
        Point label -> error message.
    base : dict
        The raw base configuration (stored in the attributes).
    method : str
        The method of the points.
    status : dict of str to str, optional
        Point label -> status, for points without a result.

    Returns
    -------
    xarray.Dataset
        The stacked sweep result.
    """
    dims = dim_names(params)
    shape = tuple(len(p.values) for p in params)
    oks = [results[pt.index] for pt in points if pt.index in results]
    coords = {d: (d, np.asarray(p.values)) for d, p in zip(dims, params, strict=True)}
    ds = xr.Dataset(coords=coords)
    for d, p in zip(dims, params, strict=True):
        ds[d].attrs.update(long_name=f"swept config key {p.key}", key=p.key)
    ok = np.zeros(shape, dtype=bool)
    errors = np.full(shape, "", dtype=object)
    files = np.full(shape, "", dtype=object)
    statuses = np.full(shape, "", dtype=object)
    messages = np.full(shape, "", dtype=object)
    for pt in points:
        ok[pt.index] = pt.index in results
        errors[pt.index] = failed.get(pt.label, "" if ok[pt.index] else "not run")
        files[pt.index] = f"{pt.hash(method)}.nc"
        if ok[pt.index]:
            statuses[pt.index], messages[pt.index], _ = status_of(results[pt.index])
        else:
            statuses[pt.index] = (status or {}).get(pt.label, "failed")
            messages[pt.index] = errors[pt.index]
    ds["point_ok"] = (dims, ok)
    ds["point_error"] = (dims, errors.astype(str))
    ds["point_status"] = (dims, statuses.astype(str))
    ds["point_status"].attrs["long_name"] = "ok, warning, refused (by a guard) or failed"
    ds["point_message"] = (dims, messages.astype(str))
    ds["point_message"].attrs["long_name"] = "the point's status in one line"
    ds["point_file"] = (dims, files.astype(str))
    ds["point_ok"].attrs["long_name"] = "the point's run finished"
    ds["point_file"].attrs["long_name"] = "the point's result in the cache folder"
    if oks:
        ds = _stack_vars(ds, points, results, oks, dims, shape)
    ds.attrs.update(method=method, gearpi_version=__version__, source_digest=source_digest(),
                    config=config_from_dict(base).to_toml(),
                    sweep_keys=" ".join(p.key for p in params), n_points=len(points),
                    n_failed=int((~ok).sum()))
    return ds


def _stack_vars(ds, points, results, oks, dims, shape):
    shared = _shared_coords(oks)
    first = oks[0]
    n_save = first.sizes["time"]
    same_times = all(r.sizes["time"] == n_save for r in oks)
    names = [v for v in SWEEP_VARS if all(v in r for r in oks)]
    if same_times:
        names.append("time")
    for name in names:
        var = first[name]
        vdims = tuple("save" if d == "time" else d for d in var.dims)
        if any(d not in shared and d != "time" for d in var.dims) or not same_times:
            continue  # an axis that differs between points (or differing save counts)
        data = np.full(shape + var.shape, np.nan)
        for pt in points:
            if pt.index in results:
                data[pt.index] = results[pt.index][name].transpose(*var.dims).values
        ds[name] = (tuple(dims) + vdims, data)
        ds[name].attrs.update(var.attrs)
    ds = ds.assign_coords({k: v for k, v in shared.items() if k in ds.dims})
    ds = _stack_survival(ds, points, results, oks, dims, shape)  # [first_passage], issue 18
    if "time" in ds:
        ds["time"].attrs.update(long_name="model time of the save", units="1")
    ds["t_p"] = (tuple(dims), np.full(shape, np.nan))
    for pt in points:
        if pt.index in results:
            ds["t_p"][pt.index] = pt.cfg.gear().t_p
    ds["t_p"].attrs.update(long_name="mesh period 2 pi / Omega_h", units="1")
    return ds


def _stack_survival(ds, points, results, oks, dims, shape):
    """[first_passage] results: the survival at each point's end time, ``survival_end``
    (and MCS's band, ``survival_end_lower/upper``): the step times differ between points,
    so the end value is stacked, not the curve. And each point's mean time to the event
    ``mean_time_to_event`` (its ``fp_mean_time``, model time: NaN for a run shorter than the
    tail rate's periods, inf for a settled survival) with ``mean_time_to_event_stderr``: PI
    the tail rate's spread (``fp_mean_time_stderr``), MCS that and the sampling error
    (``fp_mean_time_sampling_stderr``) in quadrature."""
    for name in ("survival", "survival_lower", "survival_upper"):
        if not all(name in r for r in oks):
            continue
        data = np.full(shape, np.nan)
        for pt in points:
            if pt.index in results:
                data[pt.index] = float(results[pt.index][name].values[-1])
        out = name.replace("survival", "survival_end")
        ds[out] = (tuple(dims), data)
        ds[out].attrs.update(long_name=f"{name} at the point's end time", units="1")
    if not all("survival" in r for r in oks):
        return ds
    ds.attrs["fp_event"] = oks[0].attrs.get("fp_event", "")
    mean, se = np.full(shape, np.nan), np.full(shape, np.nan)
    for pt in points:
        if pt.index in results:
            a = results[pt.index].attrs
            mean[pt.index] = a.get("fp_mean_time", np.nan)
            se[pt.index] = mean_time_stderr(a)
    ds["mean_time_to_event"] = (tuple(dims), mean)
    ds["mean_time_to_event"].attrs.update(
        long_name="mean time to the event E[T] (exponential tail past the end; inf: the "
                  "survival settled)", units="1")
    ds["mean_time_to_event_stderr"] = (tuple(dims), se)
    ds["mean_time_to_event_stderr"].attrs.update(
        long_name="standard error of mean_time_to_event (tail rate's spread; MCS: and the "
                  "sampling error, in quadrature)", units="1")
    return ds
