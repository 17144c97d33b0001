"""Time steps of the PI engine: fixed, adaptive by eq. (21), and the event-aware variant.

Every schedule hits the breakpoints of :func:`gearpi.schedule.breakpoints` (save times and
stiffness switches): no step straddles one. ``"fixed"`` and ``"event"`` use
:func:`gearpi.schedule.fixed_schedule` (``"event"`` differs in the pullback only, see
:mod:`gearpi.pi.pullback`); ``"adaptive"`` picks each step from the current x1 marginal,
paper eq. (21):

    dt = max[ (1 - max{p_x1(-1), p_x1(1)} / max p_x1) dt_max,  dt_min ],

then shortens it so that the interval to the next breakpoint is split into equal steps.
"""

from __future__ import annotations

import math

import numpy as np

from ..problem import Problem, as_problem
from ..schedule import breakpoints, fixed_schedule
from ..tolerances import CEIL_SLACK

STEPPINGS = ("fixed", "adaptive", "event")
#: relative slack under which a step reaching a breakpoint is taken to end on it
END_RTOL = 1e-9


def eq21_dt(x1_nodes: np.ndarray, pdf_x1: np.ndarray, dt_min: float, dt_max: float) -> float:
    """Step length of eq. (21) from the x1 marginal ``pdf_x1`` on ``x1_nodes`` (linear
    interpolation at the backlash boundaries ``x1 = +-1``).

    Parameters
    ----------
    x1_nodes : numpy.ndarray
        Shape (n1,), increasing x1 nodes (units of half the backlash).
    pdf_x1 : numpy.ndarray
        Shape (n1,), the x1 marginal on them.
    dt_min : float
        The shortest step (model time).
    dt_max : float
        The longest step (model time), taken where the marginal has no mass.

    Returns
    -------
    float
        The step (model time), in ``[dt_min, dt_max]`` (``dt_max`` for a PDF without mass).
    """
    peak = float(pdf_x1.max())
    if peak <= 0.0:
        return dt_max
    at_edges = max(np.interp(-1.0, x1_nodes, pdf_x1), np.interp(1.0, x1_nodes, pdf_x1))
    return max((1.0 - at_edges / peak) * dt_max, dt_min)


class Schedule:
    """Produces the step times: ``next_time(t, pdf_x1)`` is the end of the step from ``t``
    (model time), returned exactly equal to a breakpoint when the step ends on one."""

    def __init__(self, problem: Problem, x1_nodes: np.ndarray):
        problem = as_problem(problem)
        opt = problem.pi
        self.kind = opt.stepping
        self.dt_min, self.dt_max = opt.dt_min, opt.dt_max
        self.x1 = x1_nodes
        self.breaks = breakpoints(problem)
        self.t_end = float(self.breaks[-1])
        self._fixed = fixed_schedule(problem) if self.kind != "adaptive" else None

    def next_time(self, t: float, pdf_x1: np.ndarray, x1_nodes: np.ndarray | None = None
                  ) -> float:
        """The end of the step from ``t``: ``pdf_x1`` on ``x1_nodes`` (default: the nodes
        given at construction; the PI engine's adaptive box passes its current ones).

        Parameters
        ----------
        t : float
            The time reached (model time).
        pdf_x1 : numpy.ndarray
            Shape (n1,), the current x1 marginal (read by ``"adaptive"`` stepping only).
        x1_nodes : numpy.ndarray, optional
            Shape (n1,), the nodes of ``pdf_x1``.

        Returns
        -------
        float
            The end of the step (model time): the next breakpoint itself when the step
            ends on one.
        """
        tol = END_RTOL * max(1.0, abs(t))
        if self._fixed is not None:
            return float(self._fixed[np.searchsorted(self._fixed, t + tol, side="left")])
        x1 = self.x1 if x1_nodes is None else x1_nodes
        dt = eq21_dt(x1, pdf_x1, self.dt_min, self.dt_max)
        nxt = float(self.breaks[np.searchsorted(self.breaks, t + tol, side="left")])
        n = max(1, math.ceil((nxt - t) / dt - CEIL_SLACK))
        return nxt if n == 1 else t + (nxt - t) / n
