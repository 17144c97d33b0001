"""PI to the periodic steady state, ``[time] end = "stationary"`` (:mod:`gearpi.stationary`:
the criterion, the saved period and the result's convergence record)."""

from __future__ import annotations

import math

import xarray as xr

from ..analysis import l1_distance
from ..first_passage import settled
from ..problem import Problem, as_problem
from ..stationary import Convergence, final_period, phase_index, refuse_checkpoint
from .solver import PIEngine


def solve_pi_stationary(problem: Problem, *, progress: bool = True,
                        pullback: str | None = None, checkpoint=None) -> xr.Dataset:
    """PI to the periodic steady state (:mod:`gearpi.stationary`). The engine runs its normal
    loop over the candidate saves of ``problem.save_times``; its ``on_save`` hook compares
    each period sample with the previous one, keeps only the last ``save_phases + 1`` saves
    and stops the run when :class:`~gearpi.stationary.Convergence` says so. With
    ``[first_passage]`` the period's change is the relative change of the survival's decay
    rate per period (tested against ``time.tol``), and the result's ``fp_mean_time``
    (:func:`gearpi.first_passage.mean_time_to_event`) extrapolates the settled decay.

    Parameters
    ----------
    problem : Problem
        The run, with ``[time] end = "stationary"`` (a Config is turned into one).
    progress, pullback
        As :func:`gearpi.pi.solve_pi`.
    checkpoint : Checkpointer, optional
        Only one without a folder (the stop-on-signal control and the per-step guard): the
        convergence history is not part of the engine's state.

    Returns
    -------
    xarray.Dataset
        The final mesh period (1 or ``save_phases + 1`` save times) with the convergence
        record (``stationary_*`` variables over ``period`` and attributes).

    Raises
    ------
    CheckpointRefused
        A checkpoint with a folder.
    """
    refuse_checkpoint(checkpoint)
    problem = as_problem(problem)
    eng = PIEngine(problem, pullback)
    conv = Convergence.of(problem.steady, "pi")
    k, t_p = problem.steady.save_phases, problem.t_p
    x1, x2 = eng.grid["x1"].nodes, eng.grid["x2"].nodes

    survival, rates = [], []
    if eng.fp is not None:
        conv.quantity = "relative change of the survival's decay rate per period"

    def change_of(saved: list) -> float:
        """The period's change: the joint PDF's L1 change, or with ``[first_passage]`` the
        relative change of the survival's decay rate ``-ln(S_n / S_{n-1}) / t_p`` (the
        surviving density's shape has settled when its decay rate has); 0 once the survival
        has settled (:func:`~gearpi.first_passage.settled`; the paper's cases C and D once
        the response is on its attractor: the mean time is infinite)."""
        if eng.fp is None:
            return l1_distance(saved[-1][1], saved[-1 - k][1], x1, x2)
        survival.append(1.0 - eng.fp.initial - sum(eng.history["first_passage"]))
        if len(survival) >= 2:
            rates.append(-math.log(survival[-1] / survival[-2]) / t_p
                         if survival[-1] > 0.0 and survival[-2] > 0.0 else math.nan)
        if settled(rates, t_p):
            return 0.0  # the survival has settled: the event may never come (E[T] = inf)
        if len(rates) < 2 or not rates[-1] > 0.0:
            return math.inf
        return abs(rates[-1] - rates[-2]) / rates[-1]

    def on_save(saved_t: list, saved: list) -> bool:
        stop = False
        j = phase_index(saved_t[-1], t_p, k)
        if j > 0 and j % k == 0:  # a period sample; the previous one is k saves back
            mass = saved[-1][2]
            if eng.fp is not None:  # the faces' losses only, not the first passages
                mass += eng.fp.initial + sum(eng.history["first_passage"])
            stop = conv.check(change_of(saved), mass)
        del saved_t[: -(k + 1)], saved[: -(k + 1)]
        return stop

    ds = eng.run(progress, checkpoint, on_save=on_save)
    return conv.annotate(final_period(ds, k))
