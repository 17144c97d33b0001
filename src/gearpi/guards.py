"""Guards: a run that loses probability, produces NaN/Inf or cannot resolve its kernel or its
flow says so, naming the config key to change and a suggested value - nothing silent.

- :func:`loss_messages`: probability that left the grid, per face (PI: cumulative face losses;
  MCS: the largest fraction outside a face at a save time). Above ``warn`` (default 1e-3) a
  warning naming the key to widen (``grid.x1.max``); above ``hard`` (default 1e-2) a
  :class:`GuardError` unless the loss is allowed (``--allow-loss``).
- :func:`check_finite_step`: NaN/Inf in the PDF stops a PI run with the step and the time.
- :func:`resolution_warnings`: before a PI run, the noise spread of one step against the node
  spacing of the axis the noise enters, and the CFL-like ratio ``|drift| dt / h`` of the flow.
"""

from __future__ import annotations

import math

import numpy as np

from .config import Config
from .defaults import (  # the measured thresholds (the section of each: gearpi.defaults)
    BOX_NODES_PER_NOISE_STD,
    CFL_MAX,
    KERNEL_RATIO_MIN,
    LOSS_HARD,
    LOSS_WARN,
    MAX_DEFAULT_NODES_BOX,
    NODES_PER_NOISE_STD,
    case_c_phase_max,
    case_c_phase_per_step,
    case_c_steps_per_period,
)
from .errors import GuardError
from .errors import LossError as LossError  # importable here as before (a GuardError)
from .grid import Grid, default_xnodes, longest_pi_step, nodes_to_resolve, response_noise_std
from .model.gear import gear_accel_array, white_noise_variance
from .problem import Problem, as_problem, pi_step_at

#: filter axes: the filter output is sampled to +-5 stationary std for the drift bound (the
#: default filter axis span, gearpi.grid.FILTER_HALF_WIDTH_STD)
FS_SPAN_STD = 5.0
#: times per mesh period sampled for the drift and white-noise bounds
N_PHASE = 16

FACE_KEYS = {"lo": "min", "hi": "max"}


def _face_key(face: str, grid: Grid) -> str:
    """``"x1_hi"`` -> ``"grid.x1.max (now 3.5)"``; the 4D filter box (face ``"x3x4"``, one
    loss for the whole (x3, x4) boundary) -> both filter axes; the active set's dropped tiles
    (``"dropped"``, not a face) -> its threshold."""
    if face == "dropped":
        return "lower pi.active_threshold (or none: the dense engine)"
    if "_" not in face:
        return " and ".join(f"grid.{a}.min/max (now {grid[a].min:.4g}/{grid[a].max:.4g})"
                            for a in ("x3", "x4") if a in grid.names)
    axis, side = face.split("_")
    ax = grid[axis]
    bound = FACE_KEYS[side]
    return f"grid.{axis}.{bound} (now {getattr(ax, bound):.4g})"


def face_losses(ds) -> dict[str, float]:
    """Probability lost per face of a result: PI ``loss_<face>`` attributes (cumulative);
    MCS the largest fraction outside each face at any save time (``outside_below/above``).

    Parameters
    ----------
    ds : xarray.Dataset
        A PI or MCS result.

    Returns
    -------
    dict of str to float
        Probability lost per face (``"x1_lo"``, ``"x2_hi"``, ...; PI also ``"x3x4"`` and
        ``"dropped"``), a fraction of the total mass.
    """
    if ds.attrs.get("method") == "mcs" and "outside_below" in ds:
        out = {}
        for side, var in (("lo", "outside_below"), ("hi", "outside_above")):
            for axis in ds[var].coords["axis"].values:
                out[f"{axis}_{side}"] = float(ds[var].sel(axis=axis).max())
        return out
    return {k[5:]: float(v) for k, v in ds.attrs.items() if k.startswith("loss_")}


def loss_messages(losses: dict[str, float], grid: Grid, *, allow: bool = False,
                  warn: float = LOSS_WARN, hard: float = LOSS_HARD) -> list[str]:
    """Warnings (one line each) for faces that lost more than ``warn``; :class:`GuardError`
    for the worst face above ``hard`` unless ``allow``.

    Parameters
    ----------
    losses : dict of str to float
        Probability lost per face (:func:`face_losses`).
    grid : Grid
        The run's grid (the messages name its bounds).
    allow : bool, optional
        Accept a loss above ``hard`` (``--allow-loss``): a warning, not an error.
    warn : float, optional
        The loss above which a face is warned about.
    hard : float, optional
        The loss above which the run stops.

    Returns
    -------
    list of str
        One warning per face above ``warn``, the worst first.

    Raises
    ------
    GuardError
        The worst face lost more than ``hard`` and ``allow`` is false.
    """
    bad = sorted(((v, f) for f, v in losses.items() if v > warn), reverse=True)
    if bad and bad[0][0] > hard and not allow:
        v, f = bad[0]
        raise GuardError(f"loss error: {v:.3g} of the probability {_left(f)} (> {hard:g}); "
                         f"{_fix(f)}{_face_key(f, grid)}, or pass --allow-loss "
                         "to accept a result that misses this mass",
                         {"face": f, "loss": v, "limit": hard})
    return [f"warning: {v:.3g} of the probability {_left(f)} (> {warn:g}); "
            f"{_fix(f)}{_face_key(f, grid)}" for v, f in bad]


def _left(face: str) -> str:
    return ("was dropped with the active set's tiles" if face == "dropped"
            else f"left the grid through face {face}")


def _fix(face: str) -> str:
    return "" if face == "dropped" else "widen "


def check_finite_step(mass: float, defect: float, step: int, t: float, t_p: float) -> None:
    """Stop when a step's mass or mass defect is NaN/Inf: any NaN/Inf node of the PDF
    propagates into the trapezoid sum that gives them, so this costs nothing per step.

    Parameters
    ----------
    mass : float
        The PDF's total probability after the step.
    defect : float
        The step's mass defect.
    step : int
        The step's number.
    t : float
        The time after the step (model time).
    t_p : float
        The mesh period (model time), for the message.

    Raises
    ------
    GuardError
        ``mass`` or ``defect`` is NaN or Inf.
    """
    if not (math.isfinite(mass) and math.isfinite(defect)):
        raise GuardError(f"PDF error: NaN/Inf in the PDF at step {step}, t = {t:.6g} "
                         f"({t / t_p:.4g} t_p); reduce pi.dt or check the model parameters",
                         {"step": step, "t": t})


class StepGuard:
    """Per-step guard of a PI run (``Checkpointer.guard``): ``stats`` carries ``step``, ``t``
    and the engine's ``history`` (lists per step); NaN/Inf stops the run, the cumulative face
    losses are checked against ``hard`` (warnings are given once, from the result)."""

    def __init__(self, grid: Grid, t_p: float, allow: bool = False, hard: float = LOSS_HARD):
        self.grid, self.t_p, self.allow, self.hard = grid, t_p, allow, hard
        self.seen = 0
        self.cum: dict[str, float] = {}

    def __call__(self, stats: dict) -> None:
        h = stats["history"]
        if not h["mass"]:
            return
        check_finite_step(h["mass"][-1], h["defect"][-1], stats["step"], stats["t"], self.t_p)
        for key, values in h.items():  # incremental: each step's losses are added once
            if key.startswith("loss_"):
                self.cum[key[5:]] = self.cum.get(key[5:], 0.0) + float(sum(values[self.seen:]))
        self.seen = len(h["mass"])
        if not self.allow:
            try:
                loss_messages(self.cum, self.grid, hard=self.hard)
            except GuardError as err:
                # the state is still sound: checkpointed first, --resume --allow-loss goes on
                raise GuardError(str(err), err.figures, resumable=True) from None


def check_finite_result(ds) -> None:
    """MCS: samples that became NaN/Inf (diverged) stop the run with the first save time.

    Parameters
    ----------
    ds : xarray.Dataset
        An MCS result (a result without ``nonfinite_fraction`` passes).

    Raises
    ------
    GuardError
        Some samples are NaN/Inf at a save time.
    """
    if "nonfinite_fraction" in ds and float(ds["nonfinite_fraction"].max()) > 0:
        k = int(np.argmax(ds["nonfinite_fraction"].values > 0))
        t = float(ds.time[k])
        fraction = float(ds["nonfinite_fraction"][k])
        raise GuardError(f"sample error: {fraction:.3g} of the "
                         f"samples are NaN/Inf at t = {t:.6g} ({t / ds.attrs['t_p']:.4g} t_p); "
                         "reduce mcs.dt or check the model parameters",
                         {"nonfinite_fraction": fraction, "t": t})


# -- resolution of the kernel and the flow (PI) -----------------------------------------------
def noise_spread(problem: Problem, dt: float) -> tuple[str, float]:
    """(axis the noise enters, std of one step's noise increment along it).

    Parameters
    ----------
    problem : Problem
        The run.
    dt : float
        The step (model time).

    Returns
    -------
    axis : str
        ``"x2"`` for white noise, else the filter output's axis (``"x3"`` or ``"x4"``).
    std : float
        The std of one step's noise increment along ``axis`` (its units: x2 for white
        noise, the filter state's otherwise); white noise: the largest over a mesh period.
    """
    flt = problem.noise
    if flt.n_states == 0:
        gp = problem.gear.params()
        tp = problem.t_p
        v = max(white_noise_variance(t, dt, gp) for t in np.linspace(0, tp, N_PHASE))
        return "x2", math.sqrt(max(v, 0.0))
    _, Q = flt.transition(dt)
    return ("x3", "x4")[flt.out], math.sqrt(max(Q[flt.out, flt.out], 0.0))


def _max_accel(problem: Problem, grid: Grid) -> float:
    """Largest |dx2/dt| over the grid box corners, a mesh period and F_s in +-5 std."""
    flt = problem.noise
    fs_max = FS_SPAN_STD * math.sqrt(flt.variance) if flt.n_states else 0.0
    tp = problem.t_p
    t, x1, x2, fs = np.meshgrid(np.linspace(0, tp, N_PHASE), [grid["x1"].min, grid["x1"].max],
                                [grid["x2"].min, 0.0, grid["x2"].max], [-fs_max, 0.0, fs_max],
                                indexing="ij")
    return float(np.abs(gear_accel_array(t, x1, x2, fs, problem.gear.params())).max())


def _case_c_phase(problem: Problem, dt: float, dt_key: str) -> list[str]:
    """Case C: the phase error of the chain's last step against the bound measured for its
    ``[pi] chain`` (:func:`~gearpi.defaults.case_c_phase_max`)."""
    flt = problem.noise
    if problem.case != "C" or flt.n_states == 0:
        return []
    gp = problem.gear.params()
    t_end = problem.t_end
    phase = case_c_phase_per_step(flt, gp.lam, t_end, dt)
    chain = problem.pi.chain
    phase_max = case_c_phase_max(chain)
    if phase <= phase_max:
        return []
    t_p = problem.t_p
    dt_default = t_p / case_c_steps_per_period(flt, gp.lam, t_p, t_end, phase_max)
    return [f"warning: case C: the load's phase moves by {phase:.2g} rad per step at the end "
            f"(lambda t F_s, pi.chain = {chain!r}; > {phase_max:g}, measured inaccurate); "
            f"suggested {dt_key} = {dt_default / problem.time_scale:.3g} (case C's default "
            "step for that chain)"]


def _case_c_realignment(problem: Problem, grid: Grid) -> list[str]:
    """Case C run to the steady state: the loading phases ``(Omega_h + lambda x3_i) t`` of the
    x3 nodes realign every ``2 pi / (lambda dx3 t_p)`` mesh periods, after which PI's PDF
    cannot settle (README, "Steady state": 31 nodes never met tol = 1e-3 in 150 periods,
    121 nodes, realigning after 156, met it at period 21)."""
    if problem.case != "C" or not problem.stationary or "x3" not in grid.names:
        return []
    gp, t_p = problem.gear.params(), problem.t_p
    max_periods = problem.steady.max_periods
    turns = gp.lam * grid["x3"].h * t_p * max_periods / (2.0 * math.pi)
    if turns <= 1.0:  # realigned at most once by the cap (or no noise: never)
        return []
    period = max_periods / turns
    x3 = grid["x3"]
    n = math.ceil((x3.max - x3.min) * gp.lam * t_p * max_periods / (2 * math.pi)) + 1
    return [f"warning: case C: the x3 nodes' loading phases realign every {period:.3g} mesh "
            f"periods (< time.max_periods = {max_periods}); PI's PDF cannot settle "
            f"after that; suggested grid.x3.n >= {n}, or a smaller time.max_periods"]


def _response_resolution(problem: Problem, grid: Grid) -> list[str]:
    """x1, x2 spacings wider than ``1 / NODES_PER_NOISE_STD`` of the noise-driven std
    (:func:`gearpi.grid.response_noise_std`; the default node counts' rule): measured
    inaccurate (B-F3 at 2.8 spacings per std, case D at 0.3-0.5). With the adaptive box: fewer
    nodes than that rule's default (:func:`gearpi.grid.default_xnodes`; D-F2 on 721 x 481,
    0.62 x 0.65 of its default, missed the target)."""
    if problem.pi.adapt_box:
        return _box_resolution(problem, grid)
    out = []
    stds = response_noise_std(problem.gear, problem.noise, problem.t_end)
    for name, s in zip(("x1", "x2"), stds, strict=True):
        ax = grid[name]
        if s > 0 and ax.h * NODES_PER_NOISE_STD > s:
            n = nodes_to_resolve(ax.max - ax.min, s / NODES_PER_NOISE_STD)
            out.append(f"warning: {name} spacing {ax.h:.3g} is {s / ax.h:.2g} of the noise-driven "
                       f"std {s:.3g} (< {NODES_PER_NOISE_STD:g} spacings, measured inaccurate): "
                       f"narrow features of the PDF are smeared; suggested grid.{name}.n >= {n}")
    return out


def _box_resolution(problem: Problem, grid: Grid) -> list[str]:
    """The adaptive box's part of :func:`_response_resolution`; in 4D also a default whose
    node budget (:data:`MAX_DEFAULT_NODES_BOX`) cut (x1, x2) below the rule: measured
    inaccurate there (case D, F_alpha2 at 10 t_p on 361 x 241 x 21 x 21, 0.54 x 0.59 of the
    rule's 663 x 407: L1 0.168 / 0.188 against 1e6 reference paths, target 0.02; BENCHMARKS.md,
    "Cases C and D in 4D", session 21), where the same cut in 3D was measured accurate
    (D-F1 at 0.59 x 0.59: 0.0087 / 0.0081)."""
    a1, a2 = grid["x1"], grid["x2"]
    n_filter = math.prod(a.n for a in grid.axes[2:])
    box = (a1.min, a1.max, a2.min, a2.max)
    want = default_xnodes(problem.gear, problem.noise, problem.t_end, problem.pi, box, n_filter)
    out = [f"warning: {ax.name} has {ax.n} nodes, fewer than the {n} of the default rule with "
           f"the adaptive box ({BOX_NODES_PER_NOISE_STD:g} spacings per noise-driven std, at "
           f"most {MAX_DEFAULT_NODES_BOX:.3g} nodes; measured inaccurate below): narrow "
           f"features of the PDF are smeared; suggested grid.{ax.name}.n >= {n}"
           for ax, n in zip((a1, a2), want, strict=True) if ax.n < n]
    if len(grid.axes) == 4 and not out:
        free = default_xnodes(problem.gear, problem.noise, problem.t_end, problem.pi, box, 1)
        if a1.n < free[0] or a2.n < free[1]:
            gib = free[0] * free[1] * n_filter * 8 / 2**30
            out.append(f"warning: the 4D default grid's node budget ({MAX_DEFAULT_NODES_BOX:.3g}) "
                       f"cut (x1, x2) to {a1.n} x {a2.n} of the {free[0]} x {free[1]} the "
                       f"noise-driven spread asks for (measured inaccurate: case D, F_alpha2, "
                       f"L1 0.17 / 0.19 at 10 t_p); suggested grid.x1.n >= {free[0]}, "
                       f"grid.x2.n >= {free[1]} ({gib:.1f} GiB a PDF array)")
    return out


def resolution_warnings(problem: Problem | Config) -> list[str]:
    """Warnings (one line each, with a suggested value) for a PI step whose noise kernel is
    narrower than a cell of its axis, or whose flow crosses more than ``CFL_MAX`` cells in one RK4
    step of the pullback (``dt / [pi] substeps``), and for
    (x1, x2) spacings too coarse for the noise-driven spread.

    Parameters
    ----------
    problem : Problem or Config
        The run, on its grid (``problem.grid``); a config is turned into its problem
        (:func:`gearpi.problem.as_problem`).

    Returns
    -------
    list of str
        The warnings; empty where the step and the grid resolve the run.
    """
    problem = as_problem(problem)
    grid = problem.grid
    dt, dt_key = longest_pi_step(problem.pi)
    out = []
    # the step at the end: graded (case C), the shortest
    last = pi_step_at(problem.pi, problem.gear, problem.noise, problem.t_end, dt)
    if problem.pi.graded:
        dt_key = "pi.graded's step at the end"  # within the phase bound by construction
    axis, sigma = noise_spread(problem, last)
    ax = grid[axis]
    if sigma > 0 and sigma / ax.h < KERNEL_RATIO_MIN:
        n = math.ceil((ax.max - ax.min) * KERNEL_RATIO_MIN / sigma) + 1  # spread >= limit
        out.append(f"warning: noise spread per step {sigma:.3g} < node spacing {ax.h:.3g} of "
                   f"{axis} ({dt_key} = {last / problem.time_scale:g}): the step's kernel "
                   f"is sub-grid; suggested grid.{axis}.n >= {n}")
    out += _case_c_phase(problem, last, dt_key)
    dt_key = longest_pi_step(problem.pi)[1]
    out += _response_resolution(problem, grid) + _case_c_realignment(problem, grid)
    speeds = {"x1": max(abs(grid["x2"].min), abs(grid["x2"].max)),
              "x2": _max_accel(problem, grid)}
    m = problem.pi.substeps  # the pullback's RK4 steps per step: the ratio is per RK4 step
    per = "per step" if m == 1 else f"per RK4 sub-step (pi.substeps = {m})"
    for name, v in speeds.items():
        h = grid[name].h
        if v * dt / m / h > CFL_MAX:
            dt_ok = CFL_MAX * h * m / v / problem.time_scale
            out.append(f"warning: flow crosses {v * dt / m / h:.3g} cells of {name} {per} "
                       f"(> {CFL_MAX:g}, the largest ratio verified); suggested "
                       f"{dt_key} <= {dt_ok:.3g}")
    return out
