"""The Monte Carlo engine: chunked, streaming, reproducible ensembles, local or on dask.

Samples are simulated in chunks of ``[mcs] chunk_size``; chunk ``k`` draws from its own
xoshiro256++ stream seeded by ``SeedSequence(seed).spawn(n_chunks)[k]`` (:mod:`.rng`) and keeps only
histograms (integer counts), moment sums and the counts of the reliability measures
(regimes, exceedance and level crossings along the paths, issue 7). Chunks are merged in
chunk order (counts are integers, so their sum is exact in any order; the float moment sums
are added in chunk order), hence the result is bit-identical whatever the thread count or
the number of dask workers. Memory: a batch of ``BATCH_PER_THREAD * threads`` chunks is in
flight, each holding ``BLOCK`` sample states plus its histograms and counts; nothing grows
with ``n_samples`` (:func:`memory_estimate`; the run to a steady state,
:mod:`gearpi.mcs.stationary`, keeps every sample's state between periods).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

import numba as nb
import numpy as np

from ..first_passage import event_code
from ..model.gear import GearParams
from ..problem import Problem, as_problem, reference_step_at
from ..reliability import BACKSIDE_LEVEL, CONTACT_LEVEL
from ..schedule import fixed_schedule
from . import kernels as K
from .rng import chunk_states

#: chunks per numba thread in one local batch (load balance when chunk sizes differ)
BATCH_PER_THREAD = 2
#: chunks in one dask task
CHUNKS_PER_TASK = 2
#: relative tolerance matching a save time to a step time
TIME_RTOL = 1e-9
#: the counted crossing rate at a save time t_s averages over (t_s - t_w, t_s], t_w this many
#: mesh periods: the period average, which has a limit at a periodic steady state (Rice's
#: instantaneous rate does not; PI's equivalent is ``reliability.events_per_period``)
CROSSING_WINDOW_PERIODS = 1.0
#: levels counted directly besides the x1 nodes: the backlash boundaries, in this order
EXTRA_LEVELS = (BACKSIDE_LEVEL, CONTACT_LEVEL)


class Plan(NamedTuple):
    """Everything a worker needs to simulate chunks (picklable; no config object)."""

    consts: np.ndarray  # (n_steps, N_CONST)
    save_at: np.ndarray  # (n_steps + 1,) int64
    init: np.ndarray  # (8,)
    gp: GearParams  # without the stiffness table (kernels.kernel_params)
    nf: int
    out: int
    scheme: int
    lin: bool
    lo: np.ndarray  # (4,) lower bin edges
    inv_h: np.ndarray  # (4,)
    nbin: np.ndarray  # (4,) int64
    n_save: int
    seed: int
    n_samples: int
    chunk_size: int
    lev: np.ndarray  # (2,) counted levels a_j = lev[0] + j / lev[1]: the x1 nodes
    n_lev: int
    extra: np.ndarray  # (2,) EXTRA_LEVELS
    mark_ptr: np.ndarray  # (n_steps + 2,) int64: crossing-window marks per time index
    mark_save: np.ndarray  # (n_marks,) int64
    mark_sign: np.ndarray  # (n_marks,) int64
    window: np.ndarray  # (n_save, 2): model times (start, end) of each crossing window
    #: first passage (issue 18): (event code, level) of gearpi.first_passage; code 0: none
    fp: np.ndarray = np.zeros(2)

    @property
    def d(self) -> int:
        """The state dimension, ``2 + nf`` (x1, x2 and the filter states)."""
        return 2 + self.nf

    @property
    def n_chunks(self) -> int:
        """Chunks of the run, ``ceil(n_samples / chunk_size)``."""
        return math.ceil(self.n_samples / self.chunk_size)

    def chunk_len(self, k: int) -> int:
        """Samples in chunk ``k`` (the last one may be short).

        Parameters
        ----------
        k : int
            The chunk's index, ``0 <= k < n_chunks``.

        Returns
        -------
        int
            Its number of samples.
        """
        return min(self.chunk_size, self.n_samples - k * self.chunk_size)


@dataclass
class Tally:
    """Merged chunk results: counts (int64) and moment sums (float64, added in chunk order).
    The count arrays ``above .. cross_x`` are those of :func:`kernels.simulate_chunk`."""

    marg: np.ndarray  # (n_save, 4, n_max)
    joint: np.ndarray  # (n_save, n1, n2)
    outside: np.ndarray  # (n_save, 4, 3): below, above, NaN per axis
    sums: np.ndarray  # (n_save, d)
    sums2: np.ndarray  # (n_save, d, d)
    above: np.ndarray  # (n_save, n_lev + 1): samples by number of levels below x1
    above_x: np.ndarray  # (n_save, n_extra): samples with x1 > extra level
    cross: np.ndarray  # (n_save, 2, n_lev + 1): up/down crossings, difference over levels
    cross_x: np.ndarray  # (n_save, 2, n_extra): up/down crossings of the extra levels
    #: sum over the merged chunks of (chunk's crossings)^2 / (chunk's samples), per level
    #: (n_save, 2, n_lev) and extra level (n_save, 2, n_extra): the batch-means variance of
    #: the counted rates (:func:`gearpi.mcs.solve.counted_measures`)
    cross_sq: np.ndarray
    cross_x_sq: np.ndarray
    size: np.ndarray  # (n_chunks,) samples per chunk of a part; () total of a merged tally
    next_chunk: int = 0
    #: paths per first-passage step index (n_steps + 1,), (0,) without [first_passage]
    fp_count: np.ndarray | None = None

    @classmethod
    def zeros(cls, plan: Plan, n_chunks: int | None = None) -> Tally:
        """An empty tally for ``plan``: a merged one, or ``n_chunks`` chunks' results.

        Parameters
        ----------
        plan : Plan
            The run's plan (save times, bins, levels, first passage).
        n_chunks : int, optional
            Chunks of a part: the count arrays get a leading chunk axis of this length.

        Returns
        -------
        Tally
            Zero counts and sums (``cross_sq``, ``cross_x_sq`` have no chunk axis).
        """
        lead = () if n_chunks is None else (n_chunks,)
        s, d, nmax = plan.n_save, plan.d, int(plan.nbin.max())
        nl, ne = plan.n_lev + 1, plan.extra.size
        return cls(
            np.zeros(lead + (s, 4, nmax), np.int64),
            np.zeros(lead + (s, int(plan.nbin[0]), int(plan.nbin[1])), np.int64),
            np.zeros(lead + (s, 4, 3), np.int64),
            np.zeros(lead + (s, d)),
            np.zeros(lead + (s, d, d)),
            np.zeros(lead + (s, nl), np.int64),
            np.zeros(lead + (s, ne), np.int64),
            np.zeros(lead + (s, 2, nl), np.int64),
            np.zeros(lead + (s, 2, ne), np.int64),
            np.zeros((s, 2, plan.n_lev)),
            np.zeros((s, 2, ne)),
            np.zeros(lead, np.int64),
            fp_count=np.zeros(lead + ((plan.consts.shape[0] + 1) if plan.fp[0] else 0,),
                              np.int64),
        )

    #: the integer count arrays (summed over chunks in any order, exactly)
    COUNTS = ("marg", "joint", "outside", "above", "above_x", "cross", "cross_x")
    #: the arrays over save times (all but ``size``)
    PER_SAVE = (*COUNTS, "sums", "sums2", "cross_sq", "cross_x_sq")

    def merge(self, first_chunk: int, part: Tally) -> None:
        """Add ``part`` (chunk-leading arrays of chunks ``first_chunk, ...``); must be the next
        chunks in order, so the float sums are always added in chunk order.

        Parameters
        ----------
        first_chunk : int
            The index of ``part``'s first chunk.
        part : Tally
            The chunks' results (:func:`run_chunks`).

        Raises
        ------
        RuntimeError
            ``first_chunk`` is not the next chunk to merge.
        """
        if first_chunk != self.next_chunk:
            raise RuntimeError(f"chunk {first_chunk} merged out of order "
                               f"(expected {self.next_chunk})")
        for name in self.COUNTS:
            getattr(self, name)[...] += getattr(part, name).sum(axis=0)
        n_lev = self.cross_sq.shape[-1]
        for j in range(part.sums.shape[0]):  # sequential, in chunk order
            self.sums += part.sums[j]
            self.sums2 += part.sums2[j]
            c = np.cumsum(part.cross[j], axis=-1)[..., :n_lev].astype(float)
            self.cross_sq += c * c / part.size[j]
            self.cross_x_sq += part.cross_x[j].astype(float) ** 2 / part.size[j]
        if self.fp_count is not None and part.fp_count is not None:
            self.fp_count += part.fp_count.sum(axis=0)
        self.size = self.size + part.size.sum()
        self.next_chunk += part.sums.shape[0]


def run_chunks(plan: Plan, first: int, count: int, gens=None, states=None,
               fresh: bool = True) -> Tally:
    """Simulate chunks ``first .. first + count - 1`` (in parallel over numba threads);
    returns their per-chunk results (leading axis: chunk).

    ``gens``: the chunks' stream states (default: fresh ones, :func:`.rng.chunk_states`; given
    ones advance in place); ``states``: (sum of the chunk lengths, 4) sample states the
    chunks start from (unless ``fresh``) and end in, chunk after chunk (default: none kept);
    6 columns also carry the paths' first-passage ``(alive, armed)``
    (:func:`kernels.simulate_chunk`).

    Parameters
    ----------
    plan : Plan
        The run's plan (:func:`make_plan`).
    first : int
        The first chunk's index.
    count : int
        Chunks to simulate.
    gens : numpy.ndarray, optional
        Shape (count, 4), uint64, the chunks' stream states (:mod:`.rng`).
    states : numpy.ndarray, optional
        Shape (sum of the chunk lengths, 4 or 6), the samples' ``(x1, x2, z...)`` states
        (model units), with 6 columns also each path's first-passage ``(alive, armed)`` as
        1.0/0.0; read unless ``fresh`` and overwritten with the end states.
    fresh : bool, optional
        Draw the samples from the initial law instead of reading ``states``.

    Returns
    -------
    Tally
        The chunks' results, each array with a leading chunk axis of ``count``.

    Raises
    ------
    ValueError
        ``states`` of the wrong shape.
    """
    part = Tally.zeros(plan, count)
    if gens is None:
        gens = chunk_states(plan.seed, first, count)
    sizes = np.array([plan.chunk_len(k) for k in range(first, first + count)], np.int64)
    part.size[...] = sizes
    if states is None:
        states, offsets = np.empty((0, 4)), np.zeros(count + 1, np.int64)
    else:
        offsets = np.concatenate([[0], np.cumsum(sizes)])
        if states.ndim != 2 or states.shape[0] != offsets[-1] or states.shape[1] not in (4, 6):
            raise ValueError(f"states: shape {states.shape}, expected ({offsets[-1]}, 4 or 6)")
    K.simulate_batch(gens, sizes, plan.consts, plan.save_at, plan.init, plan.gp,
                     plan.nf, plan.out, plan.scheme, plan.lin, plan.lo, plan.inv_h, plan.nbin,
                     plan.lev, plan.n_lev, plan.extra, plan.mark_ptr, plan.mark_save,
                     plan.mark_sign, states, offsets, fresh, part.marg, part.joint,
                     part.outside, part.sums, part.sums2, part.above, part.above_x,
                     part.cross, part.cross_x, plan.fp, part.fp_count)
    return part


def _dask_task(plan: Plan, first: int, count: int) -> tuple[int, Tally]:
    nb.set_num_threads(1)  # one worker = one core; no oversubscription
    return first, run_chunks(plan, first, count)


# -- planning ---------------------------------------------------------------------------------
def step_times_for(problem: Problem, step_times=None) -> tuple[np.ndarray, float]:
    """Model step times of ``problem``'s MCS scheme, and the nominal dt (model time).

    Parameters
    ----------
    problem : Problem
        Its ``mcs.dt`` (resolved from ``[mcs] dt`` or the scheme's default by
        :meth:`~gearpi.problem.Problem.from_config`) sets the fixed schedule; ``rkm`` is
        graded with ``[pi] graded`` (case C), as PI's steps are, and the reference scheme
        with ``mcs.graded`` (:func:`~gearpi.problem.reference_step_at`).
    step_times : array_like, optional
        rkm only: the step times (model time, from 0, increasing; e.g. a PI run's steps).

    Returns
    -------
    tuple of (numpy.ndarray, float)
        The step times (n_steps + 1,) and the nominal (longest) step, model time.

    Raises
    ------
    ValueError
        ``step_times`` with the reference scheme, or not from 0 and increasing.
    """
    problem = as_problem(problem)
    if problem.mcs.scheme == "reference" and step_times is not None:
        raise ValueError("step_times: apply to mcs.scheme = 'rkm' only, not 'reference'")
    if step_times is None:
        dt = problem.mcs.dt
        if problem.mcs.scheme == "reference" and problem.mcs.graded:  # dt: the longest
            return fixed_schedule(problem, dt,
                                  step_at=lambda t: reference_step_at(problem, t)), dt
        # rkm is PI's chain: graded as PI's steps are (case C)
        graded = problem.pi.graded and problem.mcs.scheme == "rkm"
        return fixed_schedule(problem, dt, graded), dt
    times = np.asarray(step_times, dtype=float)
    if times.ndim != 1 or times.size < 1 or times[0] != 0.0 or np.any(np.diff(times) <= 0):
        raise ValueError("step_times: must start at 0 and increase strictly")
    return times, float(np.diff(times).max(initial=0.0))


def _save_indices(times: np.ndarray, save: list[float]) -> np.ndarray:
    """``save_at`` (n_steps + 1,): save index at each step time, -1 elsewhere."""
    save_at = np.full(times.size, -1, np.int64)
    for j, s in enumerate(save):
        i = int(np.argmin(np.abs(times - s)))
        if abs(times[i] - s) > TIME_RTOL * max(1.0, abs(s)):
            raise ValueError(f"step_times: save time {s} (model time) is not a step time")
        save_at[i] = j
    return save_at


def crossing_marks(times: np.ndarray, save_at: np.ndarray, t_w: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Crossing windows of the save times: save ``s`` at time index ``k1`` counts the
    crossings over ``(t_k0, t_k1]``, ``t_k0`` the step time nearest to ``t_k1 - t_w`` (0 if
    that is before the start; ``k0 = k1`` for a save at the start: an empty window).

    Returns the kernel's marks ``(mark_ptr (n_steps + 2,), mark_save, mark_sign)`` (``(k0,
    -1)`` and ``(k1, +1)`` per save, see :func:`kernels._apply_marks`) and the windows
    ``(n_save, 2)`` in model time.

    Parameters
    ----------
    times : numpy.ndarray
        Shape (n_steps + 1,), the step times (model time).
    save_at : numpy.ndarray
        Shape (n_steps + 1,), int64, the save index at each step time, -1 elsewhere.
    t_w : float
        The window's length (model time).

    Returns
    -------
    mark_ptr : numpy.ndarray
        Shape (n_steps + 2,), int64, the first mark of each time index.
    mark_save : numpy.ndarray
        Shape (n_marks,), int64, the save index of each mark.
    mark_sign : numpy.ndarray
        Shape (n_marks,), int64, -1 at a window's start, +1 at its end.
    window : numpy.ndarray
        Shape (n_save, 2), each save's window ``(start, end)`` (model time).
    """
    n_save = int(save_at.max()) + 1
    window = np.zeros((n_save, 2))
    marks = []
    tol = TIME_RTOL * max(1.0, abs(times[-1]))
    for k1 in np.flatnonzero(save_at >= 0):
        s = int(save_at[k1])
        target = times[k1] - t_w
        k0 = 0 if target <= times[0] + tol else int(np.argmin(np.abs(times[: k1 + 1] - target)))
        window[s] = times[k0], times[k1]
        if k0 < k1:
            marks += [(k0, s, -1), (k1, s, 1)]
    marks.sort()
    idx = np.array([m[0] for m in marks], np.int64)
    ptr = np.searchsorted(idx, np.arange(times.size + 1), side="left").astype(np.int64)
    return (ptr, np.array([m[1] for m in marks], np.int64),
            np.array([m[2] for m in marks], np.int64), window)


def make_plan(problem: Problem, step_times=None, *, times=None, save=None,
              dt: float | None = None, cache: dict | None = None
              ) -> tuple[Plan, np.ndarray, float]:
    """The worker plan of ``problem`` on its grid, with the step times and nominal dt used.

    ``times``/``save``/``dt`` (model time): a piece of a longer run instead of ``problem``'s
    schedule and save times (:mod:`gearpi.mcs.stationary`: one mesh period), with ``cache``
    the filter transitions kept from piece to piece (:func:`kernels.step_constants`).

    Parameters
    ----------
    problem : Problem
        The run (a Config is turned into one).
    step_times : array_like, optional
        rkm only: the step times (:func:`step_times_for`).
    times : numpy.ndarray, optional
        Shape (n_steps + 1,), the step times of a piece (model time).
    save : list of float, optional
        The piece's save times (model time), each a step time.
    dt : float, optional
        The piece's nominal step (model time).
    cache : dict, optional
        Filter transitions by step length, kept between pieces.

    Returns
    -------
    plan : Plan
        The worker plan.
    times : numpy.ndarray
        The step times used, up to the last save time (model time).
    dt : float
        The nominal step (model time).

    Raises
    ------
    ValueError
        The steps end before the last save time, or a save time is not a step time.
    """
    problem = as_problem(problem)
    grid, opt = problem.grid, problem.mcs
    if times is None:
        times, dt = step_times_for(problem, step_times)
    save = list(problem.save_times) if save is None else save
    if times[-1] < save[-1] * (1 - TIME_RTOL):
        raise ValueError(f"step_times: end at {times[-1]}, before the last save time {save[-1]}")
    save_at = _save_indices(times, save)
    last = int(np.flatnonzero(save_at >= 0).max())
    times, save_at = times[: last + 1], save_at[: last + 1]
    t_p = problem.t_p
    mark_ptr, mark_save, mark_sign, window = crossing_marks(times, save_at,
                                                            CROSSING_WINDOW_PERIODS * t_p)
    x1 = grid["x1"]
    scheme = K.SCHEMES.index(opt.scheme)
    flt, gp = problem.noise, problem.gear.params()
    # rkm is PI's chain: its options are [pi]'s (issue 17); the reference scheme has none
    chain_opts = ({"substeps": problem.pi.substeps, "chain": problem.pi.chain}
                  if scheme == K.SCHEME_RKM else {})
    consts = K.step_constants(times, gp, flt, scheme, post=save_at[1:] >= 0, cache=cache,
                              **chain_opts)
    init = np.zeros(8)
    init[:2], init[2:4] = problem.initial_mean, problem.initial_std
    if flt.n_states:
        S = np.zeros((2, 2))
        S[: flt.n_states, : flt.n_states] = K._sqrt_psd(flt.stationary_covariance())
        init[4:] = S.ravel()
    lo, inv_h, nbin = np.zeros(4), np.ones(4), np.ones(4, np.int64)
    for a, ax in enumerate(grid.axes):
        lo[a], inv_h[a], nbin[a] = ax.edges[0], 1.0 / ax.h, ax.n
    plan = Plan(consts, save_at, init, K.kernel_params(gp), flt.n_states, flt.out, scheme,
                gp.case <= 1, lo, inv_h, nbin, len(save), opt.seed,
                opt.n_samples, opt.chunk_size,
                np.array([x1.nodes[0], 1.0 / x1.h]), x1.n, np.array(EXTRA_LEVELS),
                mark_ptr, mark_save, mark_sign, window, np.array(event_code(problem)))
    return plan, times, dt


def memory_estimate(plan: Plan, threads: int) -> int:
    """Bytes held by a local run at any time (independent of ``n_samples``): a batch of
    ``BATCH_PER_THREAD * threads`` chunk results plus the merged tally, the step constants
    and each thread's block of sample states.

    Parameters
    ----------
    plan : Plan
        The run's plan.
    threads : int
        numba threads of the run.

    Returns
    -------
    int
        Bytes.
    """
    one = Tally.zeros(plan)
    per_tally = sum(getattr(one, f.name).nbytes for f in fields(one)
                    if isinstance(getattr(one, f.name), np.ndarray))
    batch = BATCH_PER_THREAD * threads
    states = threads * K.BLOCK * (4 + 8) * 8
    marks = plan.mark_ptr.nbytes + plan.mark_save.nbytes + plan.mark_sign.nbytes
    return (batch + 1) * per_tally + plan.consts.nbytes + plan.save_at.nbytes + marks + states
