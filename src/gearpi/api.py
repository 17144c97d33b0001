"""The one way to run a method: :func:`solve` resolves the grid, runs the engine (or its
steady-state driver) under the guards and returns the result with its status.

Every result carries ``attrs["status"]`` (:data:`STATUSES`: ``"ok"`` or ``"warning"``), a
one-line ``status_message`` and the guard's figures (``status_max_face_loss``, the largest
probability lost through one face, and ``status_face``, that face); every warning is one line
of ``attrs["warnings"]``. A run that gives no result raises: a guard's refusal is a
:class:`~gearpi.errors.GuardError` (status ``"refused"``, its ``figures``), anything else is
``"failed"``; :func:`status_of` turns either into ``(status, message, figures)``, which the
CLI, sweeps and the paper runner report alike.
"""

from __future__ import annotations

from collections.abc import Callable

import numba
import xarray as xr

from .checkpoint import Checkpointer
from .config import Config
from .guards import (
    GuardError,
    StepGuard,
    check_finite_result,
    face_losses,
    loss_messages,
    resolution_warnings,
)
from .mcs import solve_mcs
from .mcs.stationary import solve_mcs_stationary
from .pi import solve_pi
from .pi.stationary import solve_pi_stationary
from .problem import Problem
from .reliability import add_reliability

METHODS = ("pi", "mcs")
#: (method, to the steady state) -> the function that runs it
ENGINES = {("pi", False): solve_pi, ("pi", True): solve_pi_stationary,
           ("mcs", False): solve_mcs, ("mcs", True): solve_mcs_stationary}
#: the status of a run: a result (``ok``, ``warning``) or none (``refused`` by a guard,
#: ``failed``: an error of the run)
STATUSES = ("ok", "warning", "refused", "failed")


def solve(cfg: Config, method: str = "pi", *, progress: bool = True, reliability: bool = True,
          checkpoint: Checkpointer | None = None, allow_loss: bool = False,
          log: Callable[[str], None] | None = None, **options) -> xr.Dataset:
    """Evolve the response PDF of ``cfg`` with ``method`` under the guards.

    Parameters
    ----------
    cfg : Config
        The run; ``[time] end = "stationary"`` runs to the periodic steady state
        (:mod:`gearpi.stationary`).
    method : {"pi", "mcs"}
        Path integration or Monte Carlo.
    progress : bool
        Show the engine's progress bar.
    reliability : bool
        Add the measures of :func:`gearpi.reliability.add_reliability` (from the PDFs; an MCS
        result also holds the same measures counted from its paths, ``*_counted``).
    checkpoint : Checkpointer, optional
        Checkpoint and stop-on-signal control (:mod:`gearpi.checkpoint`); default: one
        without a folder, which only carries the per-step guard. A ``guard`` already set on
        it runs after the loss guard at every step.
    allow_loss : bool
        Accept a loss above :data:`gearpi.guards.LOSS_HARD` through a face (a warning instead
        of a refusal).
    log : callable, optional
        Called with each warning line as soon as it is known (the CLI prints them).
    **options
        Passed to the engine (MCS: ``workers``, ``scheduler``; PI: ``pullback``).

    Returns
    -------
    xarray.Dataset
        The result (:func:`gearpi.io.make_result`), with ``status`` ``"ok"`` or ``"warning"``,
        ``status_message``, ``status_max_face_loss``, ``status_face`` and ``warnings`` (one
        line per warning) in its attributes.

    Raises
    ------
    ConfigError
        A ``[grid]`` axis given in part whose defaults do not fit it.
    GuardError
        A guard refused the run (probability lost through a face above the limit, NaN/Inf in
        the PDF or the samples); ``figures`` holds its numbers.
    CheckpointError, Interrupted
        From the checkpoint control (a checkpoint that cannot be written or read, a signal).
    ValueError
        An unknown ``method``.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    log = log or (lambda line: None)
    problem = Problem.from_config(cfg)  # the engines see the problem, never the config
    grid = problem.grid
    if checkpoint is None:
        checkpoint = Checkpointer(None, cfg.to_toml(), method)
    resumed = checkpoint.resume and checkpoint.exists()
    notes = resolution_warnings(problem) if method == "pi" else []
    for line in notes:
        log(line)
    ds = _run_guarded(ENGINES[method, problem.stationary], problem, checkpoint,
                      StepGuard(grid, t_p=problem.t_p, allow=allow_loss), progress=progress,
                      **options)
    check_finite_result(ds)
    losses = face_losses(ds)
    loss_lines = loss_messages(losses, grid, allow=allow_loss)
    for line in loss_lines:
        log(line)
    if notes or loss_lines:
        ds.attrs["warnings"] = "\n".join(filter(None, [ds.attrs.get("warnings"), *notes,
                                                       *loss_lines]))
    _set_status(ds, losses, loss_lines)
    ds.attrs.setdefault("numba_threads", numba.get_num_threads())
    ds.attrs["resumed"] = int(resumed)  # 1: continued from a checkpoint (same numbers)
    if reliability:
        ds = add_reliability(ds)
    return ds


def _run_guarded(engine: Callable, problem: Problem, checkpoint: Checkpointer,
                 step_guard: StepGuard, **options) -> xr.Dataset:
    """``engine(problem, checkpoint=checkpoint, **options)`` with ``step_guard`` checking
    every step before the guard the caller set on ``checkpoint``, which is put back after the
    run (a second solve with the same checkpoint control guards once again)."""
    own = checkpoint.guard

    def both(stats: dict) -> None:  # a guard the caller set runs after the loss guard
        step_guard(stats)
        own(stats)

    checkpoint.guard = step_guard if own is None else both
    try:
        return engine(problem, checkpoint=checkpoint, **options)
    finally:
        checkpoint.guard = own


def _set_status(ds: xr.Dataset, losses: dict[str, float], loss_lines: list[str]) -> None:
    """The status attributes of a result (module docstring) from its ``warnings``; the
    message is the first loss warning, else the first warning."""
    lines = [ln for ln in ds.attrs.get("warnings", "").splitlines() if ln.strip()]
    face, loss = max(((f, v) for f, v in losses.items()), key=lambda fv: fv[1],
                     default=("", 0.0))
    first = (loss_lines or lines or ["ok"])[0]
    more = f" (and {len(lines) - 1} more warnings)" if len(lines) > 1 else ""
    ds.attrs.update(status="warning" if lines else "ok", status_message=first + more,
                    status_max_face_loss=float(loss), status_face=face)


def status_of(result: xr.Dataset | BaseException) -> tuple[str, str, dict]:
    """``(status, one-line message, figures)`` of a result or of the error a run raised.

    Parameters
    ----------
    result : xarray.Dataset or BaseException
        What :func:`solve` returned (a result without a ``status`` attribute, e.g. an older
        cached file, counts as ``"ok"``) or raised (:class:`~gearpi.errors.GuardError`:
        ``"refused"``; anything else ``"failed"``, the message led by the error's type).

    Returns
    -------
    tuple of (str, str, dict)
        One of :data:`STATUSES`, the message, and the guard's figures.
    """
    if isinstance(result, GuardError):
        return "refused", str(result).splitlines()[0], dict(result.figures)
    if isinstance(result, BaseException):
        return "failed", f"{type(result).__name__}: {result}".splitlines()[0], {}
    attrs = result.attrs
    figures = {k.removeprefix("status_"): attrs[k] for k in ("status_max_face_loss",
                                                              "status_face") if k in attrs}
    return attrs.get("status", "ok"), attrs.get("status_message", "ok"), figures
