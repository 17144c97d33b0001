"""The reference scheme's own step error, measured by coupling: one fine run drives coarser ones.

The reference scheme (:mod:`gearpi.mcs.kernels`) draws, per sub-step ``h``, the filter state
and, in cases A and B, the integral of its output ``I = int F_s dt`` from their exact joint
law; in cases C and D ``F_s`` at the sub-step's midpoint instead. Over a coarse step ``H = k
h`` the filter state at its ends is the fine run's state there, and the integral is the sum
of the ``k`` fine integrals, the midpoint value the fine path's ``F_s`` at its node ``k/2``
(so ``k`` even in cases C and D, or 1): each has exactly the law the coarse scheme draws it
from (the exact transition over ``H`` is the composition of the ``k`` exact ones). So a
coarse path driven by the fine path's noise, step by step, is a path of the reference scheme
at ``H`` -- the same law as an independent run at ``H`` -- and it stays near the fine path:
the two histograms differ only through the paths whose bins differ, not through sampling
noise. The L1 distance between them (:func:`reference_step_bias`) estimates the coarse
scheme's step error with far fewer paths than two independent runs need (those differ by
their sampling noise, 0.008 in x1 at 1e6 paths on the default grid). In expectation it is an
upper bound of the L1 distance between the two schemes' binned laws
(``E|N_H(B) - N_h(B)| >= |E N_H(B) - E N_h(B)|`` in each bin), and it stays one where the
dynamics separate coupled paths (impacts, coexisting attractors): a small value then proves
a small step error, a large one proves nothing.

What it serves: the reference's default sub-step (:data:`gearpi.defaults.REFERENCE_MIN_STEPS`,
BENCHMARKS.md, "The reference scheme's step, by coupling"), which sets the cost of every
accuracy figure.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numba as nb
import numpy as np
from tqdm.auto import tqdm

from ..problem import Problem, as_problem
from ..reliability import BACKSIDE_LEVEL, CONTACT_LEVEL
from . import kernels as K
from .engine import BATCH_PER_THREAD, make_plan, step_times_for
from .rng import chunk_states

__all__ = ["reference_step_bias"]

#: the backlash boundaries whose crossings are counted: down-crossings of x1 = -1 (back-side
#: impacts) and up-crossings of x1 = +1 (contact on the drive side after a loss of contact)
LEVELS = (BACKSIDE_LEVEL, CONTACT_LEVEL)


@nb.njit(cache=True, inline="always")
def _tally(r, s, x1, x2, z0, z1, d, jf, lo, inv_h, nbin, hist, flips, below):
    """Add one path's ``(x1, x2)`` to run ``r``'s histograms at save index ``s``, binned as
    the engine bins it (:func:`gearpi.mcs.kernels._record`): only where the state
    ``(x1, x2, z0, z1)[:d]`` lies in the whole grid box. Where its (x1, x2) bins differ from
    the fine path's ``jf`` (2,; -1: not binned), one flip in each binned one (run 0, the fine
    path itself: ``jf`` is filled)."""
    inside = True
    for a in range(2, d):
        if K.bin_index(z0 if a == 2 else z1, lo[a], inv_h[a], nbin[a]) < 0:
            inside = False
    j0 = K.bin_index(x1, lo[0], inv_h[0], nbin[0])
    j1 = K.bin_index(x2, lo[1], inv_h[1], nbin[1])
    if not (inside and j0 >= 0 and j1 >= 0):
        j0 = j1 = -1
    for a in range(2):
        b = j0 if a == 0 else j1
        if r == 0:
            jf[a] = b
        elif b != jf[a]:
            if b >= 0:
                flips[r - 1, s, a, b] += 1
            if jf[a] >= 0:
                flips[r - 1, s, a, jf[a]] += 1
        if b >= 0:
            hist[r, s, a, b] += 1
    if x1 < LEVELS[0]:
        below[r, s] += 1


@nb.njit(cache=True, inline="always")
def _crossings(r, xp, x, cross):
    """Count run ``r``'s down-crossing of ``LEVELS[0]`` and up-crossing of ``LEVELS[1]``
    between consecutive step ends ``xp``, ``x`` (the engine's convention,
    :func:`gearpi.mcs.kernels._count_crossings`: up ``xp <= a < x``, down ``x <= a < xp``)."""
    if x <= LEVELS[0] < xp:
        cross[r, 0] += 1
    if xp <= LEVELS[1] < x:
        cross[r, 1] += 1


@nb.njit(cache=True, inline="always")
def _fine_loop(r, dt, m, X1, X2, Z0, Z1, W, FD, INT, gp, lin):
    """One fine reference sub-step of paths ``0 .. m-1`` on the numbers ``r`` of the row
    (:func:`gearpi.mcs.kernels._reference_row`), keeping each path's ``F_s`` at the end
    ``FD`` and ``INT``: cases A/B (``lin``) the drawn integral (Simpson's rule on the stage
    values the scheme forms from it), cases C/D the drawn midpoint value."""
    for i in range(m):
        fa, fm, fd, wm, Z0[i], Z1[i] = K._reference_forcing(r, Z0[i], Z1[i], W[0, i], W[1, i],
                                                            W[2, i], lin)
        g = r[4]
        X1[i], X2[i], _ = K._gear_step_row(g, X1[i], X2[i], K._start_loading(g, fa, gp, lin),
                                           fm, fd, wm, gp, lin)
        FD[i] = fd
        INT[i] = dt * (fa + 4.0 * fm + fd) / 6.0 if lin else fm


@nb.njit(cache=True, inline="always")
def _coarse_loop(g, dt, m, C1, C2, FA, ACC, FD, gp, lin):
    """One coarse sub-step of paths ``0 .. m-1`` (row numbers ``g`` of
    :func:`gearpi.mcs.kernels._gear_row`): ``F_s`` at its start ``FA``, at its end the fine
    path's ``FD``, at its midpoint: cases A/B (``lin``) the value the scheme forms from its
    own integral, the summed fine integrals ``ACC``, cases C/D ``ACC`` itself (the fine path's
    ``F_s`` there); ``FA`` moves on, ``ACC`` restarts."""
    for i in range(m):
        fm = (6.0 * ACC[i] / dt - FA[i] - FD[i]) * 0.25 if lin else ACC[i]
        la = K._start_loading(g, FA[i], gp, lin)
        C1[i], C2[i], _ = K._gear_step_row(g, C1[i], C2[i], la, fm, FD[i], 0.0, gp, lin)
        FA[i], ACC[i] = FD[i], 0.0


#: :func:`_coupled_chunk`'s roles of a fine step in a coarse run: the fine node after it is the
#: coarse step's midpoint (cases C/D) / the coarse step is this one fine step (its own drawn
#: midpoint value is the coarse one)
MID_NODE, MID_OWN = 1, 2
#: bumped with ``RNG_REVISION`` of :mod:`.kernels`: :func:`_coupled_chunk` inlines the
#: generator of :mod:`.rng` through the kernels' draws (numba's cache keys on this file only)
RNG_REVISION = 2


@nb.njit(cache=True)
def _coupled_chunk(rng, n, cf, cc, ends, mids, save_at, init, gp, nf, lin, lo, inv_h, nbin,
                   hist, flips, below, cross):
    """``n`` fine paths of the reference scheme on the rows ``cf`` (n_steps, N_CONST), each
    driving one path of every coarse run ``j`` on the rows of ``cc``: ``ends[j, k]`` the row
    of the coarse step that ends with fine step ``k`` (-1: none), ``mids[j, k]`` its role
    (:data:`MID_NODE`, :data:`MID_OWN`, 0); in blocks of :data:`gearpi.mcs.kernels.BLOCK`
    paths (normals drawn path by path, as the engine draws them); counts added to ``hist``
    (1 + K, n_save, 2, n_max), ``flips`` (K, n_save, 2, n_max), ``below`` (1 + K, n_save) and
    ``cross`` (1 + K, 2), run 0 the fine one."""
    B = K.BLOCK
    d = 2 + nf
    n_steps = cf.shape[0]
    nk = ends.shape[0]
    n_pre = K.normals_per_step(K.SCHEME_REFERENCE, nf)[0]
    X1, X2, Z0, Z1 = np.empty(B), np.empty(B), np.zeros(B), np.zeros(B)
    XP = np.empty(B)
    FD = np.empty(B)
    INT = np.empty(B)
    C1 = np.empty((nk, B))
    C2 = np.empty((nk, B))
    FA = np.empty((nk, B))  # F_s at the start of each path's current coarse step
    ACC = np.zeros((nk, B))  # A/B: the fine integrals summed over it; C/D: F_s at its middle
    W = np.zeros((6, B))
    JF = np.zeros((B, 2), np.int64)
    o0, o1 = cf[0, K.C_OUT], cf[0, K.C_OUT + 1]
    for start in range(0, n, B):
        m = min(B, n - start)
        K._draw_initial(rng, m, init, nf, X1, X2, Z0, Z1)
        for j in range(nk):
            for i in range(m):
                C1[j, i], C2[j, i] = X1[i], X2[i]
                FA[j, i], ACC[j, i] = o0 * Z0[i] + o1 * Z1[i], 0.0
        s = save_at[0]
        if s >= 0:
            for i in range(m):
                for r in range(nk + 1):
                    _tally(r, s, X1[i], X2[i], Z0[i], Z1[i], d, JF[i], lo, inv_h, nbin, hist,
                           flips, below)
        for k in range(n_steps):
            K._draw_normals(rng, m, n_pre, 0, W)
            XP[:m] = X1[:m]
            r = K._reference_row(cf[k])
            if lin:  # a literal to each copy: the loop of cases A/B then vectorises
                _fine_loop(r, cf[k, K.C_DT], m, X1, X2, Z0, Z1, W, FD, INT, gp, True)
            else:
                _fine_loop(r, cf[k, K.C_DT], m, X1, X2, Z0, Z1, W, FD, INT, gp, False)
            for i in range(m):
                _crossings(0, XP[i], X1[i], cross)
            s = save_at[k + 1]
            if s >= 0:
                for i in range(m):
                    _tally(0, s, X1[i], X2[i], Z0[i], Z1[i], d, JF[i], lo, inv_h, nbin, hist,
                           flips, below)
            for j in range(nk):
                if lin:  # the coarse integral: the sum of the fine ones
                    for i in range(m):
                        ACC[j, i] += INT[i]
                elif mids[j, k] == MID_OWN:  # the coarse midpoint: the fine one's draw ...
                    for i in range(m):
                        ACC[j, i] = INT[i]
                elif mids[j, k] == MID_NODE:  # ... or the fine path's F_s there
                    for i in range(m):
                        ACC[j, i] = FD[i]
                if ends[j, k] < 0:
                    continue
                c = cc[ends[j, k]]
                XP[:m] = C1[j, :m]
                g = K._gear_row(c)
                if lin:
                    _coarse_loop(g, c[K.C_DT], m, C1[j], C2[j], FA[j], ACC[j], FD, gp, True)
                else:
                    _coarse_loop(g, c[K.C_DT], m, C1[j], C2[j], FA[j], ACC[j], FD, gp, False)
                for i in range(m):
                    _crossings(j + 1, XP[i], C1[j, i], cross)
                if s >= 0:
                    for i in range(m):
                        # the coarse path's filter state there is the fine one's
                        _tally(j + 1, s, C1[j, i], C2[j, i], Z0[i], Z1[i], d, JF[i], lo,
                               inv_h, nbin, hist, flips, below)


@nb.njit(cache=True, parallel=True)
def _coupled_batch(gens, sizes, cf, cc, ends, mids, save_at, init, gp, nf, lin, lo, inv_h,
                   nbin, hist, flips, below, cross):
    """:func:`_coupled_chunk` of each chunk ``k`` (stream ``gens[k]`` of :mod:`.rng`,
    ``sizes[k]`` paths) in parallel, into its own slice of the outputs (leading axis: chunk)."""
    for kk in nb.prange(sizes.shape[0]):
        k = np.int64(kk)
        _coupled_chunk(gens[k], sizes[k], cf, cc, ends, mids, save_at, init, gp, nf, lin, lo,
                       inv_h, nbin, hist[k], flips[k], below[k], cross[k])


def _with_step(problem: Problem, dt: float) -> Problem:
    """``problem`` with the reference scheme at sub-step ``dt`` (model time)."""
    return replace(problem, mcs=replace(problem.mcs, scheme="reference", dt=dt))


def _coarse_nodes(times_f: np.ndarray, times: np.ndarray, midpoint: bool) -> np.ndarray:
    """The indices of a coarse schedule's nodes among the fine ones (each within 1e-9 of a
    step of one); with ``midpoint`` (cases C/D) every coarse step of more than one fine step
    has an even number of them, its midpoint at the middle one."""
    pos = np.searchsorted(times_f, times)
    pos = np.clip(pos, 0, times_f.size - 1)
    left = np.clip(pos - 1, 0, None)
    pos = np.where(np.abs(times_f[left] - times) < np.abs(times_f[pos] - times), left, pos)
    tol = 1e-9 * float(np.diff(times_f).min())
    if (times.size < 2 or pos[0] != 0 or pos[-1] != times_f.size - 1
            or np.any(np.abs(times_f[pos] - times) > tol) or np.any(np.diff(pos) < 1)):
        raise ValueError("coarse: each schedule runs on the fine schedule's nodes, from its "
                         "first to its last")
    n = np.diff(pos)
    if midpoint and np.any((n > 1) & (n % 2 == 1)):
        raise ValueError("coarse: in cases C and D each coarse step spans 1 or an even number "
                         "of fine steps (its midpoint F_s is the fine path's there)")
    mid = times_f[pos[:-1] + n // 2]
    if midpoint and np.any((n > 1) & (np.abs(mid - 0.5 * (times[:-1] + times[1:])) > tol)):
        raise ValueError("coarse: a coarse step's fine steps must be equal (its midpoint is "
                         "their middle node)")
    return pos


def reference_step_bias(problem, multiples=(2, 4, 8), n_samples: int | None = None,
                        dt: float | None = None, seed: int | None = None, *,
                        coarse=None, progress: bool = True) -> dict:
    """Histograms of the reference scheme at sub-steps ``dt`` and ``k dt`` (each ``k`` of
    ``multiples``), the coarse paths driven by the fine ones' noise (module docstring).

    The coarsest schedule is the reference's own at ``max(multiples) dt`` (equal steps between
    the stiffness switches and save times); the fine one and the others split each of its
    steps into equal parts, so that every coarse step is a union of fine ones (the fine steps
    are then at most ``dt``). Bins: the problem's grid, x1 and x2.

    Parameters
    ----------
    problem : Problem or Config
        The run: model, noise, initial law, save times, grid; ``[mcs]``'s samples, seed and
        chunk size unless given here. A white-noise run is refused (no filter integral).
    multiples : sequence of int, optional
        The coarse steps as multiples of ``dt``, each >= 1.
    n_samples : int, optional
        Fine paths (default ``[mcs] n_samples``).
    dt : float, optional
        The fine sub-step (model time; default the reference's resolved ``[mcs] dt``).
    seed : int, optional
        Default ``[mcs] seed``.
    coarse : sequence of array_like, optional
        Instead of ``multiples`` (give ``()``): coarse schedules (step times, model time),
        each on the nodes of the fine one (the reference's at ``dt``, not graded), e.g. a
        graded schedule (:func:`gearpi.mcs.engine.step_times_for`).
    progress : bool, optional
        Show a progress bar over the chunks (run in batches of
        :data:`gearpi.mcs.engine.BATCH_PER_THREAD` per thread).

    Returns
    -------
    dict
        ``"dt"`` (1 + K,) model-time steps, fine first; ``"save"`` (n_save,) save times
        (model time); ``"hist"`` (1 + K, n_save, 2, n_max) int64 counts of x1 and x2 on the
        grid's bins; ``"below"`` (1 + K, n_save) paths with ``x1 < -1``; ``"crossings"``
        (1 + K, 2) back-side impacts (down-crossings of -1) and contact returns (up-crossings
        of +1) summed over the paths and steps; ``"l1"`` (K, n_save, 2) the L1 distance of
        each coarse run's x1 and x2 densities from the fine run's (two *independent* runs
        differ by their sampling noise, :func:`gearpi.analysis.sampling_l1`);
        ``"l1_coupled_noise"`` (K, n_save, 2) the L1 the coupled pair shows with no step
        error at all: each bin's count difference a sum of ``F_B`` random +-1 (``F_B`` the
        paths that enter or leave bin B between the fine and the coarse run), ``sum_B
        sqrt(2 F_B / pi) / n``; an ``"l1"`` well above it is the step's error, one near it
        bounds that error by it; ``"flipped"`` (K, n_save, 2) the fraction of paths in
        another bin than their fine path's; ``"n"`` paths.

    Raises
    ------
    ValueError
        White noise; a multiple < 1 or one that does not divide the largest; in cases C and
        D an odd multiple other than 1 (no fine node at the coarse midpoint); ``coarse`` with
        ``multiples``, or a coarse schedule off the fine nodes.
    """
    problem = as_problem(problem)
    if problem.noise.n_states == 0:
        raise ValueError("reference_step_bias: needs a filter (white noise has no integral "
                         "to couple through)")
    h = float(problem.mcs.dt if dt is None else dt)
    problem = replace(problem, mcs=replace(
        problem.mcs, n_samples=int(problem.mcs.n_samples if n_samples is None else n_samples),
        seed=int(problem.mcs.seed if seed is None else seed), graded=False))
    if coarse is not None:
        if len(multiples):
            raise ValueError("multiples and coarse: give one of them (coarse runs on the "
                             "fine schedule's nodes, or multiples of its step)")
        times_f, _ = step_times_for(_with_step(problem, h))
        schedules = [np.asarray(t, dtype=float) for t in coarse]
        if not schedules:
            raise ValueError("coarse: at least one schedule")
        steps = np.array([np.diff(t).max() for t in [times_f, *schedules]])
    else:
        ks = np.asarray(multiples, dtype=np.int64)
        if ks.ndim != 1 or ks.size == 0 or np.any(ks < 1):
            raise ValueError(f"multiples: each an integer >= 1, got {multiples!r}")
        if np.any(ks.max() % ks):
            raise ValueError(f"multiples: each must divide the largest, got {multiples!r}")
        if problem.case in ("C", "D") and np.any((ks % 2 == 1) & (ks > 1)):
            raise ValueError(f"multiples: case {problem.case} couples through F_s at each "
                             f"coarse step's midpoint, a fine node only for an even multiple "
                             f"(or 1), got {multiples!r}")
        kmax = int(ks.max())
        # the coarsest schedule is the reference's own at kmax h (equal steps between the
        # stiffness switches); the others split each of its steps into equal parts
        times_c, _ = step_times_for(_with_step(problem, kmax * h))

        def split(parts):
            frac = np.arange(parts) / parts
            return np.append((times_c[:-1, None] + np.diff(times_c)[:, None] * frac).ravel(),
                             times_c[-1])

        times_f = split(kmax)
        schedules = [split(kmax // int(k)) for k in ks]
        steps = np.concatenate([[h], ks * h])
    plan_f, times_f, _ = make_plan(_with_step(problem, h), times=times_f,
                                   dt=float(np.diff(times_f).max()))
    ends = np.full((len(schedules), times_f.size - 1), -1, np.int64)
    mids = np.zeros((len(schedules), times_f.size - 1), np.int8)
    tables, row = [], 0
    for j, times in enumerate(schedules):
        pos = _coarse_nodes(times_f, times, problem.case in ("C", "D"))
        n_fine = np.diff(pos)  # fine steps per coarse step
        ends[j, pos[1:] - 1] = row + np.arange(n_fine.size)
        one = n_fine == 1
        mids[j, pos[:-1][one]] = MID_OWN
        mids[j, (pos[:-1] + n_fine // 2 - 1)[~one]] = MID_NODE
        h_c = float(np.diff(times).max())
        tables.append(make_plan(_with_step(problem, h_c), times=times_f[pos], dt=h_c)[0].consts)
        row += n_fine.size
    cc = np.ascontiguousarray(np.concatenate(tables))
    n = plan_f.n_samples
    sizes = np.array([plan_f.chunk_len(k) for k in range(plan_f.n_chunks)], np.int64)
    nr, n_save, n_max = 1 + len(schedules), plan_f.n_save, int(plan_f.nbin[:2].max())
    hist = np.zeros((nr, n_save, 2, n_max), np.int64)
    flips = np.zeros((nr - 1, n_save, 2, n_max), np.int64)
    below = np.zeros((nr, n_save), np.int64)
    cross = np.zeros((nr, 2), np.int64)
    batch = BATCH_PER_THREAD * nb.get_num_threads()
    with tqdm(total=sizes.size, unit="chunk", disable=not progress, desc="step bias") as bar:
        for first in range(0, sizes.size, batch):  # counts are integers: any order, same sums
            part = sizes[first:first + batch]
            h_p = np.zeros((part.size, *hist.shape), np.int64)
            f_p = np.zeros((part.size, *flips.shape), np.int64)
            b_p = np.zeros((part.size, *below.shape), np.int64)
            c_p = np.zeros((part.size, *cross.shape), np.int64)
            gens = chunk_states(plan_f.seed, first, part.size)
            _coupled_batch(gens, part, plan_f.consts, cc, ends, mids, plan_f.save_at,
                           plan_f.init, plan_f.gp, plan_f.nf, plan_f.lin, plan_f.lo,
                           plan_f.inv_h, plan_f.nbin, h_p, f_p, b_p, c_p)
            hist += h_p.sum(0)
            flips += f_p.sum(0)
            below += b_p.sum(0)
            cross += c_p.sum(0)
            bar.update(part.size)
    l1 = np.abs(hist[1:] - hist[:1]).sum(-1) / n
    floor = np.sqrt(2.0 * flips / math.pi).sum(-1) / n
    save = times_f[plan_f.save_at >= 0]
    return {"dt": steps, "save": save, "hist": hist, "below": below,
            "crossings": cross, "l1": l1, "l1_coupled_noise": floor,
            "flipped": flips.sum(-1) / (2 * n), "n": n}
