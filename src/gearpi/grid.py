"""The state-space grid shared by PI (nodes) and MCS (histogram bins centred on the nodes)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .config import AxisConfig, Config, ConfigError, GridConfig
from .defaults import (  # the measured rules (the section of each: gearpi.defaults)
    BOX_NODES_PER_NOISE_STD,
    CASE_C_PHASE_PER_NODE,
    CASE_D_SHIFT_PER_NODE,
    CASE_D_X3_ALPHA_DT_MAX,
    DEFAULT_N,
    FILTER_HALF_WIDTH_STD,
    FP_STATIONARY_FILTER_HALF_WIDTH_STD,
    FP_STATIONARY_MAX_N1,
    FP_STATIONARY_X1_REFINE,
    INITIAL_HALF_WIDTH_STD,
    MAX_DEFAULT_N,
    MAX_DEFAULT_N3,
    MAX_DEFAULT_N_BOX,
    MAX_DEFAULT_NODES_BOX,
    MIN_N3_CASE_D,
    NODES_PER_NOISE_STD,
    NOISE_MARGIN_STD,
)
from .deterministic import envelope
from .model import GearModel, NoiseFilter
from .model.gear import mesh_stiffness_array
from .options import PIOptions, pi_options


def trapezoid_weights(x) -> np.ndarray:
    """Trapezoid weights (n,) of the uniform nodes ``x``.

    Parameters
    ----------
    x : array_like
        Equally spaced nodes, shape ``(n,)``, ``n >= 2``.

    Returns
    -------
    numpy.ndarray
        ``h/2, h, ..., h, h/2``, shape ``(n,)``, in the units of ``x``.
    """
    x = np.asarray(x, dtype=float)
    h = (x[-1] - x[0]) / (x.size - 1)
    w = np.full(x.size, h)
    w[0] = w[-1] = 0.5 * h
    return w


@dataclass(frozen=True)
class Axis:
    """A uniform axis of ``n`` nodes from ``min`` to ``max`` (inclusive)."""

    name: str
    min: float
    max: float
    n: int

    @property
    def nodes(self) -> np.ndarray:
        """The ``n`` nodes from ``min`` to ``max``, shape ``(n,)``."""
        return np.linspace(self.min, self.max, self.n)

    @property
    def h(self) -> float:
        """Node spacing."""
        return (self.max - self.min) / (self.n - 1)

    @property
    def weights(self) -> np.ndarray:
        """Trapezoid weights of the nodes."""
        return trapezoid_weights(self.nodes)

    @property
    def edges(self) -> np.ndarray:
        """Bin edges centred on the nodes (``n + 1`` values; outer bins half outside)."""
        return np.linspace(self.min - 0.5 * self.h, self.max + 0.5 * self.h, self.n + 1)


@dataclass(frozen=True)
class Grid:
    """Axes ``x1, x2`` and 0-2 filter axes ``x3, x4``."""

    axes: tuple[Axis, ...]

    @property
    def names(self) -> tuple[str, ...]:
        """The axis names, ``("x1", "x2", ...)``."""
        return tuple(a.name for a in self.axes)

    def __getitem__(self, name: str) -> Axis:
        return self.axes[self.names.index(name)]

    @property
    def shape(self) -> tuple[int, ...]:
        """Node counts per axis (the shape of a density on the grid)."""
        return tuple(a.n for a in self.axes)


def noise_covariance(gear: GearModel, flt: NoiseFilter, t_end: float) -> np.ndarray | None:
    """Stationary covariance (2 + n, 2 + n) of ``(x1, x2, filter states)`` that the noise alone
    drives in the linear oscillator ``x1'' + 2 zeta x1' + k_mean x1 = g F_s`` (the mean mesh
    stiffness; ``g`` the noise's gain on the load: ``lambda`` in case A, ``lambda c`` in B,
    ``A lambda`` in D, and in C ``A min(lambda t_end, 1)``: a frequency error moves the phase by
    ``lambda F_s t``). A Lyapunov equation; for sizing the grid, not an answer. None where that
    linear system has no stationary law (unstable: zeta <= 0, k <= 0).

    Parameters
    ----------
    gear : GearModel
        The gear pair.
    flt : NoiseFilter
        The noise model.
    t_end : float
        The end of the run (model time; case C's gain).

    Returns
    -------
    numpy.ndarray or None
        The covariance (2 + n, 2 + n), n the filter's states, model units.
    """
    from scipy.linalg import solve_continuous_lyapunov

    gp, tp = gear.params(), gear.t_p
    amp = gp.F_ah * gp.c
    g = (gp.lam, gp.lam * gp.c, amp * min(gp.lam * t_end, 1.0), amp * gp.lam)[gp.case]
    k = float(mesh_stiffness_array(np.linspace(0.0, tp, 64, endpoint=False), gp).mean())
    n = flt.n_states
    M = np.zeros((2 + n, 2 + n))
    M[0, 1], M[1, 0], M[1, 1] = 1.0, -k, -2.0 * gp.zeta
    B = np.zeros(2 + n)
    if n == 0:
        B[1] = g
    else:
        M[1, 2 + flt.out] = g
        M[2:, 2:] = flt.drift_matrix
        B[2:] = flt.diffusion_vector
    if np.linalg.eigvals(M).real.max() >= 0.0:
        return None  # not asymptotically stable: no stationary law
    return solve_continuous_lyapunov(M, -np.outer(B, B))


def response_noise_std(gear: GearModel, flt: NoiseFilter, t_end: float) -> tuple[float, float]:
    """Stationary std of ``(x1, x2)`` of :func:`noise_covariance`.

    Parameters
    ----------
    gear : GearModel
        The gear pair.
    flt : NoiseFilter
        The noise model.
    t_end : float
        The end of the run (model time).

    Returns
    -------
    tuple of (float, float)
        The std of x1 and x2 (model units); ``(0, 0)`` where there is no stationary law.
    """
    P = noise_covariance(gear, flt, t_end)
    if P is None:
        return 0.0, 0.0
    return float(np.sqrt(P[0, 0])), float(np.sqrt(P[1, 1]))


def conditional_shift_per_x3(gear: GearModel, flt: NoiseFilter, t_end: float) -> float:
    """How far the (x1, x2) response moves per unit of the first-order filter state x3, in its
    own conditional std (:func:`noise_covariance`, Gaussian conditioning): the largest over
    x1, x2 of ``|P_i3| / P_33 / sqrt(P_ii - P_i3^2 / P_33)``. Independent of the noise's gain, so
    a property of the filter and the oscillator: 0.68 for F1, 0.22 for F2, 0.14 for F3 with the
    paper's parameters.

    Parameters
    ----------
    gear : GearModel
        The gear pair.
    flt : NoiseFilter
        The noise model.
    t_end : float
        The end of the run (model time).

    Returns
    -------
    float
        The shift (conditional std per unit of x3); 0 without a first-order filter or a
        stationary law.
    """
    P = noise_covariance(gear, flt, t_end)
    if P is None or flt.n_states != 1 or P[2, 2] <= 0.0:
        return 0.0
    out = 0.0
    for i in (0, 1):
        cond = P[i, i] - P[i, 2] ** 2 / P[2, 2]
        if cond > 0.0:
            out = max(out, abs(P[i, 2]) / P[2, 2] / math.sqrt(cond))
    return out


@lru_cache(maxsize=64)
def default_xbox(gear: GearModel, flt: NoiseFilter, m: tuple[float, float],
                 s: tuple[float, float], t_end: float) -> tuple[float, float, float, float]:
    """Default ``(x1_min, x1_max, x2_min, x2_max)``: the initial PDF's +-5 std box (eq. 20)
    joined with the noise-free orbits of its bulk over the run (:func:`gearpi.deterministic.
    envelope`: transients and attractors) widened by :data:`NOISE_MARGIN_STD` times
    :func:`response_noise_std`. Cached on its arguments (the frozen gear model and filter, the
    initial PDF, the end time: the fields of :class:`gearpi.problem.Problem`).

    Parameters
    ----------
    gear : GearModel
        The gear pair.
    flt : NoiseFilter
        The noise model.
    m, s : tuple of (float, float)
        The initial PDF's mean and std of (x1, x2) (hashable: tuples).
    t_end : float
        The end of the run (model time).

    Returns
    -------
    tuple of 4 float
        The box (model units).
    """
    periods = t_end * gear.Omega_h / (2 * np.pi)
    e1lo, e1hi, e2lo, e2hi = envelope(gear, m, s, periods)
    s1, s2 = response_noise_std(gear, flt, t_end)
    w = INITIAL_HALF_WIDTH_STD
    return (min(m[0] - w * s[0], e1lo - NOISE_MARGIN_STD * s1),
            max(m[0] + w * s[0], e1hi + NOISE_MARGIN_STD * s1),
            min(m[1] - w * s[1], e2lo - NOISE_MARGIN_STD * s2),
            max(m[1] + w * s[1], e2hi + NOISE_MARGIN_STD * s2))


def nodes_to_resolve(width: float, spacing: float) -> int:
    """The fewest odd number of uniform nodes over ``width`` whose spacing is <= ``spacing``.

    Parameters
    ----------
    width : float
        The axis length (model units).
    spacing : float
        The largest spacing allowed (same units, > 0).

    Returns
    -------
    int
        The odd node count.
    """
    need = math.ceil(width / spacing) + 1
    return need + (need + 1) % 2


def default_xnodes(gear: GearModel, flt: NoiseFilter, t_end: float, pi: PIOptions,
                   box: tuple[float, float, float, float], n_filter: int = 1) -> tuple[int, int]:
    """Default node counts of x1 and x2 on ``box`` = (x1_min, x1_max, x2_min, x2_max):
    :data:`DEFAULT_N`, or more (odd, at most :data:`MAX_DEFAULT_N`) so that the spacing is at
    most ``std / NODES_PER_NOISE_STD`` of :func:`response_noise_std` (no noise: DEFAULT_N);
    with the adaptive box also at least ``std / BOX_NODES_PER_NOISE_STD`` (at most
    :data:`MAX_DEFAULT_N_BOX`, and both scaled down together where ``n1 n2 n_filter`` would
    exceed :data:`MAX_DEFAULT_NODES_BOX`), which only case D's narrow noise-driven spread
    reaches.

    Parameters
    ----------
    gear : GearModel
        The gear pair.
    flt : NoiseFilter
        The noise model.
    t_end : float
        The end of the run (model time).
    pi : PIOptions
        Its ``adapt_box`` selects the adaptive box's rule.
    box : tuple of 4 float
        The (x1, x2) bounds (model units).
    n_filter : int
        The filter axes' node count (their product; 1 without a filter).

    Returns
    -------
    tuple of (int, int)
        The node counts of x1 and x2 (odd).
    """
    widths = (box[1] - box[0], box[3] - box[2])
    names, stds = ("x1", "x2"), response_noise_std(gear, flt, t_end)
    fixed, boxed = [], []
    for w, s, name in zip(widths, stds, names, strict=True):
        n = DEFAULT_N[name]
        if s > 0.0:
            n = max(n, min(MAX_DEFAULT_N[name], nodes_to_resolve(w, s / NODES_PER_NOISE_STD)))
        fixed.append(n)
        need = nodes_to_resolve(w, s / BOX_NODES_PER_NOISE_STD) if s > 0.0 else 0
        boxed.append(min(MAX_DEFAULT_N_BOX[name], need))
    if not pi.adapt_box:
        return fixed[0], fixed[1]
    scale = min(1.0, math.sqrt(MAX_DEFAULT_NODES_BOX / max(n_filter * boxed[0] * boxed[1], 1)))
    out = []
    for n, nb in zip(fixed, boxed, strict=True):
        m = int(nb * scale)
        out.append(max(n, m - 1 + m % 2))  # odd, rounded down
    return out[0], out[1]


def longest_pi_step(pi: PIOptions) -> tuple[float, str]:
    """The longest PI step of ``pi`` (model time) and the ``[pi]`` key that sets it
    (``"pi.dt_max"`` with adaptive stepping, else ``"pi.dt"``).

    Parameters
    ----------
    pi : PIOptions
        The PI settings.

    Returns
    -------
    dt : float
        The longest step, model time (units of ``1/omega_n``).
    key : str
        ``"pi.dt_max"`` or ``"pi.dt"``.
    """
    if pi.stepping == "adaptive":
        return pi.dt_max, "pi.dt_max"
    return pi.dt, "pi.dt"


def default_x3_nodes(gear: GearModel, flt: NoiseFilter, t_end: float, pi: PIOptions,
                     width: float) -> int:
    """Default x3 node count of the first-order filter over ``width``: :data:`DEFAULT_N`; in
    case C more (odd, at most :data:`MAX_DEFAULT_N3`), so that neighbouring nodes'
    loading phases ``lambda x3 t`` differ by at most :data:`CASE_C_PHASE_PER_NODE` at the end;
    in case D with the adaptive box the fewest (odd, within :data:`MIN_N3_CASE_D` ..
    :data:`MAX_DEFAULT_N3`) whose
    neighbouring slices' responses differ by at most :data:`CASE_D_SHIFT_PER_NODE`
    conditional std (:func:`conditional_shift_per_x3`) and whose spacing is at most one PI
    step's noise std (:func:`longest_pi_step`; a step of at most
    :data:`CASE_D_X3_ALPHA_DT_MAX` / alpha).

    Parameters
    ----------
    gear : GearModel
        The gear pair.
    flt : NoiseFilter
        A first-order filter.
    t_end : float
        The end of the run (model time).
    pi : PIOptions
        The PI settings (its time step and adaptive box).
    width : float
        The x3 axis' width.

    Returns
    -------
    int
        The node count.
    """
    if gear.case == "D" and pi.adapt_box:
        shift = conditional_shift_per_x3(gear, flt, t_end)
        need = nodes_to_resolve(width, CASE_D_SHIFT_PER_NODE / shift) if shift > 0 else 0
        # and a spacing within one step's noise std (the kernel guard of gearpi.guards: on 11
        # nodes, 2.4 of F2's step std, the x3 marginal was 0.011 off in L1, 4e-4 on 31)
        step = min(longest_pi_step(pi)[0], CASE_D_X3_ALPHA_DT_MAX / flt.alpha)
        _, Q = flt.transition(step)
        if Q[0, 0] > 0.0:
            need = max(need, nodes_to_resolve(width, math.sqrt(Q[0, 0])))
        return min(MAX_DEFAULT_N3, max(MIN_N3_CASE_D, need))
    n = DEFAULT_N["x3_first"]
    phase_per_x3 = gear.params().lam * t_end if gear.case == "C" else 0
    if phase_per_x3 > 0.0:  # (none at t_end = 0 or without noise)
        need = nodes_to_resolve(width, CASE_C_PHASE_PER_NODE / phase_per_x3)
        n = max(n, min(MAX_DEFAULT_N3, need))
    return n


def _axis(name: str, given: AxisConfig | None, lo: float, hi: float, n: int) -> Axis:
    """An axis from its ``[grid]`` entry, each key left out taking its default."""
    g = given or AxisConfig()
    a = Axis(name, lo if g.min is None else g.min, hi if g.max is None else g.max,
             n if g.n is None else g.n)
    if not a.min < a.max:
        raise ConfigError(f"config error: grid.{name}: min ({a.min:.6g}) must be smaller than "
                          f"max ({a.max:.6g}) (a key left out takes its default)")
    return a


def resolve_grid(cfg: Config) -> Grid:
    """:func:`build_grid` of ``cfg``'s ``[grid]``, model and ``[pi]`` (for callers that hold a
    config; :meth:`gearpi.problem.Problem.from_config` builds the run's grid).

    Parameters
    ----------
    cfg : gearpi.config.Config
        The configuration.

    Returns
    -------
    Grid
        The grid (:func:`build_grid`).

    Raises
    ------
    gearpi.errors.ConfigError
        An axis whose ``min`` is not below its ``max`` (:func:`build_grid`).
    """
    return build_grid(cfg.grid, cfg.gear(), cfg.noise_filter(), tuple(cfg.initial.mean),
                      tuple(cfg.initial.std), max(cfg.save_times()), pi_options(cfg),
                      stationary_first_passage=(cfg.first_passage is not None
                                                and cfg.time.stationary))


def build_grid(g: GridConfig, gear: GearModel, flt: NoiseFilter,
               initial_mean: tuple[float, float], initial_std: tuple[float, float],
               t_end: float, pi: PIOptions, stationary_first_passage: bool = False) -> Grid:
    """The grid: keys given in ``[grid]`` as they are, the others by default: the (x1, x2)
    bounds of :func:`default_xbox`, filter axes +- :data:`FILTER_HALF_WIDTH_STD` stationary
    std, node counts :data:`DEFAULT_N` (x1, x2: :func:`default_xnodes`; x3 of a first-order
    filter: :func:`default_x3_nodes`).

    A stationary first-passage run (``stationary_first_passage``) follows its survival for up
    to ``max_periods`` periods, and the defaults are refined for it (measured on case A:
    :mod:`gearpi.defaults`): the filter axes span +-
    :data:`FP_STATIONARY_FILTER_HALF_WIDTH_STD` std at the default's spacing (31 -> 43
    nodes), and x1 has :data:`FP_STATIONARY_X1_REFINE` times the default's nodes per unit
    (``2 n - 1``), at most :data:`FP_STATIONARY_MAX_N1` (a default above that is kept).

    Parameters
    ----------
    g : GridConfig
        The ``[grid]`` section (axes given in whole, in part or not at all).
    gear : GearModel
        The gear pair.
    flt : NoiseFilter
        The noise model.
    initial_mean, initial_std : tuple of (float, float)
        The initial PDF's mean and std of (x1, x2).
    t_end : float
        The end of the run (model time).
    pi : PIOptions
        The PI settings (its time step and adaptive box).
    stationary_first_passage : bool
        ``[first_passage]`` with ``time.end = "stationary"``.

    Returns
    -------
    Grid
        The axes ``x1, x2`` and the filter axes.

    Raises
    ------
    ConfigError
        An axis whose min is not below its max (a key left out taking its default).
    """
    need = any(a is None or a.min is None or a.max is None for a in (g.x1, g.x2))
    lo1, hi1, lo2, hi2 = (default_xbox(gear, flt, initial_mean, initial_std, t_end) if need
                          else (0.0, 1.0, 0.0, 1.0))
    x1, x2 = _axis("x1", g.x1, lo1, hi1, 1), _axis("x2", g.x2, lo2, hi2, 1)  # bounds only
    widen = FP_STATIONARY_FILTER_HALF_WIDTH_STD / FILTER_HALF_WIDTH_STD
    widen = widen if stationary_first_passage else 1.0

    def wider(n: int) -> int:  # the node count over the widened span, at the same spacing
        return 2 * round((n - 1) * widen / 2) + 1

    filt = []
    if flt.n_states:
        std = np.sqrt(np.diag(flt.stationary_covariance())) * FILTER_HALF_WIDTH_STD
        if flt.n_states == 1:
            n3 = default_x3_nodes(gear, flt, t_end, pi, 2 * std[0])
            filt.append(_axis("x3", g.x3, -std[0] * widen, std[0] * widen, wider(n3)))
        else:
            filt.append(_axis("x3", g.x3, -std[0] * widen, std[0] * widen,
                              wider(DEFAULT_N["x3_second"])))
            filt.append(_axis("x4", g.x4, -std[1] * widen, std[1] * widen,
                              wider(DEFAULT_N["x4"])))
    given = all(a is not None and a.n is not None for a in (g.x1, g.x2))
    n_filter = math.prod(a.n for a in filt)
    n1, n2 = ((1, 1) if given else
              default_xnodes(gear, flt, t_end, pi, (x1.min, x1.max, x2.min, x2.max), n_filter))
    if stationary_first_passage and n1 < FP_STATIONARY_MAX_N1:
        n1 = min(FP_STATIONARY_X1_REFINE * (n1 - 1) + 1, FP_STATIONARY_MAX_N1)
    return Grid((_axis("x1", g.x1, lo1, hi1, n1), _axis("x2", g.x2, lo2, hi2, n2), *filt))
