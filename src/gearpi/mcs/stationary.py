"""MCS to the periodic steady state (``[time] end = "stationary"``; criterion and saves in
:mod:`gearpi.stationary`).

The ensemble is advanced one mesh period at a time: every period is a *segment* with its own
plan (the steps of the whole-horizon schedule that fall in it, the period's saves), all chunks
run it from where the previous segment left them, and the merged histogram of the period
sample is compared with the previous one. To continue, the samples' states ``(x1, x2, z0,
z1)`` and the chunks' generators are kept between segments: memory grows with ``n_samples``
here, 32 bytes per sample (1e6 samples: 32 MB; 48 with ``[first_passage]``, whose
``(alive, armed)`` per path travel with the state: a path's event is counted once, and the
survival covers the whole run), unlike the one-piece run. The generators
advance in place (numba draws from the Python object's bit generator; a dask task returns
its chunks' generators, pickled with their state), so the random stream of chunk ``k`` is
consumed in a fixed order: block after block within a segment, segment after segment. Hence
the result is again bit-identical for any number of threads, locally or on dask; it differs
(within sampling noise) from the one-piece run to the same time, which consumes a block's
stream over all its steps before the next block.
"""

from __future__ import annotations

import math
import time
from contextlib import nullcontext

import numba as nb
import numpy as np
import xarray as xr
from tqdm.auto import tqdm

from ..analysis import l1_distance, sampling_l1
from ..cluster import dask_client
from ..first_passage import settled
from ..problem import Problem, as_problem
from ..stationary import Convergence, refuse_checkpoint
from .engine import (
    BATCH_PER_THREAD,
    CHUNKS_PER_TASK,
    Plan,
    Tally,
    _save_indices,
    make_plan,
    run_chunks,
    step_times_for,
)
from .rng import chunk_states
from .solve import assemble


def _take(tally: Tally, sl: slice) -> Tally:
    """The saves ``sl`` of a merged tally (views)."""
    return Tally(**{f: getattr(tally, f)[sl] for f in Tally.PER_SAVE}, size=tally.size)


def _concat(a: Tally, b: Tally) -> Tally:
    return Tally(**{f: np.concatenate([getattr(a, f), getattr(b, f)]) for f in Tally.PER_SAVE},
                 size=b.size)


class _Ensemble:
    """The samples' states and the chunks' generators between segments, and how a segment
    is run over all chunks: locally (numba threads) or on dask (``client``)."""

    def __init__(self, plan: Plan, client=None, fp: bool = False):
        self.n, self.size = plan.n_samples, plan.chunk_size
        self.n_chunks = plan.n_chunks
        self.gens = chunk_states(plan.seed, 0, self.n_chunks)  # (n_chunks, 4) uint64
        # (x1, x2, z0, z1), and with [first_passage] each path's (alive, armed)
        self.states = np.empty((self.n, 6 if fp else 4))
        self.client = client

    def rows(self, first: int, count: int) -> slice:
        return slice(first * self.size, min(self.n, (first + count) * self.size))

    def segment(self, plan: Plan, fresh: bool) -> Tally:
        """Run every chunk through ``plan``'s steps; the merged tally of its saves."""
        tally = Tally.zeros(plan)
        if self.client is None:
            batch = BATCH_PER_THREAD * nb.get_num_threads()
            for first in range(0, self.n_chunks, batch):
                count = min(batch, self.n_chunks - first)
                tally.merge(first, run_chunks(plan, first, count, self.gens[first:first + count],
                                              self.states[self.rows(first, count)], fresh))
            return tally
        # one object under a fresh key: a NamedTuple would be scattered field by field, under
        # content-hash keys that the previous period's release can drop (lost dependencies)
        [shared] = self.client.scatter([plan], broadcast=True, hash=False)
        futures = []
        for first in range(0, self.n_chunks, CHUNKS_PER_TASK):
            count = min(CHUNKS_PER_TASK, self.n_chunks - first)
            futures.append(self.client.submit(
                _segment_task, shared, first, count, self.gens[first:first + count],
                self.states[self.rows(first, count)], fresh, pure=False))
        for fut in futures:  # in chunk order: the float sums are added in that order
            first, part, gens, states = fut.result()
            tally.merge(first, part)
            self.gens[first:first + len(gens)] = gens
            self.states[self.rows(first, len(gens))] = states
        return tally


class _FirstPassage:
    """The first passages of a stationary run, period by period, and its test.

    ``counts`` (time index of the whole run) gathers each period's counts (a later period's
    index 0 is the previous period's end, counted there). Per period ``j`` the survival's
    decay rate ``lambda_j = -ln(S_j / S_{j-1}) / t_p`` (``S_j`` at ``j t_p``), of ``d_j``
    events among ``r_j`` paths at risk, has the sampling variance (Greenwood)
    ``v_j = d_j / (r_j (r_j - d_j)) / t_p^2``, and rates of disjoint periods are
    (asymptotically) independent. PI's rule, the relative change ``|lambda_n - lambda_{n-1}|
    / lambda_n`` below ``tol``, cannot be met by a sampled rate, so the MCS rule of
    :mod:`gearpi.stationary` is applied to the rates: ``change <= noise + tol`` and
    ``drift <= DRIFT_MARGIN noise + tol``, with ``noise = sqrt(2 / pi) sqrt(v_n + v_{n-1}) /
    lambda_n`` the expected relative change of two independent rates of the same law
    (Gaussian) and ``drift = |lambda_n - lambda_{floor(n/2)}| / lambda_n`` (whose own noise,
    ``v_{floor(n/2)} <= v_{n-1}`` as the paths at risk only decrease, is at most ``noise``).
    As for PI, the first period's rate (from the initial law) is not compared: the first
    change is at period 3."""

    def __init__(self, n: int, t_p: float):
        self.n, self.t_p = n, t_p
        self.counts = np.zeros(0, np.int64)
        self.survival: list[float] = []  # S at j t_p, j = 1, 2, ...
        self.rates: list[float] = []  # lambda_j, j = 2, 3, ... (PI's: from period 2)
        self.var: list[float] = []

    def add_period(self, seg_counts: np.ndarray, first: bool) -> tuple[float, float, float]:
        """Book a period's counts; its ``(change, noise, drift)`` (class docstring;
        ``(inf, 0, inf)``, failing the test, before three periods or while the survival does
        not decay; ``(0, 0, 0)`` once the survival has settled,
        :func:`~gearpi.first_passage.settled`)."""
        seg = np.asarray(seg_counts, np.int64)
        if not first and seg[0] != 0:
            raise RuntimeError("first passage counted at a segment's start")
        self.counts = np.concatenate([self.counts, seg if first else seg[1:]])
        done = int(self.counts.sum())
        at_risk = self.n - (done - int(seg[1:].sum()))
        events = int(seg[1:].sum()) if not first else done - int(seg[0])
        self.survival.append(1.0 - done / self.n)
        if len(self.survival) >= 2:
            s0, s1 = self.survival[-2], self.survival[-1]
            self.rates.append(-math.log(s1 / s0) / self.t_p if s1 > 0.0 else math.nan)
            self.var.append(events / (at_risk * (at_risk - events)) / self.t_p**2
                            if 0 < events < at_risk else math.nan)
        inf = (math.inf, 0.0, math.inf)  # not comparable yet: fails the test
        if settled(self.rates, self.t_p):
            return 0.0, 0.0, 0.0  # settled: no events in two periods (E[T] = inf)
        if len(self.rates) < 2 or not self.rates[-1] > 0.0 or not self.rates[-2] > 0.0:
            return inf
        lam = self.rates[-1]
        noise = math.sqrt(2.0 / math.pi) * math.sqrt(self.var[-1] + self.var[-2]) / lam
        half = self.rates[len(self.survival) // 2 - 2] if len(self.survival) >= 4 else \
            self.rates[0]
        if not math.isfinite(noise):
            return inf
        return abs(lam - self.rates[-2]) / lam, noise, abs(lam - half) / lam


def _segment_task(plan: Plan, first: int, count: int, gens, states, fresh: bool):
    nb.set_num_threads(1)  # one worker = one core
    states = np.ascontiguousarray(states)
    part = run_chunks(plan, first, count, gens, states, fresh)
    return first, part, gens, states


def solve_mcs_stationary(problem: Problem, *, progress: bool = True,
                         workers: int | None = None, scheduler: str | None = None,
                         step_times=None, checkpoint=None) -> xr.Dataset:
    """MCS run to the periodic steady state of ``problem`` (module docstring; options as
    :func:`gearpi.mcs.solve_mcs`, without ``step_times``; no checkpoints yet: a checkpoint
    control without a folder still stops the run on SIGINT/SIGTERM between periods).

    Parameters
    ----------
    problem : Problem
        The run, with ``[time] end = "stationary"`` (a Config is turned into one).
    progress : bool, optional
        Show a progress bar over the mesh periods (``t_p``).
    workers : int, optional
        Run on a loopback dask LocalCluster of this many single-threaded processes.
    scheduler : str, optional
        Run on the dask cluster at this address.
    step_times : None
        Refused: the schedule is PI's fixed one, period by period.
    checkpoint : Checkpointer, optional
        Only one without a folder (the stop-on-signal control, checked between periods):
        the samples' states and the convergence history are not saved.

    Returns
    -------
    xarray.Dataset
        The result (method ``"mcs"``) at the save times of the final mesh period (1 or
        ``save_phases + 1`` of them, model time), PDFs on the grid in model units, with the
        convergence record (``stationary_*`` variables over ``period`` and attributes,
        :meth:`gearpi.stationary.Convergence.annotate`); with ``[first_passage]`` the
        survival, density and hazard over the whole run's step times from t = 0
        (``fp_time``, model time).

    Raises
    ------
    ValueError
        ``step_times`` is given.
    CheckpointRefused
        A checkpoint with a folder.
    RuntimeError
        A first passage counted at a period's start (an inconsistent segment).
    """
    if step_times is not None:
        raise ValueError('step_times: not with time.end = "stationary" (the schedule is '
                         "PI's fixed one, period by period)")
    refuse_checkpoint(checkpoint)
    wall0 = time.perf_counter()
    problem = as_problem(problem)
    grid = problem.grid
    times, dt = step_times_for(problem)
    saves = np.asarray(problem.save_times)  # j t_p / k, j = 0 .. max_periods k
    at = np.flatnonzero(_save_indices(times, saves) >= 0)  # their step indices, in order
    conv = Convergence.of(problem.steady, "mcs")
    k = problem.steady.save_phases
    n = problem.mcs.n_samples
    x1, x2 = grid["x1"], grid["x2"]
    cell = n * x1.h * x2.h
    distributed = workers is not None or scheduler is not None
    fp = _FirstPassage(n, problem.t_p) if problem.first_passage is not None else None
    if fp is not None:
        conv.quantity = "relative change of the survival's decay rate per period"
    with (tqdm(total=conv.max_periods, unit="t_p", disable=not progress,
               desc="mcs stationary") as bar,
          dask_client(workers, scheduler) if distributed else nullcontext() as client):
        ens = None
        prev = prev_window = None
        joints: dict[int, np.ndarray] = {}  # period sample -> joint density
        transitions: dict = {}  # the filter's, by step length, for every period's plan
        for p in range(1, conv.max_periods + 1):
            lo, hi = (p - 1) * k, p * k
            seg_save = saves[lo if p == 1 else lo + 1 : hi + 1]
            plan, _, _ = make_plan(problem, times=times[at[lo] : at[hi] + 1],
                                   save=list(seg_save), dt=dt, cache=transitions)
            if ens is None:
                ens = _Ensemble(plan, client, fp=fp is not None)
            tally = ens.segment(plan, fresh=p == 1)
            if p == 1:  # the initial state is the period sample 0
                prev, prev_window = _take(tally, slice(0, 1)), plan.window[:1]
                joints[0] = prev.joint[0] / cell
            joints[p] = joint = tally.joint[-1] / cell
            for old in [q for q in joints if q < p // 2]:
                del joints[old]  # kept: the period samples floor(p / 2) .. p
            mass = tally.marg[-1, 0].sum() / n  # paths in the grid
            if fp is None:
                stop = conv.check(l1_distance(joint, joints[p - 1], x1.nodes, x2.nodes), mass,
                                  sampling_l1(joint, n, x1.nodes, x2.nodes, n_other=n),
                                  l1_distance(joint, joints[p // 2], x1.nodes, x2.nodes))
            else:
                change, noise, drift = fp.add_period(tally.fp_count, first=p == 1)
                stop = conv.check(change, mass, noise, drift)
            bar.update(1)
            bar.set_postfix(change=f"{conv.changes[-1]:.3g}", noise=f"{conv.noises[-1]:.3g}",
                            refresh=False)
            if checkpoint is not None:
                checkpoint.after_step(lambda: ({}, {}), 1)  # signals: stop between periods
            if stop:
                break
            prev, prev_window = _take(tally, slice(-1, None)), plan.window[-1:]
    first = tally.sums.shape[0] - 1 if k == 1 else 0
    final, window = _take(tally, slice(first, None)), plan.window[first:]
    if k > 1 and p > 1:  # prepend the previous period sample: one whole period
        final, window = _concat(prev, final), np.concatenate([prev_window, window])
    plan = plan._replace(window=window, n_save=final.sums.shape[0])
    t_final = saves[hi + 1 - final.sums.shape[0] : hi + 1]
    if fp is not None:  # the whole run's first passages, from t = 0
        final.fp_count = fp.counts
    ds = assemble(problem, plan, final, times[: at[hi] + 1], dt, save_times=t_final)
    ds.attrs["wall_time_s"] = time.perf_counter() - wall0
    ds.attrs["numba_threads"] = nb.get_num_threads()
    ds.attrs["rng"] += "; run period by period, states and generators kept between periods"
    return conv.annotate(ds)


__all__ = ["solve_mcs_stationary"]
