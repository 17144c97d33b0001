"""The paper's figures as data: what each shows and the runs (configs) it needs.

A :class:`Figure` names the paper's figure number, its kind (how it is drawn), the loading case
and the filter presets it covers. A :class:`Level` holds the numerical settings of a set
(``QUICK``, ``FULL``, or a smaller one for tests). :func:`runs_for` turns a figure and a level
into :class:`Run` s, each a full :class:`~gearpi.config.Config` and a method; runs that two
figures share (a PI run of Figs. 4 and 8 has save times 10 t_p and the stationary time) have
the same config, hence the same cache file.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from ..config import Config, config_from_dict
from ..grid import resolve_grid
from ..model.presets import FILTER_PRESETS, PAPER_INITIAL, PAPER_MODEL

#: the time of the paper's marginal comparisons, Figs. 4-7, 13-15, 17-19 (mesh periods)
MARGINAL_TIME = 10
FIRST_ORDER = ("F1", "F2", "F3")
SECOND_ALPHA = ("F_alpha1", "F_alpha2", "F_alpha3")
SECOND_BETA = ("F_beta1", "F_beta2", "F_beta3")

#: figure kinds (one plot function each, see :mod:`gearpi.paper.figures`)
KINDS = ("basins", "psd", "marginals", "joint", "marginals4d")


@dataclass(frozen=True)
class Level:
    """Numerical settings of a figure set. Grid sizes are node counts on gearpi's default axis
    ranges (:func:`gearpi.grid.resolve_grid`); ``n3d = n4d = pi_dt = None`` is *gearpi's
    defaults*: each run takes the grid, step, chain, adaptive box, active set and case C's
    graded step that a config without ``[grid]`` and ``[pi]`` gets (:mod:`gearpi.defaults`,
    the rules measured per case and filter in BENCHMARKS.md); a level with node counts fixes
    the grid and a fixed step ``pi_dt`` and switches the adaptive box and active set off.
    ``mcs_dt = None``: the reference scheme's default sub-step
    (:func:`gearpi.problem.reference_step`). Times in mesh periods."""

    name: str
    n3d: tuple[int, int, int] | None  # (x1, x2, x3) nodes, first-order filter
    n4d: tuple[int, int, int, int] | None  # (x1, x2, x3, x4) nodes, second-order filter
    pi_dt: float | None
    mcs_n: int
    mcs_dt: float | None  # reference scheme sub-step
    stationary_end: int  # whole mesh periods: the "stationary" (periodic) save time
    mcs_stationary: bool  # MCS also runs to the stationary time (distances there too)
    basins: tuple[int, int]  # initial conditions of Fig. 2
    mcs_seed: int = 1
    note: str = ""
    #: accept runs that lost more than the guard's limit through a face (a warning in their
    #: status instead of a refusal; :func:`gearpi.api.solve`)
    allow_loss: bool = False
    #: the figures the set draws by default (None: every figure of :data:`CATALOGUE`);
    #: ``gearpi paper --only`` picks any
    figures: tuple[int, ...] | None = None

    @property
    def defaults(self) -> bool:
        """Whether the runs take gearpi's per-case defaults (no node counts, no step)."""
        return self.n3d is None and self.n4d is None and self.pi_dt is None

    def describe(self) -> str:
        """One line: the grids, steps, samples and times of this level.

        Returns
        -------
        str
            The line (times in mesh periods).
        """
        if self.defaults:
            pi = ("gearpi's defaults per case and filter (grid, step, chain, adaptive box, "
                  "active set)")
        else:
            pi = (f"3D grid {'x'.join(map(str, self.n3d))}, 4D grid "
                  f"{'x'.join(map(str, self.n4d))}, PI dt = {self.pi_dt} t_p (fixed)")
        sub = "its default sub-step" if self.mcs_dt is None else f"dt = {self.mcs_dt} t_p"
        figs = ("" if self.figures is None else
                f", Figs. {', '.join(map(str, self.figures))}")
        return (f"{self.name}: {pi}, MCS {self.mcs_n} samples (reference scheme, {sub}), "
                f"stationary time {self.stationary_end} t_p, basins "
                f"{self.basins[0]}x{self.basins[1]}{figs}")


#: the quick set (``make run``): the figures of cases A and B (marginals, Figs. 4 and 5, and
#: joint PDFs at 10 t_p, Figs. 8 and 9, from the same runs) and the pictures without runs
#: (basins, PSDs) at gearpi's defaults, the accuracy of the full set, against 4 x 10^5
#: reference paths: MCS sampling noise 0.011-0.015 in x1 on PI's nodes (1e5 paths gave
#: 0.022-0.030, at which PI's L1 sat: BENCHMARKS.md, "The quick set at gearpi's defaults",
#: session 19). Cases C, D and the 4D figures take minutes a run at their defaults: the
#: full set. (Before session 19 it ran every figure on coarse fixed grids, 56 x 41 x 15 at
#: t_p/50, whose L1 to MCS reached 0.05-1.4.)
QUICK = Level("quick", None, None, None, 400_000, None, MARGINAL_TIME, False, (31, 21),
              note="the quick set: cases A and B at gearpi's defaults (the full set's accuracy) "
                   "against 4 x 10^5 reference MCS paths, in minutes; cases C, D and the 4D "
                   "figures take minutes a run: `gearpi paper` (the full set) draws them",
              figures=(2, 3, 4, 5, 8, 9, 12, 16))
#: the full set: every run at gearpi's defaults (the accuracy BENCHMARKS.md measured them at),
#: against 10^6 reference MCS paths. The joint ("stationary") figures are drawn at the
#: marginals' time, 10 t_p, from the same runs: case A's slowest mode relaxes by 1.2 % a period
#: (no fixed time of tens of periods is stationary), and case C's PI cost grows as t^3 (its
#: step as 1/t^2 under the load-phase bound, its x3 nodes as t)
FULL = Level("full", None, None, None, 1_000_000, None, MARGINAL_TIME, False, (61, 41),
             note="gearpi's defaults per case and filter, 10^6 MCS samples")
LEVELS = {"quick": QUICK, "full": FULL}


@dataclass(frozen=True)
class Figure:
    """One figure of the paper: ``number`` (2-19), ``slug`` (file name part), ``kind`` (of
    :data:`KINDS`), the loading ``case`` and the filter ``presets`` it covers."""

    number: int
    slug: str
    kind: str
    caption: str
    case: str = "A"
    presets: tuple[str, ...] = ()
    notes: tuple[str, ...] = field(default=())

    @property
    def stem(self) -> str:
        """The file name without suffix, ``figNN_<slug>``."""
        return f"fig{self.number:02d}_{self.slug}"


def _marginal(n, case):
    return Figure(n, f"marginals_case{case}", "marginals",
                  f"Marginal PDFs of x1, x2, x3 for case {case} after {MARGINAL_TIME} t_p, PI "
                  "vs MCS, filters F1, F2, F3", case, FIRST_ORDER)


def _joint(n, case):
    return Figure(n, f"joint_stationary_case{case}", "joint",
                  f"Stationary (periodic) joint PDF of (x1, x2) for case {case} under F1, F2, "
                  "F3, deterministic attractors overlaid", case, FIRST_ORDER)


def _fourd(n, preset):
    return Figure(n, f"4d_{preset}", "marginals4d",
                  f"Marginal and joint PDFs of the 4D problem (second-order filter {preset}, "
                  f"case A) at {MARGINAL_TIME} t_p, PI vs MCS", "A", (preset,))


#: every result figure of the paper, in order
CATALOGUE: tuple[Figure, ...] = (
    Figure(2, "attractors_basins", "basins",
           "a) attractors in the phase plane; b) basins of attraction with the initial PDF"),
    Figure(3, "psd_first_order", "psd", "PSDs of the first-order filters F1-F3 (equal energy)",
           presets=FIRST_ORDER),
    *(_marginal(n, c) for n, c in zip((4, 5, 6, 7), "ABCD", strict=True)),
    *(_joint(n, c) for n, c in zip((8, 9, 10, 11), "ABCD", strict=True)),
    Figure(12, "psd_second_order_alpha", "psd",
           "PSDs of the second-order filters F_alpha1-3 (beta = 0.5; same width, peaks differ)",
           presets=SECOND_ALPHA),
    *(_fourd(n, p) for n, p in zip((13, 14, 15), SECOND_ALPHA, strict=True)),
    Figure(16, "psd_second_order_beta", "psd",
           "PSDs of the second-order filters F_beta1-3 (alpha = 1.5; same peak, widths differ)",
           presets=SECOND_BETA),
    *(_fourd(n, p) for n, p in zip((17, 18, 19), SECOND_BETA, strict=True)),
)
NUMBERS = tuple(f.number for f in CATALOGUE)


def figure(number: int) -> Figure:
    """The catalogue entry of paper figure ``number``.

    Parameters
    ----------
    number : int
        The paper's figure number (2-19).

    Returns
    -------
    Figure
        The entry.

    Raises
    ------
    ValueError
        No such figure in :data:`CATALOGUE`.
    """
    for f in CATALOGUE:
        if f.number == number:
            return f
    raise ValueError(f"figure {number}: allowed: {', '.join(map(str, NUMBERS))}")


@dataclass(frozen=True)
class Run:
    """One solver run a figure needs: ``method`` on ``cfg``; ``label`` for progress lines."""

    method: str
    cfg: Config
    label: str
    preset: str

    @property
    def dim(self) -> int:
        """The state dimension: 2 plus the filter's states."""
        return 2 + self.cfg.noise_filter().n_states


def base_data(case: str, preset: str, level: Level, save: list[int]) -> dict:
    """The config dict of the paper's model (section 5) for ``case`` and filter ``preset``.

    Parameters
    ----------
    case : str
        The loading case, ``"A"`` ... ``"D"``.
    preset : str
        The filter preset (:data:`gearpi.model.presets.FILTER_PRESETS`).
    level : Level
        The numerical level (:data:`QUICK` or :data:`FULL`).
    save : list of int
        The save times, in mesh periods (the last one ends the run).

    Returns
    -------
    dict
        The raw configuration (``[model]``, ``[noise]``, ``[initial]``, ``[time]``,
        ``[pi]``, ``[mcs]``).
    """
    return {
        "model": {**PAPER_MODEL, "excitation": "force", "case": case},
        "noise": {"preset": preset},
        "initial": {k: list(v) for k, v in PAPER_INITIAL.items()},
        "time": {"end": float(save[-1]), "save": [float(s) for s in save], "unit": "periods"},
        # a level with node counts fixes every numerical setting (case C's own defaults, the
        # adaptive box and the active set are not used: such levels were timed and measured
        # without them); the chain is each case's default either way. A defaults level
        # (Level.defaults) leaves [pi] to gearpi's per-case rules.
        "pi": {} if level.defaults else {"stepping": "fixed", "dt": level.pi_dt,
                                         "adapt_box": False, "active_threshold": 0.0},
        "mcs": {"n_samples": level.mcs_n, "scheme": "reference", "seed": level.mcs_seed,
                **({} if level.mcs_dt is None else {"dt": level.mcs_dt})},
    }


def make_config(case: str, preset: str, level: Level, save: list[int],
                grid: dict | None = None) -> Config:
    """Config of one run: gearpi's default axis ranges with the level's node counts (a
    defaults level: gearpi's default grid), written out as the run's ``[grid]``.

    Parameters
    ----------
    case : str
        The loading case, ``"A"`` ... ``"D"``.
    preset : str
        The filter preset (:data:`gearpi.model.presets.FILTER_PRESETS`).
    level : Level
        The numerical level (:data:`QUICK` or :data:`FULL`).
    save : list of int
        The save times, in mesh periods (the last one ends the run).
    grid : dict, optional
        The ``[grid]`` section to use instead (the PI run's, for the MCS run beside it, so that
        both bin on the same nodes whatever their end times).

    Returns
    -------
    gearpi.config.Config
        The validated configuration.
    """
    data = base_data(case, preset, level, save)
    if grid is None:
        axes = resolve_grid(config_from_dict(data)).axes
        counts = ([a.n for a in axes] if level.defaults else
                  level.n3d if len(axes) == 3 else level.n4d)
        grid = {a.name: {"min": a.min, "max": a.max, "n": n}
                for a, n in zip(axes, counts, strict=True)}
    data["grid"] = grid
    return config_from_dict(data)


def runs_for(fig: Figure, level: Level) -> list[Run]:
    """The PI and MCS runs ``fig`` needs at ``level`` (none for Figs. 2, 3, 12, 16).

    Parameters
    ----------
    fig : Figure
        The figure.
    level : Level
        The numerical level (:data:`QUICK` or :data:`FULL`).

    Returns
    -------
    list of Run
        A PI and an MCS run per preset of the figure.
    """
    if fig.kind in ("basins", "psd"):
        return []
    runs = []
    for preset in fig.presets:
        first = FILTER_PRESETS[preset][0] == "first_order"
        stat = sorted({MARGINAL_TIME, level.stationary_end}) if first else [MARGINAL_TIME]
        pi_cfg = make_config(fig.case, preset, level, stat)
        mcs_cfg = pi_cfg if level.mcs_stationary or stat == [MARGINAL_TIME] else make_config(
            fig.case, preset, level, [MARGINAL_TIME],
            grid=pi_cfg.grid.model_dump(exclude_none=True))
        tag = f"case {fig.case}, {preset}"
        runs += [Run("pi", pi_cfg, f"PI {tag}", preset), Run("mcs", mcs_cfg, f"MCS {tag}", preset)]
    return runs


def with_level(level: Level, **changes) -> Level:
    """A copy of ``level`` with ``changes`` (e.g. a tiny level for tests).

    Parameters
    ----------
    level : Level
        The numerical level (:data:`QUICK` or :data:`FULL`).
    **changes
        Fields of :class:`Level` and their new values.

    Returns
    -------
    Level
        The copy.
    """
    return replace(level, **changes)
