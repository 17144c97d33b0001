"""The immutable problem a method solves, and each method's options, built once from a
:class:`~gearpi.config.Config` (issue 16).

The config is the TOML schema; :meth:`Problem.from_config` turns it into a :class:`Problem`
(the gear model, the noise filter, the initial PDF, the save times, the time scale, the case,
the resolved :class:`~gearpi.grid.Grid`, the first-passage event) with the method options
(:class:`PIOptions`, :class:`MCSOptions`, :class:`SteadyOptions`) resolved into model time,
so that the engines (:mod:`gearpi.pi`, :mod:`gearpi.mcs`, :mod:`gearpi.exact`) never read a
config. The full resolved config is kept as TOML text (``config_toml``) only to be stored in
the result (:func:`gearpi.io.make_result`).
"""

from __future__ import annotations

from dataclasses import dataclass

from .config import Config
from .defaults import (
    REFERENCE_FOLLOWS_PI_BELOW,
    REFERENCE_MAX_STEPS,
    REFERENCE_MIN_STEPS,
    REFERENCE_REFINEMENT,
    case_c_graded_step,
    case_c_phase_max,
)
from .grid import Grid, build_grid
from .model import GearModel, NoiseFilter
from .model.physical import derived_attrs
from .options import PIOptions, pi_options

__all__ = ["FirstPassageEvent", "MCSOptions", "PIOptions", "Problem", "SteadyOptions",
           "as_problem"]


@dataclass(frozen=True)
class MCSOptions:
    """Monte Carlo options (``[mcs]``).

    Attributes
    ----------
    n_samples : int
    scheme : {"rkm", "reference"}
    dt : float
        The scheme's step (model time), resolved from ``[mcs] dt`` or its default
        (:meth:`Problem.from_config`).
    seed : int
    chunk_size : int
    graded : bool
        The reference scheme's sub-steps follow PI's graded steps (case C, ``[pi] graded``)
        over :data:`~gearpi.defaults.REFERENCE_REFINEMENT` (:func:`reference_step_at`); ``dt``
        is then the longest. Set where ``[mcs] dt`` is not given.
    """

    n_samples: int
    scheme: str
    dt: float
    seed: int
    chunk_size: int
    graded: bool = False


@dataclass(frozen=True)
class SteadyOptions:
    """The steady-state run's criterion (``[time] end = "stationary"``,
    :mod:`gearpi.stationary`): L1 change ``tol`` per mesh period, at most ``max_periods``
    periods, ``save_phases`` saves in the final period."""

    tol: float
    max_periods: int
    save_phases: int


@dataclass(frozen=True)
class FirstPassageEvent:
    """``[first_passage]``: ``event`` (contact_loss, back_impact, below, above) and its
    ``level`` (x1; below/above only)."""

    event: str
    level: float | None


@dataclass(frozen=True)
class Problem:
    """One run's problem, immutable (module docstring).

    Attributes
    ----------
    gear : GearModel
    noise : NoiseFilter
    initial_mean, initial_std : tuple of (float, float)
        The Gaussian initial PDF of (x1, x2), eq. (20); the filter starts stationary.
    save_times : tuple of float
        Save times (model time); to the steady state every instant the run may save.
    time_scale : float
        Model time per config time unit (``t_p`` for periods, else 1).
    case : {"A", "B", "C", "D"}
    grid : Grid
        The resolved grid (:func:`gearpi.grid.build_grid`).
    steady : SteadyOptions or None
        The steady-state criterion; None for a run to a numeric end.
    first_passage : FirstPassageEvent or None
    pi : PIOptions
    mcs : MCSOptions
    noise_label : str
        The noise preset or kind (the result's ``noise`` attribute).
    config_toml : str
        The full resolved config as TOML (the result's ``config`` attribute; provenance only).
    derived : tuple of (str, float)
        The ``physical_*`` attributes of ``[physical]`` (empty without it).
    """

    gear: GearModel
    noise: NoiseFilter
    initial_mean: tuple[float, float]
    initial_std: tuple[float, float]
    save_times: tuple[float, ...]
    time_scale: float
    case: str
    grid: Grid
    steady: SteadyOptions | None
    first_passage: FirstPassageEvent | None
    pi: PIOptions
    mcs: MCSOptions
    noise_label: str
    config_toml: str
    derived: tuple[tuple[str, float], ...] = ()

    @property
    def stationary(self) -> bool:
        """A run to the periodic steady state."""
        return self.steady is not None

    @property
    def t_end(self) -> float:
        """The end of the run (model time): the last save time (the grid's rules' end)."""
        return max(self.save_times)

    @property
    def t_p(self) -> float:
        """The mesh period (model time)."""
        return self.gear.t_p

    @classmethod
    def from_config(cls, cfg: Config) -> Problem:
        """The problem of a validated config, with its grid and method options resolved.

        Parameters
        ----------
        cfg : Config
            A validated config (:func:`gearpi.config.load_config`).

        Returns
        -------
        Problem
            Its problem: the gear, noise filter, initial state, save times (model time) and
            each method's options.

        Raises
        ------
        ConfigError
            A ``[grid]`` axis given in part whose defaults do not fit it.
        """
        scale = cfg.time_scale
        t = cfg.time
        steady = (SteadyOptions(t.tol, t.max_periods, t.save_phases) if t.stationary
                  else None)
        fp = cfg.first_passage
        noise = cfg.noise
        gear, flt, pi = cfg.gear(), cfg.noise_filter(), pi_options(cfg)
        mean, std, times = tuple(cfg.initial.mean), tuple(cfg.initial.std), tuple(cfg.save_times())
        return cls(
            gear=gear, noise=flt, initial_mean=mean, initial_std=std, save_times=times,
            time_scale=scale, case=cfg.model.case,
            grid=build_grid(cfg.grid, gear, flt, mean, std, max(times), pi,
                            stationary_first_passage=fp is not None and t.stationary),
            steady=steady,
            first_passage=None if fp is None else FirstPassageEvent(fp.event, fp.level),
            pi=pi, mcs=_mcs_options(cfg, scale, gear.t_p, pi),
            noise_label=noise.preset if noise.preset not in (None, "none") else noise.kind,
            config_toml=cfg.to_toml(),
            derived=() if cfg.physical is None else tuple(derived_attrs(
                cfg.physical.build()).items()),
        )


def pi_step_at(pi: PIOptions, gear: GearModel, flt: NoiseFilter, t: float,
               dt_max: float | None = None) -> float:
    """PI's fixed step (model time) for an interval of its schedule that ends at ``t``:
    ``dt_max`` (default ``pi.dt``), or with ``pi.graded`` (case C) the graded step there
    (:func:`~gearpi.defaults.case_c_graded_step` under the chain's phase bound), at most
    ``dt_max``. At the run's end it is PI's shortest step.

    Parameters
    ----------
    pi : PIOptions
        The PI settings (``dt``, ``graded``, ``chain``).
    gear : GearModel
        The gear pair (its ``lambda`` and mesh period).
    flt : NoiseFilter
        The noise filter.
    t : float
        The end of the interval (model time).
    dt_max : float, optional
        The longest step (model time); default ``pi.dt``.

    Returns
    -------
    float
        The step (model time).
    """
    dt = pi.dt if dt_max is None else dt_max
    if not pi.graded:
        return dt
    return case_c_graded_step(flt, gear.params().lam, gear.t_p, t, dt,
                              case_c_phase_max(pi.chain))


def _mcs_options(cfg: Config, scale: float, t_p: float, pi: PIOptions) -> MCSOptions:
    """``[mcs]`` with its step resolved: ``[mcs] dt`` if set; else ``rkm`` steps as PI's
    ``[pi] dt`` (graded as PI's are), ``reference`` :func:`reference_step` of PI's ``dt``
    (model time); with PI's steps graded (case C), the reference's are too, each beside PI's
    step there (:func:`reference_step_at`), and ``dt`` is the longest."""
    m = cfg.mcs
    graded = False
    if m.dt is not None:
        dt = m.dt * scale
    elif m.scheme == "reference":
        graded = pi.graded
        dt = reference_step(pi.dt, t_p, cfg.model.case)
    else:
        dt = cfg.pi.dt * scale
    return MCSOptions(int(m.n_samples), m.scheme, dt, int(m.seed), int(m.chunk_size), graded)


def reference_step(pi_step: float, t_p: float, case: str) -> float:
    """The reference scheme's default sub-step (model time) beside a PI step ``pi_step``:
    ``t_p /`` :data:`~gearpi.defaults.REFERENCE_MIN_STEPS` (per case; measured converged by
    coupling in every case and filter of the paper), or, where PI's step is shorter than
    ``t_p /`` :data:`~gearpi.defaults.REFERENCE_FOLLOWS_PI_BELOW` (PI's general default: a
    shorter step follows a faster scale, case C's load phase or the user's choice), the
    longest ``t_p / (n 2^j)`` within ``pi_step /``
    :data:`~gearpi.defaults.REFERENCE_REFINEMENT`, no finer than ``t_p /``
    :data:`~gearpi.defaults.REFERENCE_MAX_STEPS`. Halvings of one step: every graded
    reference is a coarsening of the uniform one at its finest step, so the coupling of
    :mod:`gearpi.mcs.step_bias` measures the grading against it.

    Parameters
    ----------
    pi_step : float
        PI's step (model time).
    t_p : float
        The mesh period (model time).
    case : str
        The loading case, ``"A"`` ... ``"D"``.

    Returns
    -------
    float
        The sub-step (model time).
    """
    n = REFERENCE_MIN_STEPS[case]
    if pi_step >= t_p / REFERENCE_FOLLOWS_PI_BELOW * (1.0 - 1e-9):
        return t_p / n
    target = pi_step / REFERENCE_REFINEMENT
    while t_p / n > target * (1.0 + 1e-9) and n < REFERENCE_MAX_STEPS:
        n *= 2
    return t_p / n


def reference_step_at(problem: Problem, t: float) -> float:
    """The reference scheme's graded sub-step (``problem.mcs.graded``) for an interval of its
    schedule that ends at ``t``: :func:`reference_step` of PI's step there
    (:func:`pi_step_at`), at most ``problem.mcs.dt``.

    Parameters
    ----------
    problem : Problem
        The run (its PI options, gear pair, noise and resolved ``mcs.dt``).
    t : float
        The end of the interval (model time).

    Returns
    -------
    float
        The sub-step (model time).
    """
    pi_step = pi_step_at(problem.pi, problem.gear, problem.noise, t)
    return min(problem.mcs.dt, reference_step(pi_step, problem.t_p, problem.case))


def as_problem(run: Problem | Config) -> Problem:
    """``run`` itself, or the :class:`Problem` of a config (for callers that hold one:
    tests, benchmarks, the gallery; :func:`gearpi.api.solve` builds it once).

    Parameters
    ----------
    run : Problem or Config
        A problem, returned as is, or a validated config.

    Returns
    -------
    Problem
        The problem of ``run``.
    """
    return Problem.from_config(run) if isinstance(run, Config) else run
