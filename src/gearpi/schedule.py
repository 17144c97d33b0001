"""Step schedules shared by PI and MCS: steps never straddle a stiffness switch or a save time.

Times are model time. :func:`breakpoints` are the instants every schedule must hit;
:func:`fixed_schedule` splits each interval between them into equal steps of at most ``dt``.
"""

from __future__ import annotations

import math

import numpy as np

from .config import MERGE_RTOL
from .problem import Problem, as_problem, pi_step_at
from .tolerances import CEIL_SLACK


def breakpoints(problem: Problem, t_end: float | None = None) -> np.ndarray:
    """Sorted instants in ``[0, t_end]``: 0, the save times, the stiffness switches, t_end.

    Parameters
    ----------
    problem : Problem
        Its save times (a Config is turned into one) and gear model.
    t_end : float, optional
        The last instant (model time); default the last save time.

    Returns
    -------
    numpy.ndarray
        The instants (n,), model time, instants closer than :data:`MERGE_RTOL` (relative to
        ``max(t_end, 1)``) merged.
    """
    problem = as_problem(problem)
    save = problem.save_times
    t_end = save[-1] if t_end is None else t_end
    pts = np.concatenate([[0.0, t_end], save, problem.gear.switch_times(0.0, t_end)])
    pts = np.unique(pts[(pts >= 0.0) & (pts <= t_end)])
    keep = np.concatenate([[True], np.diff(pts) > MERGE_RTOL * max(t_end, 1.0)])
    return pts[keep]


def fixed_schedule(problem: Problem, dt: float | None = None,
                   graded: bool | None = None, step_at=None) -> np.ndarray:
    """Step times ``t_0 = 0 < t_1 < ... < t_N = end`` for steps of at most ``dt``, equal
    within each interval between :func:`breakpoints`; graded (case C, ``[pi] graded``), each
    interval's steps are at most :func:`~gearpi.problem.pi_step_at` at its end, or
    ``step_at`` there (the reference MCS's graded sub-step,
    :func:`~gearpi.problem.reference_step_at`).

    Parameters
    ----------
    problem : Problem
        Its save times (the last one ends the schedule) and gear model.
    dt : float, optional
        The longest step (model time); default ``problem.pi.dt``.
    graded : bool, optional
        Grade the steps by case C's load phase; default ``problem.pi.graded``.
    step_at : callable, optional
        ``step_at(t)``: each interval's longest step from its end ``t`` (model time),
        instead of ``dt`` and ``graded``.

    Returns
    -------
    numpy.ndarray
        The step times (N + 1,), model time.
    """
    problem = as_problem(problem)
    dt = problem.pi.dt if dt is None else dt
    graded = problem.pi.graded if graded is None else graded
    pts = breakpoints(problem)
    if pts.size == 1:
        return pts
    pieces = [pts[:1]]
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        if step_at is not None:
            h = step_at(b)
        else:
            h = pi_step_at(problem.pi, problem.gear, problem.noise, b, dt) if graded else dt
        n = max(1, math.ceil((b - a) / h - CEIL_SLACK))
        pieces.append(np.linspace(a, b, n + 1)[1:])
    return np.concatenate(pieces)
