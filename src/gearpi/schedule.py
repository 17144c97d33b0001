"""Step schedules shared by PI and MCS: steps never straddle a stiffness switch or a save time.

Times are model time. :func:`breakpoints` are the instants every schedule must hit;
:func:`fixed_schedule` splits each interval between them into equal steps of at most ``dt``.
"""

from __future__ import annotations

import math

import numpy as np

from .config import MERGE_RTOL, Config
from .tolerances import CEIL_SLACK


def breakpoints(cfg: Config, t_end: float | None = None) -> np.ndarray:
    """Sorted instants in ``[0, t_end]``: 0, the save times, the stiffness switches, t_end."""
    t_end = cfg.save_times()[-1] if t_end is None else t_end
    gear = cfg.gear()
    pts = np.concatenate([[0.0, t_end], cfg.save_times(), gear.switch_times(0.0, t_end)])
    pts = np.unique(pts[(pts >= 0.0) & (pts <= t_end)])
    keep = np.concatenate([[True], np.diff(pts) > MERGE_RTOL * max(t_end, 1.0)])
    return pts[keep]


def fixed_schedule(cfg: Config, dt: float | None = None) -> np.ndarray:
    """Step times ``t_0 = 0 < t_1 < ... < t_N = end`` (model time) for steps of at most ``dt``
    (model time; default ``[pi] dt`` converted by the time unit), equal within each interval
    between :func:`breakpoints`."""
    dt = cfg.pi.dt * cfg.time_scale if dt is None else dt
    pts = breakpoints(cfg)
    if pts.size == 1:
        return pts
    pieces = [pts[:1]]
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        n = max(1, math.ceil((b - a) / dt - CEIL_SLACK))
        pieces.append(np.linspace(a, b, n + 1)[1:])
    return np.concatenate(pieces)
