"""``solve_mcs``: run the chunks (locally or on dask) and assemble the result Dataset."""

from __future__ import annotations

import time

import numba as nb
import numpy as np
import xarray as xr
from tqdm.auto import tqdm

from ..checkpoint import CheckpointRefused
from ..cluster import dask_client
from ..io import make_result
from ..problem import Problem, as_problem
from ..reliability import REGIMES
from .engine import (
    BATCH_PER_THREAD,
    CHUNKS_PER_TASK,
    Plan,
    Tally,
    _dask_task,
    make_plan,
    run_chunks,
)


def solve_mcs(problem: Problem, *, progress: bool = True, workers: int | None = None,
              scheduler: str | None = None, step_times=None, checkpoint=None) -> xr.Dataset:
    """Monte Carlo estimate of the response PDF of ``problem`` (the result contract of
    :func:`gearpi.io.make_result`; no guards: those are :func:`gearpi.api.solve`'s).

    ``problem``: :meth:`~gearpi.problem.Problem.from_config` (a Config is turned into one).
    ``[mcs] n_samples`` paths of scheme ``[mcs] scheme`` ("rkm": the chain PI approximates,
    on PI's schedule or on ``step_times`` (model time, e.g. a PI run's steps); "reference":
    the independent fine scheme, see :mod:`gearpi.mcs.kernels`), from the initial PDF of
    eq. (20) with the filter stationary. Local runs use numba's threads; ``workers=N`` a
    loopback dask LocalCluster of N single-threaded processes; ``scheduler`` an existing
    cluster's address. The same seed gives the identical result in every case.

    Result: histograms on the grid's nodes (bins centred on the nodes) as densities; a sample
    is binned only inside the whole grid box, so every PDF integrates (rectangle rule) to
    ``mass`` = 1 - ``outside_fraction``, like PI's; ``outside_below/above(time, axis)`` say
    through which face; ``state_mean``, ``state_cov`` (all samples) and ``state_mean_stderr``.

    ``checkpoint``: a :class:`gearpi.checkpoint.Checkpointer` (or None): the merged tally and
    the next chunk are saved through it; a resumed run skips the merged chunks. Chunks are
    merged strictly in chunk order, so a resumed run is bit-identical to an uninterrupted one.

    ``[time] end = "stationary"`` is the steady-state driver's,
    :func:`gearpi.mcs.stationary.solve_mcs_stationary` (:func:`gearpi.api.solve` picks it).

    Parameters
    ----------
    problem : Problem
        The run (a Config is turned into one); not a steady-state run.
    progress : bool, optional
        Show a progress bar over the chunks.
    workers : int, optional
        Run on a loopback dask LocalCluster of this many single-threaded processes.
    scheduler : str, optional
        Run on the dask cluster at this address.
    step_times : array_like, optional
        rkm only: the step times (model time, from 0, increasing).
    checkpoint : Checkpointer, optional
        Save the merged tally through it, and resume from it.

    Returns
    -------
    xarray.Dataset
        The result (method ``"mcs"``): PDFs on the grid at the save times (model units),
        mass, outside fractions, moments and the counted reliability measures.

    Raises
    ------
    ValueError
        A steady-state run (``[time] end = "stationary"``), or ``step_times`` that do not
        fit (:func:`gearpi.mcs.engine.make_plan`).
    CheckpointRefused
        The checkpoint holds no counts of the reliability measures (an older one).
    """
    problem = as_problem(problem)
    if problem.stationary:
        raise ValueError('time.end = "stationary": run it with gearpi.api.solve (or '
                         "gearpi.mcs.stationary.solve_mcs_stationary)")
    wall0 = time.perf_counter()
    plan, times, dt = make_plan(problem, step_times)
    tally, wall_before = _resumed_tally(plan, checkpoint)
    bar = tqdm(total=plan.n_chunks, initial=tally.next_chunk, unit="chunk",
               disable=not progress, desc="mcs")
    save = None if checkpoint is None else (
        lambda: _tally_state(tally, wall_before + time.perf_counter() - wall0))
    try:
        if workers is None and scheduler is None:
            _run_local(plan, bar, tally, checkpoint, save)
        else:
            _run_dask(plan, bar, workers, scheduler, tally, checkpoint, save)
    finally:
        bar.close()
    if checkpoint is not None and checkpoint.folder is not None:
        checkpoint.save(*save())  # complete: a run stopped by a guard resumes at no cost
    ds = assemble(problem, plan, tally, times, dt)
    ds.attrs["wall_time_s"] = wall_before + time.perf_counter() - wall0
    ds.attrs["numba_threads"] = nb.get_num_threads()
    return ds


_TALLY_FIELDS = (*Tally.PER_SAVE, "size", "fp_count")


def _tally_state(tally: Tally, wall: float) -> tuple[dict, dict]:
    """Checkpoint payload: the merged arrays and the next chunk to merge."""
    return ({k: getattr(tally, k) for k in _TALLY_FIELDS},
            {"next_chunk": tally.next_chunk, "wall_time_s": wall})


def _resumed_tally(plan: Plan, checkpoint) -> tuple[Tally, float]:
    """The tally saved in ``checkpoint`` (if resuming), else zeros; and the wall time so far."""
    tally = Tally.zeros(plan)
    saved = None if checkpoint is None else checkpoint.load()
    if saved is None:
        return tally, 0.0
    arrays, meta = saved
    missing = [k for k in _TALLY_FIELDS if k not in arrays]
    if missing:
        raise CheckpointRefused(f"checkpoint error: {checkpoint.path} holds no {missing[0]} "
                                "(written before the counted reliability measures); remove "
                                "it to start afresh")
    for k in _TALLY_FIELDS:
        setattr(tally, k, arrays[k].copy())  # shapes fixed by the plan (same config hash)
    tally.next_chunk = int(meta["next_chunk"])
    return tally, float(meta["wall_time_s"])


def _run_local(plan: Plan, bar, tally: Tally, checkpoint=None, save=None) -> Tally:
    batch = BATCH_PER_THREAD * nb.get_num_threads()
    for first in range(tally.next_chunk, plan.n_chunks, batch):
        count = min(batch, plan.n_chunks - first)
        tally.merge(first, run_chunks(plan, first, count))
        bar.update(count)
        if checkpoint is not None and tally.next_chunk < plan.n_chunks:
            checkpoint.after_step(save, count)
    return tally


def _run_dask(plan: Plan, bar, workers: int | None, scheduler: str | None, tally: Tally,
              checkpoint=None, save=None) -> Tally:
    from dask.distributed import as_completed

    with dask_client(workers, scheduler) as client:
        n_workers = max(1, len(client.scheduler_info()["workers"]))
        [shared] = client.scatter([plan], broadcast=True, hash=False)  # one object, fresh key
        starts = list(range(tally.next_chunk, plan.n_chunks, CHUNKS_PER_TASK))
        pending = iter(starts)
        done = {}

        def submit(first):
            count = min(CHUNKS_PER_TASK, plan.n_chunks - first)
            return client.submit(_dask_task, shared, first, count, pure=False)

        first_wave = [submit(f) for _, f in zip(range(2 * n_workers), pending, strict=False)]
        queue = as_completed(first_wave)
        for fut in queue:
            first, part = fut.result()
            done[first] = part
            nxt = next(pending, None)
            if nxt is not None:
                queue.add(submit(nxt))
            while tally.next_chunk in done:  # merge in chunk order; memory stays bounded
                n = tally.next_chunk
                part = done.pop(n)
                tally.merge(n, part)
                bar.update(part.sums.shape[0])
                if checkpoint is not None and tally.next_chunk < plan.n_chunks:
                    checkpoint.after_step(save, part.sums.shape[0])
        return tally


def assemble(problem: Problem, plan: Plan, tally: Tally, times, dt,
             save_times=None) -> xr.Dataset:
    """Densities, mass, outside fractions, moments and the counted reliability measures
    (:func:`counted_measures`) on ``problem``'s grid from the merged counts and sums;
    ``save_times`` (model time) default ``problem.save_times``.

    Parameters
    ----------
    problem : Problem
        The run.
    plan : Plan
        Its worker plan (:func:`gearpi.mcs.engine.make_plan`).
    tally : Tally
        The merged counts and sums of all chunks.
    times : numpy.ndarray
        Shape (n_steps + 1,), the step times used (model time).
    dt : float
        The nominal step (model time).
    save_times : list of float, optional
        The save times (model time), one per save index of ``plan``.

    Returns
    -------
    xarray.Dataset
        The MCS result (:func:`gearpi.io.make_result`, method ``"mcs"``): histograms as
        densities on the grid's nodes, ``outside_*``, ``state_mean``, ``state_cov``, the
        ``*_counted`` measures and, with ``[first_passage]``, the survival.
    """
    grid = problem.grid
    n = plan.n_samples
    names = grid.names
    marginals = {ax.name: tally.marg[:, a, : ax.n] / (n * ax.h) for a, ax in enumerate(grid.axes)}
    h1, h2 = grid.axes[0].h, grid.axes[1].h
    joint = tally.joint / (n * h1 * h2)
    inside = tally.marg[:, 0, :].sum(axis=1)
    mean = tally.sums / n
    cov = tally.sums2 / n - mean[:, :, None] * mean[:, None, :]
    cov *= n / max(n - 1, 1)  # unbiased
    var = np.clip(np.diagonal(cov, axis1=1, axis2=2), 0.0, None)
    d = plan.d
    data_vars = {
        "outside_fraction": (("time",), 1.0 - inside / n),
        "outside_below": (("time", "axis"), tally.outside[:, :d, 0] / n),
        "outside_above": (("time", "axis"), tally.outside[:, :d, 1] / n),
        "nonfinite_fraction": (("time",), tally.outside[:, 0, 2] / n),
        "state_mean": (("time", "state"), mean),
        "state_mean_stderr": (("time", "state"), np.sqrt(var / n)),
        "state_cov": (("time", "state", "state2"), cov),
    }
    steps = np.diff(times)
    attrs = {
        "n_samples": n, "seed": plan.seed, "scheme": problem.mcs.scheme, "dt": dt,
        "dt_min": float(steps.min(initial=dt)), "dt_max": float(steps.max(initial=dt)),
        "n_steps": int(steps.size), "chunk_size": plan.chunk_size, "n_chunks": plan.n_chunks,
        "rng": ("xoshiro256++ from SeedSequence(seed).spawn(n_chunks)[k] for chunk k, "
                "ziggurat normals"),
        "binning": "bins centred on the nodes; a sample is binned only inside the whole grid",
    }
    data_vars.update(counted_measures(plan, tally, problem.t_p))
    save_times = list(problem.save_times) if save_times is None else save_times
    ds = make_result(problem, "mcs", grid, save_times, marginals, joint, inside / n,
                     data_vars, attrs)
    ds = ds.assign_coords(axis=list(names), state=list(names), state2=list(names),
                          level_counted=("level_counted", grid["x1"].nodes),
                          regime=("regime", list(REGIMES)))
    ds["state_mean"].attrs["long_name"] = "ensemble mean (all samples, inside the grid or not)"
    ds["state_cov"].attrs["long_name"] = "ensemble covariance (unbiased)"
    ds["level_counted"].attrs.update(long_name="level of x1 (counted measures)", units="1")
    for name, (long_name, units) in COUNTED_ATTRS.items():
        ds[name].attrs.update(long_name=long_name, units=units)
    for name in COUNTED_RATES:
        ds[name].attrs["description"] = ("crossings per path per unit model time, averaged "
                                          "over (crossing_window_start, time]")
    ds.attrs["counting"] = COUNTING_NOTE
    if plan.fp[0]:  # [first_passage] (issue 18)
        from ..first_passage import add_to_result, mcs_survival, mean_time_sampling_stderr

        fp_vars, fp_coords = mcs_survival(times, tally.fp_count, n)
        ds = add_to_result(ds, problem, fp_vars, fp_coords, tally.fp_count[0] / n)
        ds.attrs["fp_mean_time_sampling_stderr"] = mean_time_sampling_stderr(
            times, tally.fp_count, n, problem.t_p)
    return ds


#: how the ``*_counted`` variables are made (stored as the result attribute ``counting``)
COUNTING_NOTE = (
    "counted from the samples, not from the histogram: probabilities are fractions of all "
    "n_samples paths at the save time (inside the grid or not; NaN paths in none); crossings "
    "are counted along every path at every step (x_prev <= a < x_new: up) over the window "
    "(crossing_window_start, time], about one mesh period, and divided by n_samples and the "
    "window length")
COUNTED_ATTRS = {
    "p_contact_loss_counted": ("fraction of paths with x1 <= 1 (no drive-side contact)", "1"),
    "p_backside_impact_counted": ("fraction of paths with x1 < -1 (back-side contact)", "1"),
    "p_regime_counted": ("fraction of paths in each contact regime: x1 < -1, "
                         "-1 <= x1 <= 1, x1 > 1", "1"),
    "exceedance_counted": ("fraction of paths with x1 > level_counted", "1"),
    "upcrossing_rate_counted": ("counted mean up-crossing rate of x1 through level_counted",
                                "1"),
    "downcrossing_rate_counted": ("counted mean down-crossing rate of x1 through "
                                  "level_counted", "1"),
    "contact_loss_rate_counted": ("counted mean rate of contact-loss events: "
                                  "down-crossings of x1 = 1", "1"),
    "contact_loss_per_period_counted": ("counted contact-loss events per mesh period, "
                                        "t_p * contact_loss_rate_counted", "1"),
    "crossing_window_start": ("start of the window of the counted crossing rates "
                              "(model time)", "1"),
    "upcrossing_rate_counted_stderr": ("standard error of upcrossing_rate_counted (batch "
                                       "means over the chunks)", "1"),
    "downcrossing_rate_counted_stderr": ("standard error of downcrossing_rate_counted (batch "
                                         "means over the chunks)", "1"),
    "contact_loss_rate_counted_stderr": ("standard error of contact_loss_rate_counted (batch "
                                         "means over the chunks)", "1"),
}
COUNTED_RATES = ("upcrossing_rate_counted", "downcrossing_rate_counted",
                 "contact_loss_rate_counted", "upcrossing_rate_counted_stderr",
                 "downcrossing_rate_counted_stderr", "contact_loss_rate_counted_stderr")


def counted_measures(plan: Plan, tally: Tally, t_p: float) -> dict:
    """The reliability measures of :mod:`gearpi.reliability`, counted (``name -> (dims,
    values)``; the kernels' counts, :func:`kernels.simulate_chunk`).

    With ``n`` paths, ``N_a`` of them with ``x1 > a`` at the save time and ``C^+_a`` up-
    crossings of ``a`` over the window ``(t_0, t_s]`` (summed over the paths):
    ``P(x1 > a) = N_a / n``, regimes from ``N_{-1}``, ``N_{1}``, ``nu+(a) = C^+_a / (n (t_s -
    t_0))``. By the ergodic/continuity argument (Rice), ``E[C^+_a] = n int_{t_0}^{t_s}
    nu+(a, t) dt``, so the counted rate estimates the window average of Rice's rate, up to
    the crossings a discrete path misses between two steps (a pair of crossings inside one
    step; O(dt^2) relative for a C^1 path x1 with x2 = dx1/dt continuous).

    Standard errors of the rates (``*_stderr``) by batch means over the ``K`` chunks: with
    chunk ``k`` holding ``n_k`` paths and ``c_k`` crossings, the per-path variance is
    ``s^2 = (sum_k c_k^2 / n_k - C^2 / n) / (K - 1)`` and the rate's ``se = s / (sqrt(n) (t_s -
    t_0))``; NaN with one chunk, and rough with few (its relative error is about
    ``1 / sqrt(2 (K - 1))``: choose ``[mcs] chunk_size`` for ``K >= 10`` when they matter).
    The probabilities are binomial: ``se = sqrt(p (1 - p) / n)``.

    Parameters
    ----------
    plan : Plan
        The run's plan (levels, crossing windows, chunks).
    tally : Tally
        The merged counts.
    t_p : float
        The mesh period (model time), for the events per period.

    Returns
    -------
    dict
        Variable name -> ``(dims, values)`` over ``time`` (and ``level_counted`` or
        ``regime``): probabilities (fractions of the paths), rates per path per unit model
        time and their standard errors, ``crossing_window_start`` (model time).
    """
    n = plan.n_samples
    finite = n - tally.outside[:, 0, 2]  # NaN in x1 counts nowhere
    suffix = np.cumsum(tally.above[:, ::-1], axis=1)[:, ::-1]
    exceed = suffix[:, 1:] / n  # sum over the gaps above level j
    n_back, n_cont = finite - tally.above_x[:, 0], tally.above_x[:, 1]  # EXTRA_LEVELS order
    regime = np.stack([n_back, tally.above_x[:, 0] - n_cont, n_cont], axis=-1) / n
    length = plan.window[:, 1] - plan.window[:, 0]
    per = np.where(length > 0, 1.0 / (n * np.where(length > 0, length, 1.0)), np.nan)
    cross = np.cumsum(tally.cross, axis=-1)[..., : plan.n_lev]
    loss_rate = tally.cross_x[:, 1, 1] * per
    k = plan.n_chunks

    def stderr(count, sq):  # batch means (docstring), per unit time over the window
        if k < 2:
            return np.full(count.shape, np.nan)
        var = np.maximum(sq - count.astype(float) ** 2 / n, 0.0) / (k - 1)
        return np.sqrt(var / n) * n * per.reshape(per.shape + (1,) * (count.ndim - 1))
    return {
        "p_contact_loss_counted": (("time",), (finite - n_cont) / n),
        "p_backside_impact_counted": (("time",), n_back / n),
        "p_regime_counted": (("time", "regime"), regime),
        "exceedance_counted": (("time", "level_counted"), exceed),
        "upcrossing_rate_counted": (("time", "level_counted"), cross[:, 0] * per[:, None]),
        "downcrossing_rate_counted": (("time", "level_counted"), cross[:, 1] * per[:, None]),
        "contact_loss_rate_counted": (("time",), loss_rate),
        "contact_loss_per_period_counted": (("time",), loss_rate * t_p),
        "upcrossing_rate_counted_stderr": (("time", "level_counted"),
                                           stderr(cross[:, 0], tally.cross_sq[:, 0])),
        "downcrossing_rate_counted_stderr": (("time", "level_counted"),
                                             stderr(cross[:, 1], tally.cross_sq[:, 1])),
        "contact_loss_rate_counted_stderr": (("time",), stderr(tally.cross_x[:, 1, 1],
                                                               tally.cross_x_sq[:, 1, 1])),
        "crossing_window_start": (("time",), plan.window[:, 0]),
    }


__all__ = ["assemble", "solve_mcs"]
