"""Path integration's options in model time (:class:`PIOptions`), below the grid whose default
rules read them (:mod:`gearpi.grid`); :mod:`gearpi.problem` builds them once with the rest of
the :class:`~gearpi.problem.Problem` and exports them with the other method options.
"""

from __future__ import annotations

from dataclasses import dataclass

from .config import Config

__all__ = ["PIOptions", "pi_options"]


@dataclass(frozen=True)
class PIOptions:
    """Path integration options (``[pi]``), steps in model time.

    Attributes
    ----------
    stepping : {"fixed", "adaptive", "event"}
    pullback : {"backward", "newton"}
    spline_order : {3, 5}
    adapt_box : bool
    box_tail : float
        Mass dropped per side and axis when the adaptive box shrinks.
    dt, dt_min, dt_max : float
        The fixed step and the bounds of eq. (21)'s adaptive one (model time).
    active_threshold : float or None
        The active set's mass budget dropped per step (:mod:`gearpi.pi.active`); None or
        0: the dense engine.
    substeps : int
        RK4 steps per gear step ``X(dt)`` of the chain (issue 17; MCS ``rkm`` and
        :func:`gearpi.exact.chain_moments` follow it too).
    chain : {"frozen", "bridge", "matched"}
        How ``X(dt)`` sees the filter output (:func:`gearpi.model.sde.chain_factors`).
    graded : bool
        Case C: the fixed step shortens through the run by the load phase's rule, ``dt``
        the longest (:func:`gearpi.defaults.case_c_graded_step`).
    """

    stepping: str
    pullback: str
    spline_order: int
    adapt_box: bool
    box_tail: float
    dt: float
    dt_min: float
    dt_max: float
    active_threshold: float | None = None
    substeps: int = 1
    chain: str = "frozen"
    graded: bool = False


def pi_options(cfg: Config) -> PIOptions:
    """The :class:`PIOptions` of ``cfg``'s ``[pi]``, its steps in model time.

    Parameters
    ----------
    cfg : Config
        A validated config.

    Returns
    -------
    PIOptions
        ``[pi]``'s options, ``dt``, ``dt_min`` and ``dt_max`` converted to model time
        (``cfg.time_scale``).
    """
    p, scale = cfg.pi, cfg.time_scale
    return PIOptions(p.stepping, p.pullback, p.spline_order, p.adapt_box, p.box_tail,
                     p.dt * scale, p.dt_min * scale, p.dt_max * scale, p.active_threshold,
                     p.substeps, p.chain, bool(p.graded))
