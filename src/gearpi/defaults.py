"""The measured defaults of gearpi, one section per case (issue 16): the grid's node-count
and box rules and the guards' thresholds, each with the study it comes from (BENCHMARKS.md,
the section named). The grid (:mod:`gearpi.grid`) and the guards (:mod:`gearpi.guards`) take
them from here, and so do the [pi] defaults of cases C and D (:mod:`gearpi.config`; case C's
chain and step rule, below), the MCS reference scheme's default step (:mod:`gearpi.problem`)
and the tolerances of the exact Gaussian (:mod:`gearpi.exact`).
"""

from __future__ import annotations

import math

__all__ = [
    "DEFAULT_N",
    "NODES_PER_NOISE_STD",
    "MAX_DEFAULT_N",
    "NOISE_MARGIN_STD",
    "INITIAL_HALF_WIDTH_STD",
    "FILTER_HALF_WIDTH_STD",
    "FP_STATIONARY_X1_REFINE",
    "FP_STATIONARY_MAX_N1",
    "FP_STATIONARY_FILTER_HALF_WIDTH_STD",
    "BOX_NODES_PER_NOISE_STD",
    "MAX_DEFAULT_N_BOX",
    "MAX_DEFAULT_NODES_BOX",
    "CASE_C_PHASE_PER_NODE",
    "MAX_DEFAULT_N3",
    "CASE_D_SHIFT_PER_NODE",
    "MIN_N3_CASE_D",
    "CASE_D_X3_ALPHA_DT_MAX",
    "CASE_D_ACTIVE_THRESHOLD",
    "SECOND_ORDER_ACTIVE_THRESHOLD",
    "active_threshold_default",
    "LOSS_WARN",
    "LOSS_HARD",
    "KERNEL_RATIO_MIN",
    "CFL_MAX",
    "CASE_C_PHASE_MAX",
    "CASE_C_STEP_DIVISOR",
    "CASE_C_CHAIN",
    "CASE_C_PHASE_MAX_MATCHED",
    "case_c_phase_max",
    "case_c_phase_per_step",
    "case_c_steps_per_period",
    "CASE_C_GRADED",
    "case_c_graded_step",
    "PHASE_CASE_PI_DEFAULTS",
    "REFERENCE_FOLLOWS_PI_BELOW",
    "REFERENCE_REFINEMENT",
    "REFERENCE_MIN_STEPS",
    "LONG_STEP_PER_PERIOD",
    "LONG_STEP_ALPHA_DT_MAX",
    "LONG_STEP_ALPHA_DT_MAX_MATCHED",
    "FORCING_CHAIN",
    "LONG_STEP_ALPHA_DT_MAX_SECOND",
    "LONG_STEP_ALPHA_DT_MAX_SECOND_B",
    "LONG_STEP_SUBSTEPS_CASE_D",
    "long_step_substeps",
    "long_step",
    "REFERENCE_MAX_STEPS",
    "EXACT_RTOL",
    "EXACT_ATOL",
]


# -- All cases: the grid --------------------------------------------------------------------------
# Measured in BENCHMARKS.md, "PI against MCS" and its "Session 3: the default node-count rule, case
# C at finer steps".
#: default node counts per axis (x1, x2, then filter axes for 1 and 2 filter states)
#: 241 x 161 in (x1, x2): the coarsest measured to meet issue 4's L1 <= 0.015 against MCS at
#: 10 t_p in cases A (F1, F2, F3) and B (121 x 81 misses it for A-F1, A-F3 and B; BENCHMARKS)
#: 21 x 21 on a second-order filter's plane (spacing 0.5 stationary std over +-5 std): at the
#: 4D defaults to 10 t_p against 1e6 reference paths (t_p/400; BENCHMARKS.md, "The 4D filter
#: plane's nodes", session 14), A-F_beta1 (the preset the filter plane limits: 0.067 on 15 x
#: 15 in session 3) is 0.0090 / 0.0059 from it on 21 x 21 and 0.0142 / 0.0103 on 17 x 17,
#: A-F_alpha3 0.0097 / 0.0074 on 21 x 21 (0.0092 / 0.0069 on 25 x 25), in 0.62x the time
DEFAULT_N = {"x1": 241, "x2": 161, "x3_first": 31, "x3_second": 21, "x4": 21}
#: default (x1, x2) node counts grow beyond DEFAULT_N until the spacing is at most
#: 1/NODES_PER_NOISE_STD of :func:`gearpi.grid.response_noise_std`: B-F3 (std 0.069 in x1)
#: missed the target with 2.8 spacings per std (241 nodes over 6: L1 0.019) and met it with
#: 4.1 (361: 0.0116), A-F3 (the same std) passed at 2.8 by the smallest margin (0.0098);
#: BENCHMARKS
NODES_PER_NOISE_STD = 4.0
#: the most nodes that rule gives an axis on a fixed grid (case D's noise would ask for
#: 1900-3100: on the fixed grid its error falls slowly, 0.25 -> 0.16 from 361 to 541 x1 nodes)
MAX_DEFAULT_N = {"x1": 361, "x2": 241}
#: half-width added to the deterministic envelope, in stationary response std of the noise
NOISE_MARGIN_STD = 5.0
#: half-width of the initial-PDF part of the default box, in initial std (eq. 20)
INITIAL_HALF_WIDTH_STD = 5.0
#: half-width of a default filter axis, in stationary standard deviations
FILTER_HALF_WIDTH_STD = 5.0

# -- All cases: a stationary first-passage run ----------------------------------------------------
# Measured in BENCHMARKS.md, "Case A's mean time to the first back-side impact (session 9)".
# A run with [first_passage] and time.end = "stationary" follows the survival for up to
# max_periods (case A: 113-200 periods), and what one step misses adds up. Case A, first
# back-side impact, against 1e6 MCS paths (S(60 t_p) 0.14234 +- 0.00035): the default 241 x 161
# x 31 grid has S(60 t_p) 0.14522 (+2.0 %, growing from +0.1 % at 10 t_p) and E[T] +4 % (MCS
# 2e6 paths to 300 t_p: 80.40 +- 0.26 t_p); the filter axis over +-7 std (43 nodes, the same
# spacing) 0.14478 (its faces leak 1.5e-3 over 200 periods at +-5 std, counted as surviving;
# 4e-9 at +-7); 481 x1 nodes 0.14254.
#: x1 node count of a stationary first-passage run: the default's spacing divided by this
#: (241 -> 481), up to FP_STATIONARY_MAX_N1 (a default already above it is kept)
FP_STATIONARY_X1_REFINE = 2
#: the most x1 nodes that rule gives (case B: 361 -> 721)
FP_STATIONARY_MAX_N1 = 721
#: filter axes' half-width of a stationary first-passage run, in stationary std (node counts
#: scaled to keep the default's spacing: 31 -> 43)
FP_STATIONARY_FILTER_HALF_WIDTH_STD = 7.0

# -- Cases C and D: the adaptive box's grid -------------------------------------------------------
# Measured in BENCHMARKS.md, "Session 5: case D's defaults (adaptive box, a finer grid, x3 by the
# conditional shift)".
#: with the adaptive box (``[pi] adapt_box``) the spacing shrinks with the PDF's support, so
#: fewer domain spacings per noise-driven std suffice: D-F2 (the box then about 0.6 x 0.5 of
#: the domain) missed the target with 1.55 (721 x 481: L1 0.0115 / 0.0179) and met it with
#: 2.3 (1081 x 721: 0.0072 / 0.0101); BENCHMARKS
BOX_NODES_PER_NOISE_STD = 2.5
#: the most nodes the box rule gives an axis
MAX_DEFAULT_N_BOX = {"x1": 2001, "x2": 1201}
#: the most nodes (x1, x2 and filter axes together) the box rule gives a grid: above it both
#: counts are scaled down by the same factor (25e6 nodes: 200 MB a copy of the density, ~8 min
#: for 10 t_p at t_p/100 on 2 cores)
MAX_DEFAULT_NODES_BOX = 25_000_000

# -- Cases C and D: the [pi] defaults ------------------------------------------------------------
# Measured in BENCHMARKS.md, "Session 4: case C's own defaults (step rule, adaptive box); case D"
# and "Session 5: case D's defaults"; the figures: docs/methods.md, "The defaults of cases C and
# D". gearpi.config fills them in where a case C or D run with a filter and a numeric end does
# not give them.
#: ``[pi]`` defaults of the phase-noise cases C and D (besides case C's ``dt``,
#: :func:`case_c_steps_per_period`): the adaptive box, which follows the PDF as case C's
#: response contracts onto the no-impact equilibrium and case D's onto thin filaments; and a
#: box tail of 1e-6, above the clipped spline ringing that filled the 1e-9 tails over C-F3's
#: 20000 steps
PHASE_CASE_PI_DEFAULTS = {"adapt_box": True, "box_tail": 1e-6}

# -- Case C ---------------------------------------------------------------------------------------
# Measured in BENCHMARKS.md, "Session 4: case C's own defaults (step rule, adaptive box); case D".
#: case C: default x3 nodes so that the loading phases (Omega_h + lambda x3) t of neighbouring
#: nodes differ by at most this at the end (rad): C-F1 at t_p/400 missed the target with 1.6
#: (31 nodes, L1 0.028) and met it with 0.8 (61 nodes, 0.0091); BENCHMARKS
CASE_C_PHASE_PER_NODE = 0.8
#: the most x3 nodes the case C and D rules give (a case C run to the steady state would ask
#: for thousands, a case D run at a tiny step hundreds)
MAX_DEFAULT_N3 = 121

#: case C's load ``cos((Omega_h + lambda F_s) t)`` moves its phase by ``lambda t dF_s`` when F_s
#: moves, and the chain freezes F_s over a step, whose change has std ~``sqrt(2 Q_dt)``: above
#: this phase error per step at the end time (:func:`case_c_phase_per_step`) the chain was
#: measured inaccurate. Against the reference MCS at 10 t_p (BENCHMARKS.md): F2 at
#: dt = t_p/100 (2.9 rad) L1 0.058, at t_p/400 (1.5 rad) 0.012, the sampling noise; F3 against
#: a reference at h = t_p/2500: t_p/200 (4.2 rad) 0.131, t_p/400 (3.2) 0.044, t_p/800 (2.3)
#: 0.017, t_p/2000 (1.5) 0.012 (the sampling noise of the two histograms: 0.011).
CASE_C_PHASE_MAX = 1.5


#: case C's default chain (``[pi] chain``, :func:`gearpi.model.sde.chain_factors`): the
#: frozen phase with the harmonic load scaled so that its spectrum below ``1/dt`` is the
#: model's. Measured against the independent oracle at 10 t_p (BENCHMARKS.md, "The chain:
#: sub-steps and case C's load phase"), MCS rkm, L1 x1 / x2 (the pair's sampling noise):
#: F3 at t_p/400 frozen 0.047 / 0.039, matched 0.0118 / 0.0130 (0.0144 / 0.0133); F2 at
#: t_p/100 frozen 0.073 / 0.049, matched 0.0118 / 0.0101 (0.0136 / 0.0120). The brief's
#: conditional-mean "bridge" missed it: F3 at t_p/400 0.030 / 0.028, F2 at t_p/100 0.053 / 0.050
CASE_C_CHAIN = "matched"
#: the phase error per step (:func:`case_c_phase_per_step`) up to which the matched chain was
#: measured accurate: F3 at t_p/400 (3.17 rad) and F2 at t_p/100 (2.87 rad) at the sampling
#: noise (above); F3 at t_p/200 (4.23 rad) 0.0160 / 0.0087 against noise 0.0144 / 0.0133
CASE_C_PHASE_MAX_MATCHED = 3.2


def case_c_phase_max(chain: str) -> float:
    """The phase error per step allowed with ``[pi] chain = chain``: the measured bound of the
    matched chain, the frozen one's (:data:`CASE_C_PHASE_MAX`) for the others.

    Parameters
    ----------
    chain : str
        ``[pi] chain`` (``"matched"``, or another chain of
        :func:`gearpi.model.sde.chain_factors`).

    Returns
    -------
    float
        The largest phase error per step (rad).
    """
    return CASE_C_PHASE_MAX_MATCHED if chain == "matched" else CASE_C_PHASE_MAX


def case_c_phase_per_step(flt, lam: float, t: float, dt: float) -> float:
    """``lambda t sqrt(2 Q_dt)`` (rad): the case C chain's phase error in one step of ``dt``
    (model time) at time ``t``; ``Q_dt`` is the filter output's transition variance
    (:meth:`~gearpi.model.noise.NoiseFilter.transition`), 0 without a filter state.

    Parameters
    ----------
    flt : NoiseFilter
        The noise filter (:class:`gearpi.model.noise.NoiseFilter`).
    lam : float
        The noise intensity ``lambda`` of the phase, eq. (5).
    t : float
        The time (model time).
    dt : float
        The step (model time).

    Returns
    -------
    float
        The phase error per step (rad); 0 without a filter state.
    """
    if flt.n_states == 0:
        return 0.0
    _, Q = flt.transition(dt)
    return lam * t * math.sqrt(2.0 * max(Q[flt.out, flt.out], 0.0))


#: case C's default step is ``t_p / n`` with ``n`` a multiple of this (the general default is
#: ``t_p / 100``)
CASE_C_STEP_DIVISOR = 100


def case_c_steps_per_period(flt, lam: float, t_p: float, t_end: float,
                            phase_max: float = CASE_C_PHASE_MAX) -> int:
    """The smallest multiple ``n`` of :data:`CASE_C_STEP_DIVISOR` whose step ``t_p / n`` keeps
    :func:`case_c_phase_per_step` at ``t_end`` within ``phase_max`` (default: the frozen
    chain's :data:`CASE_C_PHASE_MAX`; :func:`case_c_phase_max` gives a chain's) by bisection:
    the phase grows with the step. ``Q_dt <= g^2 dt`` (``g`` the noise's gain on F_s) gives an
    upper bound to start from.

    Parameters
    ----------
    flt : NoiseFilter
        The noise filter (:class:`gearpi.model.noise.NoiseFilter`).
    lam : float
        The noise intensity ``lambda`` of the phase, eq. (5).
    t_p : float
        The mesh period (model time).
    t_end : float
        The end time (model time) at which the phase error is bounded.
    phase_max : float, optional
        The largest phase error per step (rad).

    Returns
    -------
    int
        Steps per mesh period ``n``, a multiple of :data:`CASE_C_STEP_DIVISOR`.
    """
    def ok(n):
        return case_c_phase_per_step(flt, lam, t_end, t_p / n) <= phase_max

    lo = 1
    if ok(lo * CASE_C_STEP_DIVISOR):
        return CASE_C_STEP_DIVISOR
    g2 = float(flt.diffusion_vector[flt.out]) ** 2
    dt_safe = (phase_max / (lam * t_end)) ** 2 / (2.0 * g2)
    hi = math.ceil(t_p / dt_safe / CASE_C_STEP_DIVISOR)
    while hi - lo > 1:  # ok(hi), not ok(lo)
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if ok(mid * CASE_C_STEP_DIVISOR) else (mid, hi)
    return hi * CASE_C_STEP_DIVISOR


#: case C with a filter and ``[pi] dt`` not given: the fixed step is graded
#: (``[pi] graded``, :func:`case_c_graded_step`): the phase error per step grows like
#: ``lambda t``, so the step :func:`case_c_steps_per_period` needs at the end is shorter than
#: the one each earlier instant needs; graded, each interval between breakpoints gets the step
#: its own end needs (BENCHMARKS.md, "Case C's graded step", session 13)
CASE_C_GRADED = True


def case_c_graded_step(flt, lam: float, t_p: float, t: float, dt_max: float,
                       phase_max: float) -> float:
    """The graded step of case C (``[pi] graded``) for an interval of the schedule that ends
    at ``t``: ``min(dt_max, t_p / n)``, ``n`` of :func:`case_c_steps_per_period` at ``t``
    (the chain's phase error per step, :func:`case_c_phase_per_step`, within ``phase_max``
    at the interval's end, hence over all of it). The steps are whole fractions ``t_p / n``
    with ``n`` a multiple of :data:`CASE_C_STEP_DIVISOR`, so a run meets a few step lengths.

    Parameters
    ----------
    flt : NoiseFilter
        The noise filter (:class:`gearpi.model.noise.NoiseFilter`).
    lam : float
        The noise intensity ``lambda`` of the phase, eq. (5).
    t_p : float
        The mesh period (model time).
    t : float
        The end of the interval (model time).
    dt_max : float
        The longest step (``[pi] dt``, model time).
    phase_max : float
        The largest phase error per step (rad, :func:`case_c_phase_max`).

    Returns
    -------
    float
        The step (model time).
    """
    if t <= 0.0:
        return dt_max
    return min(dt_max, t_p / case_c_steps_per_period(flt, lam, t_p, t, phase_max))


# -- Case D ---------------------------------------------------------------------------------------
# Measured in BENCHMARKS.md, "Session 5: case D's defaults (adaptive box, a finer grid, x3 by the
# conditional shift)".
#: case D with the adaptive box, whose (x1, x2) grid is 4-20x the others': default x3 nodes
#: so that neighbouring slices' responses differ by at most this many conditional std
#: (:func:`gearpi.grid.conditional_shift_per_x3`): D-F1 on 721 x 481 missed the target with
#: 0.68 (11 nodes, L1 0.0227) and met it with 0.23 (31, 0.0105); D-F2: 0.0115 with 0.22 (11),
#: 0.0107 with 0.075 (31) at 2.7x the time; BENCHMARKS
CASE_D_SHIFT_PER_NODE = 0.23
#: the fewest default x3 nodes in case D (the fewest measured: 11, +-5 std at 1 std spacing)
MIN_N3_CASE_D = 11
#: case D's x3 spacing rule reads the filter's transition over the PI step, but over at most
#: this / alpha: over a step with a larger alpha dt (F3 at t_p/50: 0.97) the transition is
#: near the stationary law and no longer says how finely x3 must be resolved. D-F3 at t_p/50
#: (matched chain, two sub-steps): 13 nodes from its step, 0.0117 / 0.0171 (x1 / x2) against
#: the reference (session 12); 15, the rule at 0.5 / alpha (its t_p/100 count), 0.0117 /
#: 0.0144 (noise 0.0095 / 0.0077; BENCHMARKS.md, "Case D-F3 at t_p/50", session 20). F1 and
#: F2 (alpha dt <= 0.2 at their steps) do not reach it
CASE_D_X3_ALPHA_DT_MAX = 0.5
#: case D with a first-order filter and a numeric end: the active set's default threshold
#: (``[pi] active_threshold``, :mod:`gearpi.pi.active`). BENCHMARKS.md, "Case D's active set
#: at 10 t_p (session 10)": D-F2 at its defaults to 10 t_p, 1.64x faster than the dense
#: engine (297 -> 181 s; 0.32 of the nodes active on average, 0.22 at the end), 7.3e-7 of the
#: mass dropped, marginals within L1 1.8e-6 of the dense run's; 2.01x (332 -> 165 s) with
#: the prefilter on tile runs ("The active set's prefilter on tile runs", session 11)
CASE_D_ACTIVE_THRESHOLD = 1e-8
#: a second-order filter (the 4D system) in case A or B with a numeric end: the active set's
#: default threshold. BENCHMARKS.md, "The 4D active set (session 13)": case A at its defaults
#: to 10 t_p, F_alpha3 373 -> 295 s (1.26x; 0.52 of the nodes active on average), F_beta1 257
#: -> 220 s (1.17x), 1.5-1.7e-7 of the mass dropped, marginals within L1 5e-8 of the dense
#: engine's; B-F_alpha2 in the same section
SECOND_ORDER_ACTIVE_THRESHOLD = 1e-8


def active_threshold_default(case: str, flt) -> float | None:
    """The default ``[pi] active_threshold`` of a run with a numeric end in ``case`` with
    noise ``flt``: :data:`CASE_D_ACTIVE_THRESHOLD` for a first-order filter in case D,
    :data:`SECOND_ORDER_ACTIVE_THRESHOLD` for a second-order one in case A or B, else None (the
    dense engine: case C's density fills its adaptive box, so the tiles skip nothing there,
    0.93x; cases A and B in 3D were slower on the active set, 0.67x).

    Parameters
    ----------
    case : str
        The loading case, ``"A"`` ... ``"D"``.
    flt : gearpi.model.NoiseFilter
        The noise filter.

    Returns
    -------
    float or None
        The threshold, or None.
    """
    if case == "D" and flt.n_states == 1:
        return CASE_D_ACTIVE_THRESHOLD
    if case in ("A", "B") and flt.n_states == 2:
        return SECOND_ORDER_ACTIVE_THRESHOLD
    return None

# -- Cases A and B: the chain and the fixed step ---------------------------------------------------
# Measured in BENCHMARKS.md, "PI's step (issue 17, session 10)" and "The matched chain of cases A
# and B (session 12)". With the frozen chain (session 10), PI at t_p/50 against PI at
# t_p/100 on the same default grid at 10 t_p (no sampling noise; L1 of x1 / x2): A-F1 0.0004 /
# 0.0003, A-F2 0.0012 / 0.0006, B-F1 0.0005 / 0.0003, B-F2 0.0010 / 0.0009 (8 % of the 0.015
# target at most), at half the time; F3 (alpha dt = 0.97 at t_p/50) moved by 0.026 / 0.020 (the
# frozen chain's own error, which the matched chain removes: FORCING_CHAIN), and
# case D's thin filaments move with the step (D-F2: 0.011 / 0.023, x2 0.023 against the reference
# MCS, over the target), so case D keeps t_p/100. The chain's own error on the linear model (its
# exact moments, gearpi.exact.chain_moments) agrees: at t_p/50 F1 3e-4, F2 1.7e-3, F3 0.037.
# Against the linear model's own target (0.002) F2's 1.7e-3 leaves nothing for the
# interpolation, so the linear model (backlash off) keeps t_p/100; so do case C (its own step
# rule), the second-order filters outside cases A and B (theirs: LONG_STEP_ALPHA_DT_MAX_SECOND and
# LONG_STEP_ALPHA_DT_MAX_SECOND_B),
# adaptive and event stepping, stationary and first-passage runs (measured at t_p/100: "First
# passage", "Case A's mean time").
#: cases A, B and D with a first-order filter (fixed or adaptive stepping; event stepping has
#: the frozen chain only): the default ``[pi] chain``, whose held forcing has the model's
#: spectrum at low frequency (:func:`gearpi.model.sde.forcing_match_factor`; case D's phase
#: load: :func:`gearpi.model.sde.phase_match_factors`). On the linear model (the chain's
#: exact moments against the SDE's, L1 of x1 / x2 at 10 t_p) F3 at t_p/100: frozen 9.2e-3 /
#: 9.5e-3, matched 6.5e-6 / 2.6e-4; at t_p/50 3.5e-2 / 3.7e-2 against 1.2e-4 / 9.4e-4; F2 at
#: t_p/50 1.5e-3 / 1.7e-3 against 4.5e-5 / 2.5e-4. PI on the gear at 10 t_p against the
#: reference MCS (1e6 paths; its noise 0.0082 / 0.0054 in A, 0.0069 / 0.0048 in B, 0.0094 /
#: 0.0077 in D): A-F3 at t_p/100 frozen 0.0103 / 0.0077, matched at t_p/50 0.0078 / 0.0061;
#: B-F3 0.0101 / 0.0072 against 0.0079 / 0.0057; D-F3 at t_p/100 0.0126 / 0.0152 frozen,
#: 0.0110 / 0.0138 matched (BENCHMARKS.md, "The matched chain of cases A and B, and case D
#: at t_p/50", session 12). Stationary and first-passage runs take it too (one chain for a
#: problem, whatever is asked of it), though their defaults were measured with the frozen one.
FORCING_CHAIN = "matched"

#: steps per mesh period of the default fixed step where :func:`long_step` applies (else the
#: ``[pi] dt`` default, t_p/100)
LONG_STEP_PER_PERIOD = 50
#: the rule applies to a first-order filter whose ``alpha dt`` at that step is at most this
#: (the paper's gear: F1 0.039, F2 0.193; F3 0.97)
LONG_STEP_ALPHA_DT_MAX = 0.2
#: ... or with the matched chain (:data:`FORCING_CHAIN`) at most this: F3 (alpha dt 0.97) at
#: t_p/50 with the matched chain is closer to the reference MCS than at t_p/100 with the
#: frozen one (A-F3 0.0078 against 0.0103 in x1, B-F3 0.0079 against 0.0101: above)
LONG_STEP_ALPHA_DT_MAX_MATCHED = 1.0
#: ... and to a second-order filter in case A (the paper's 4D figures) whose ``alpha dt``
#: (alpha: the centre frequency) at that step is at most this: F_alpha3 (alpha dt 0.435, the
#: highest peak) moved by 0.0032 / 0.0028 on its default 4D grid, F_beta1 (the narrowest band,
#: 0.290) by 0.0038 / 0.0025 (targets 0.02; at t_p/100 0.0152 / 0.0128 and 0.0075 / 0.0056), in
#: 0.70x and 0.57x the time; the chain's linear error at t_p/50 is
#: 1e-4 .. 1.5e-3 for all six presets
LONG_STEP_ALPHA_DT_MAX_SECOND = 0.44
#: ... and to a second-order filter in case B whose ``alpha dt`` at that step is at most this:
#: B-F_alpha2 (alpha dt 0.193) on its default 4D grid 241 x 161 x 25 x 25 moved by 0.0091 /
#: 0.0074 (x1 / x2) from t_p/100, in 0.57x the time (390 -> 221 s); with its L1 to the
#: reference MCS at t_p/100 (0.0084 / 0.0049, session 3) that is at most 0.0175 / 0.0123
#: against the 4D target of 0.02 (BENCHMARKS.md, "Case B in 4D at t_p/50", session 11). Only
#: F_alpha2 was run in case B; the bound admits F_alpha1 too (alpha dt 0.048, the chain's
#: linear error at t_p/50 1e-4), not F_alpha3 or the F_beta presets (0.29-0.435, unmeasured
#: in case B, where the step moves PI about 3x more than in case A)
LONG_STEP_ALPHA_DT_MAX_SECOND_B = 0.2
#: case D with a first-order filter whose alpha dt at t_p/50 is at most LONG_STEP_ALPHA_DT_MAX
#: (F1, F2) runs t_p/50 with this many RK4 sub-steps per pullback (``[pi] substeps``): with one,
#: its thin filaments moved with the step (D-F2 0.0108 / 0.0232 from t_p/100, session 10),
#: the backward RK4 step's error, not the chain's (F2's chain at t_p/50: 1.7e-3). With two and
#: the matched chain, at the defaults (the x3 rule at t_p/50: D-F1 937 x 683 x 39, D-F2 1169 x
#: 737 x 19), 10 t_p, PI against PI at t_p/100: D-F1 0.0007 / 0.0010, D-F2 0.0002 / 0.0004;
#: D-F1 against the reference MCS (1e6 paths) 0.0099 / 0.0059, noise 0.0081 / 0.0069; in
#: 0.67x and 0.56x the time (191.7 -> 127.5 s, 139.5 -> 77.6 s on the active set). BENCHMARKS.md,
#: "The matched chain of cases A and B, and case D at t_p/50", session 12. F3 (alpha dt 0.97)
#: takes it with the matched chain (frozen: 0.0201 / 0.0228 from the reference, session 12)
#: and its t_p/100 grid's 15 x3 nodes (:data:`CASE_D_X3_ALPHA_DT_MAX`; with 13, 0.0171 in x2):
#: 0.0117 / 0.0144 against the 1e6-path reference (noise 0.0095 / 0.0077), 0.0003 / 0.0006
#: from PI at t_p/100, in 0.6x the time ("Case D-F3 at t_p/50", session 20)
LONG_STEP_SUBSTEPS_CASE_D = 2


def long_step_substeps(case: str) -> int:
    """The RK4 sub-steps (``[pi] substeps``) that go with :func:`long_step`'s step in
    ``case``: :data:`LONG_STEP_SUBSTEPS_CASE_D` in case D, else 1.

    Parameters
    ----------
    case : str
        The loading case, ``"A"`` ... ``"D"``.

    Returns
    -------
    int
        The sub-steps.
    """
    return LONG_STEP_SUBSTEPS_CASE_D if case == "D" else 1


def long_step(case: str, backlash: bool, flt, t_p: float,
              chain: str = "frozen") -> float | None:
    """The default fixed PI step of a run with the gear's backlash: ``t_p /
    LONG_STEP_PER_PERIOD`` where, at that step,

    - case A, B or D with a first-order filter has ``alpha dt`` at most
      :data:`LONG_STEP_ALPHA_DT_MAX` (:data:`LONG_STEP_ALPHA_DT_MAX_MATCHED` with the matched
      chain; case D with :func:`long_step_substeps` sub-steps);
    - case A with a second-order filter has it at most :data:`LONG_STEP_ALPHA_DT_MAX_SECOND`,
      case B at most :data:`LONG_STEP_ALPHA_DT_MAX_SECOND_B`;

    None where the rule does not apply (the ``[pi] dt`` default then holds; the caller checks
    the other conditions: fixed stepping, no ``[first_passage]``, a numeric end).

    Parameters
    ----------
    case : str
        The loading case, ``"A"`` ... ``"D"``.
    backlash : bool
        Whether the gear has backlash (the linear model keeps t_p/100).
    flt : gearpi.model.NoiseFilter
        The noise filter.
    t_p : float
        The mesh period (model time).
    chain : str, optional
        ``[pi] chain`` (:data:`gearpi.model.sde.CHAINS`).

    Returns
    -------
    float or None
        The step (model time), or None.
    """
    dt = t_p / LONG_STEP_PER_PERIOD
    if not backlash:
        return None
    if flt.kind == "first_order" and case in ("A", "B", "D"):  # F3: the matched chain only
        bound = LONG_STEP_ALPHA_DT_MAX_MATCHED if chain == "matched" else LONG_STEP_ALPHA_DT_MAX
        return dt if flt.alpha * dt <= bound else None
    if flt.kind == "second_order" and case in ("A", "B"):
        bound = LONG_STEP_ALPHA_DT_MAX_SECOND if case == "A" else LONG_STEP_ALPHA_DT_MAX_SECOND_B
        return dt if flt.alpha * dt <= bound else None
    return None


# -- MCS: the reference scheme's default step ------------------------------------------------------
# Measured in BENCHMARKS.md, "The reference scheme's step, by coupling (session 16)", "Session 3:
# the default node-count rule, case C at finer steps" (the reference scheme's convergence in h,
# C-F3) and "Case C against an independent oracle".
#: reference scheme default (gearpi.problem.reference_step): t_p / REFERENCE_MIN_STEPS[case],
#: or where PI's step is shorter than t_p / REFERENCE_FOLLOWS_PI_BELOW (PI's general default
#: step: a shorter one follows a faster scale, case C's load phase or the user's choice),
#: halvings of it within PI's step / REFERENCE_REFINEMENT
REFERENCE_FOLLOWS_PI_BELOW = 100
#: ... PI's step over this
REFERENCE_REFINEMENT = 10
#: the reference's sub-step per case (t_p / this) beside PI steps of t_p / 100 and longer (PI's
#: default t_p/50, LONG_STEP_PER_PERIOD, and t_p/100). Measured by coupling (gearpi.mcs.step_bias: a
#: coarse ensemble driven by a fine one's noise, from t_p/1000, the paper's gear pair, x1 / x2
#: marginals on the default grid at 1, 5 and 10 t_p): in cases A and B (1e5 paths) t_p/500 is within
#: L1 0.0021 / 0.0011 of t_p/1000 (A-F2, A-F3, B-F3, A-F_alpha2), each distance at the coupled
#: pair's no-error level (0.0019 / 0.0009), a quarter of a 1e6-path reference's own sampling noise
#: (0.007-0.009 in x1). In case D the paths part sooner, so it took 3e5 paths: D-F1, D-F2, D-F3 at
#: t_p/500 are at their levels at every time, bounded by 0.0024, 0.0025, 0.0039 in x1 at 10 t_p
#: (0.0032, 0.0038, 0.0056 at 5 t_p), below half a 1e6-path reference's noise (0.009). Case C, since
#: its reference draws F_s at the stage times (session 18; from t_p/2000, 1e5 paths): C-F1 and C-F2
#: at t_p/500 are at their levels in x1 at 1, 5 and 10 t_p (C-F2 0.0037 / 0.0119 / 0.0092 against
#: 0.0037 / 0.0120 / 0.0093), x2 at most 0.0012 above (C-F2 at 10 t_p: 0.0083 against 0.0071); with
#: the integral's midpoint (before) C-F2 at t_p/500 was 0.0112 against 0.0079, the load phase's
#: error showing. Session 19: D-F3 (PI at t_p/100, its reference t_p/1000 until then) with F_s at
#: the stage times, 3e5 paths from t_p/1000: t_p/500 at its level at 1, 5, 10 t_p (x1 0.0147 /
#: 0.0141, 0.0184 / 0.0183, 0.0080 / 0.0102; x2 within 0.0001); so PI's t_p/100 no longer refines
#: the reference (REFERENCE_FOLLOWS_PI_BELOW): C-F1, C-F2, D-F3 at t_p/500
REFERENCE_MIN_STEPS = {"A": 500, "B": 500, "C": 500, "D": 500}
#: ... and no finer than t_p / REFERENCE_MAX_STEPS (case C's frozen-chain PI steps would
#: otherwise make it t_p/20000). In case C, where PI's steps are graded, the reference's are
#: too (gearpi.problem.reference_step_at, interval by interval), so the hardest case, C-F3
#: at 10 t_p, takes t_p/500 to 5.5 t_p (PI at t_p/100), t_p/2000 to 7.5, t_p/4000 to the end
#: (16750 sub-steps instead of 40000). Measured by coupling to the uniform t_p/4000 (1e5
#: paths, F_s drawn at the stage times; BENCHMARKS.md, "Case C's reference: the filter at the
#: stage times", sessions 18 and 19): L1 0.0069 / 0.0168 / 0.0102 in x1 at 1 / 5 / 10 t_p
#: against its no-error levels 0.0064 / 0.0177 / 0.0099 (x2 at 10 t_p 0.0089 / 0.0085);
#: session 18's t_p/1000 to 5.5 t_p was 0.0097 / 0.0088 at 10 t_p, the uniform t_p/2000
#: 0.0103 / 0.0089, t_p/1000 0.0140 / 0.0105, and t_p/500 / 1000 / 2000 graded (PI's step /
#: 5, session 19) 0.0132 / 0.0106: not taken
REFERENCE_MAX_STEPS = 4000

# -- The exact Gaussian of the linear model (gearpi.exact) -----------------------------------------
# Compared with in BENCHMARKS.md, "Accuracy: linear model against the exact Gaussian".
#: relative and absolute tolerances of its moment-ODE integration (DOP853): far below the
#: smallest error a method reaches against it there (L1 5.4e-5, x1 at 1 t_p)
EXACT_RTOL, EXACT_ATOL = 1e-11, 1e-13

# -- Guards: probability loss, kernel and flow resolution -----------------------------------------
# Measured in BENCHMARKS.md, "Accuracy: linear model against the exact Gaussian", "4D (second-order
# filter) and 2D (white noise)" and "Robustness (issue 8)".
#: cumulative probability lost through the faces above which a run warns (issue 8's default):
#: 1e-3 is below the L1 error PI reaches against the exact solution at 10 t_p on the default
#: grid (BENCHMARKS, 6e-4 .. 9e-4 per marginal), i.e. the point where the loss starts to matter
LOSS_WARN = 1e-3
#: ... and above which it stops (unless allowed): every PDF of the result then misses >= 1 % of
#: its mass, an L1 error of at least 1e-2 on its own - ten times the accuracy PI reaches on the
#: default grid, so the numbers are wrong beyond what the method is trusted for
LOSS_HARD = 1e-2
#: noise spread of one step / node spacing below which the step's kernel is sub-grid: the
#: spread per step no longer spans a cell, so what the grid represents of each step's diffusion
#: is the spline projection, whose error accumulates over the steps (h^p / dt;
#: measured: 2D white noise on 121 x 81, ratio 0.3, L1 5.6e-3 at 10 t_p, 6x the 3D error with
#: ratio 1.3 on the same (x1, x2) grid, BENCHMARKS "Path integration"). The limit lies between
#: the ratios measured accurate and those measured not (BENCHMARKS, "The 4D filter plane's
#: nodes", session 14): accurate at 0.59 (A-F1 on 31 x3 nodes at t_p/100: L1 0.0083 against
#: the reference, its noise 0.0086) and 0.60 (A-F_beta1 on a 21 x 21 filter plane: within
#: 0.0010 of 25 x 25, 0.0090 from the reference); not at 0.48 (A-F_beta1 on 17 x 17: moved
#: 0.0094), 0.42 (F2 on 11 x3 nodes: its x3 marginal 0.011 off) and 0.3 (above). With the
#: limit at 1 the paper's defaults warned for F1, the second-order presets and 4D case C.
KERNEL_RATIO_MIN = 0.55
#: largest CFL-like ratio |drift| dt / h verified accurate: the dt = 0.02 t_p row of
#: BENCHMARKS' PI accuracy table has 10.5 (x1) and 9.1 (x2) with L1 <= 1.9e-3 against the exact
#: solution, B-F3 on 361 x 241 (x1 in [-2.5, 3.5], x2 in [-2, 2], dt = t_p/100) has 11.6
#: (x1) and 18.8 (x2) with L1 0.0116 against MCS, and D-F3 on its default 1663 x 1001 x 15
#: (adaptive box, dt = t_p/100) 50.4 (x1) and 72.24 (x2) with L1 0.0108 / 0.0146 (the target
#: 0.015 met); beyond that the pullback's backward RK4 step and the first-order face-loss
#: estimate are outside what has been measured. The ratio is per RK4 step of the pullback
#: (``dt / [pi] substeps``): D-F1 and D-F2 at their t_p/50 defaults with two sub-steps cross
#: 98.5 and 105 cells of x2 per step, 49 and 53 per sub-step, and stay within 0.0010 of PI at
#: t_p/100 (BENCHMARKS.md, "The matched chain of cases A and B, and case D at t_p/50")
CFL_MAX = 72.24
