"""The state-space grid shared by PI (nodes) and MCS (histogram bins centred on the nodes)."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .config import AxisConfig, Config, ConfigError

#: default node counts per axis (x1, x2, then filter axes for 1 and 2 filter states)
#: 241 x 161 in (x1, x2): the coarsest measured to meet issue 4's L1 <= 0.015 against MCS at
#: 10 t_p in cases A (F1, F2, F3) and B (121 x 81 misses it for A-F1, A-F3 and B; BENCHMARKS)
DEFAULT_N = {"x1": 241, "x2": 161, "x3_first": 31, "x3_second": 25, "x4": 25}
#: default (x1, x2) node counts grow beyond DEFAULT_N until the spacing is at most
#: 1/NODES_PER_NOISE_STD of :func:`response_noise_std`: B-F3 (std 0.069 in x1) missed the
#: target with 2.8 spacings per std (241 nodes over 6: L1 0.019) and met it with 4.1 (361:
#: 0.0116), A-F3 (the same std) passed at 2.8 by the smallest margin (0.0098); BENCHMARKS
NODES_PER_NOISE_STD = 4.0
#: the most nodes that rule gives an axis (case D's noise would ask for ~2700: its peaks need
#: a grid per attractor, not a finer uniform one; the finest measured uniform grid is 361 x 241)
MAX_DEFAULT_N = {"x1": 361, "x2": 241}
#: case C: default x3 nodes so that the loading phases (Omega_h + lambda x3) t of neighbouring
#: nodes differ by at most this at the end (rad): C-F1 at t_p/400 missed the target with 1.6
#: (31 nodes, L1 0.028) and met it with 0.8 (61 nodes, 0.0091); BENCHMARKS
CASE_C_PHASE_PER_NODE = 0.8
#: the most x3 nodes that rule gives (a run to the steady state would ask for thousands)
MAX_DEFAULT_N3_CASE_C = 121
#: half-width of a default filter axis, in stationary standard deviations
FILTER_HALF_WIDTH_STD = 5.0


def trapezoid_weights(x) -> np.ndarray:
    """Trapezoid weights (n,) of the uniform nodes ``x``."""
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
        return tuple(a.name for a in self.axes)

    def __getitem__(self, name: str) -> Axis:
        return self.axes[self.names.index(name)]

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(a.n for a in self.axes)


#: half-width added to the deterministic envelope, in stationary response std of the noise
NOISE_MARGIN_STD = 5.0
#: half-width of the initial-PDF part of the default box, in initial std (eq. 20)
INITIAL_HALF_WIDTH_STD = 5.0


def response_noise_std(cfg: Config) -> tuple[float, float]:
    """Stationary std of ``(x1, x2)`` that the noise alone drives in the linear oscillator
    ``x1'' + 2 zeta x1' + k_mean x1 = g F_s`` (the mean mesh stiffness; ``g`` the noise's gain on
    the load: ``lambda`` in case A, ``lambda c`` in B, ``A lambda`` in D, and in C
    ``A min(lambda t_end, 1)``: a frequency error moves the phase by ``lambda F_s t``).
    A Lyapunov equation of the (x1, x2, filter) system; for sizing the grid, not an answer.
    ``(0, 0)`` where that linear system has no stationary law (unstable: zeta <= 0, k <= 0)."""
    from scipy.linalg import solve_continuous_lyapunov

    from .model.gear import mesh_stiffness_array

    gp = cfg.gear().params()
    flt = cfg.noise_filter()
    tp = 2.0 * np.pi / gp.Omega_h
    amp = gp.F_ah * gp.c
    t_end = max(cfg.save_times())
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
        return 0.0, 0.0  # not asymptotically stable: no stationary law
    P = solve_continuous_lyapunov(M, -np.outer(B, B))
    return float(np.sqrt(P[0, 0])), float(np.sqrt(P[1, 1]))


@lru_cache(maxsize=64)
def _default_xbox(toml: str) -> tuple[float, float, float, float]:
    cfg = Config.model_validate(tomllib.loads(toml))  # valid: it came from a Config
    from .deterministic import envelope

    m, s = cfg.initial.mean, cfg.initial.std
    periods = max(cfg.save_times()) * cfg.model.Omega_h / (2 * np.pi)
    e1lo, e1hi, e2lo, e2hi = envelope(cfg, periods)
    s1, s2 = response_noise_std(cfg)
    w = INITIAL_HALF_WIDTH_STD
    return (min(m[0] - w * s[0], e1lo - NOISE_MARGIN_STD * s1),
            max(m[0] + w * s[0], e1hi + NOISE_MARGIN_STD * s1),
            min(m[1] - w * s[1], e2lo - NOISE_MARGIN_STD * s2),
            max(m[1] + w * s[1], e2hi + NOISE_MARGIN_STD * s2))


def default_xbox(cfg: Config) -> tuple[float, float, float, float]:
    """Default ``(x1_min, x1_max, x2_min, x2_max)``: the initial PDF's +-5 std box (eq. 20)
    joined with the noise-free orbits of its bulk over the run (:func:`gearpi.deterministic.
    envelope`: transients and attractors) widened by :data:`NOISE_MARGIN_STD` times
    :func:`response_noise_std`. Cached per config."""
    return _default_xbox(cfg.to_toml())


def nodes_to_resolve(width: float, spacing: float) -> int:
    """The fewest odd number of uniform nodes over ``width`` whose spacing is <= ``spacing``."""
    need = math.ceil(width / spacing) + 1
    return need + (need + 1) % 2


def default_xnodes(cfg: Config, box: tuple[float, float, float, float]) -> tuple[int, int]:
    """Default node counts of x1 and x2 on ``box`` = (x1_min, x1_max, x2_min, x2_max):
    :data:`DEFAULT_N`, or more (odd, at most :data:`MAX_DEFAULT_N`) so that the spacing is at
    most ``std / NODES_PER_NOISE_STD`` of :func:`response_noise_std` (no noise: DEFAULT_N)."""
    out = []
    for (lo, hi), s, name in zip((box[:2], box[2:]), response_noise_std(cfg), ("x1", "x2"),
                                 strict=True):
        n = DEFAULT_N[name]
        if s > 0.0:
            need = nodes_to_resolve(hi - lo, s / NODES_PER_NOISE_STD)
            n = max(n, min(MAX_DEFAULT_N[name], need))
        out.append(n)
    return out[0], out[1]


def default_x3_nodes(cfg: Config, width: float) -> int:
    """Default x3 node count of the first-order filter over ``width``: :data:`DEFAULT_N`; in
    case C more (odd, at most :data:`MAX_DEFAULT_N3_CASE_C`), so that neighbouring nodes'
    loading phases ``lambda x3 t`` differ by at most :data:`CASE_C_PHASE_PER_NODE` at the end."""
    n = DEFAULT_N["x3_first"]
    phase_per_x3 = cfg.gear().params().lam * max(cfg.save_times()) if cfg.model.case == "C" else 0
    if phase_per_x3 > 0.0:  # (none at t_end = 0 or without noise)
        need = nodes_to_resolve(width, CASE_C_PHASE_PER_NODE / phase_per_x3)
        n = max(n, min(MAX_DEFAULT_N3_CASE_C, need))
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
    """The grid of ``cfg``: keys given in ``[grid]`` as they are, the others by default: the
    (x1, x2) bounds of :func:`default_xbox`, filter axes +- :data:`FILTER_HALF_WIDTH_STD`
    stationary std, node counts :data:`DEFAULT_N` (x1, x2: :func:`default_xnodes`)."""
    g = cfg.grid
    need = any(a is None or a.min is None or a.max is None for a in (g.x1, g.x2))
    lo1, hi1, lo2, hi2 = default_xbox(cfg) if need else (0.0, 1.0, 0.0, 1.0)
    x1, x2 = _axis("x1", g.x1, lo1, hi1, 1), _axis("x2", g.x2, lo2, hi2, 1)  # bounds only
    given = all(a is not None and a.n is not None for a in (g.x1, g.x2))
    n1, n2 = (1, 1) if given else default_xnodes(cfg, (x1.min, x1.max, x2.min, x2.max))
    axes = [_axis("x1", g.x1, lo1, hi1, n1), _axis("x2", g.x2, lo2, hi2, n2)]
    flt = cfg.noise_filter()
    if flt.n_states:
        std = np.sqrt(np.diag(flt.stationary_covariance())) * FILTER_HALF_WIDTH_STD
        if flt.n_states == 1:
            axes.append(_axis("x3", g.x3, -std[0], std[0], default_x3_nodes(cfg, 2 * std[0])))
        else:
            axes.append(_axis("x3", g.x3, -std[0], std[0], DEFAULT_N["x3_second"]))
            axes.append(_axis("x4", g.x4, -std[1], std[1], DEFAULT_N["x4"]))
    return Grid(tuple(axes))
