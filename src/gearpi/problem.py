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
from .defaults import REFERENCE_MAX_STEPS, REFERENCE_REFINEMENT
from .grid import Grid, resolve_grid
from .model import GearModel, NoiseFilter
from .model.physical import derived_attrs

__all__ = ["FirstPassageEvent", "MCSOptions", "PIOptions", "Problem", "SteadyOptions",
           "as_problem"]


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
    """

    stepping: str
    pullback: str
    spline_order: int
    adapt_box: bool
    box_tail: float
    dt: float
    dt_min: float
    dt_max: float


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
    """

    n_samples: int
    scheme: str
    dt: float
    seed: int
    chunk_size: int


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
        The resolved grid (:func:`gearpi.grid.resolve_grid`).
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
    def t_p(self) -> float:
        """The mesh period (model time)."""
        return self.gear.t_p

    @classmethod
    def from_config(cls, cfg: Config) -> Problem:
        """The problem of a validated config, with its grid and method options resolved.

        Parameters
        ----------
        cfg : Config

        Returns
        -------
        Problem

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
        return cls(
            gear=cfg.gear(), noise=cfg.noise_filter(), initial_mean=tuple(cfg.initial.mean),
            initial_std=tuple(cfg.initial.std), save_times=tuple(cfg.save_times()),
            time_scale=scale, case=cfg.model.case, grid=resolve_grid(cfg), steady=steady,
            first_passage=None if fp is None else FirstPassageEvent(fp.event, fp.level),
            pi=_pi_options(cfg, scale), mcs=_mcs_options(cfg, scale),
            noise_label=noise.preset if noise.preset not in (None, "none") else noise.kind,
            config_toml=cfg.to_toml(),
            derived=() if cfg.physical is None else tuple(derived_attrs(
                cfg.physical.build()).items()),
        )


def _pi_options(cfg: Config, scale: float) -> PIOptions:
    p = cfg.pi
    return PIOptions(p.stepping, p.pullback, p.spline_order, p.adapt_box, p.box_tail,
                     p.dt * scale, p.dt_min * scale, p.dt_max * scale)


def _mcs_options(cfg: Config, scale: float) -> MCSOptions:
    """``[mcs]`` with its step resolved: ``[mcs] dt`` if set; else ``rkm`` steps as PI's
    ``[pi] dt``, ``reference`` PI's dt / :data:`~gearpi.defaults.REFERENCE_REFINEMENT` but
    no finer than ``t_p /`` :data:`~gearpi.defaults.REFERENCE_MAX_STEPS`."""
    m = cfg.mcs
    if m.dt is not None:
        dt = m.dt * scale
    elif m.scheme == "reference":
        dt = max(cfg.pi.dt * scale / REFERENCE_REFINEMENT, cfg.gear().t_p / REFERENCE_MAX_STEPS)
    else:
        dt = cfg.pi.dt * scale
    return MCSOptions(int(m.n_samples), m.scheme, dt, int(m.seed), int(m.chunk_size))


def as_problem(run: Problem | Config) -> Problem:
    """``run`` itself, or the :class:`Problem` of a config (for callers that hold one:
    tests, benchmarks, the gallery; :func:`gearpi.api.solve` builds it once)."""
    return Problem.from_config(run) if isinstance(run, Config) else run
