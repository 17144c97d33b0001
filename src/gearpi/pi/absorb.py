"""PI's absorbing event region (issue 18): the density in the region is removed each step.

The chain's rule (:mod:`gearpi.first_passage`): a path's first passage is the first step end
with x1 in the event region ``E``. On PI's density that is, after every step,

.. math:: m_k = \\int_E p(x, t_k)\\, dx, \\qquad p \\leftarrow p\\, 1_{x \\notin E},

``m_k`` booked as the first-passage probability of step k (``step_first_passage``), kept
apart from the probability lost through the grid's faces (``step_loss_*``) and the clipped
negatives (``step_clipped_mass``). The density is not renormalised after it: its mass is the
survival (up to the face losses).

**Where the cut is made: in the next pullback, at the pulled-back point** (issue 18, part
2). The engine keeps the density *before* the cut, ``p_k`` (smooth across the level), and
applies the indicator in the next step's gear step, at each node's pulled-back point
(:func:`gearpi.pi.pullback.pullback`, ``cut_code``): the pullback of the surviving density
``p_k 1_{x1 not in E}`` is exact at the point, wherever the level falls between the nodes.
``Z`` acts on x2 (white noise) or the filter axes, never on x1, so it commutes with the
indicator and the merged half steps between the cut and the gear step do not matter. The
removed mass ``m_k`` is measured on ``p_k`` by the fraction ``w_i`` of each x1 node's cell
outside ``E`` (the cell ``[x_i - h/2, x_i + h/2]`` clipped to the box, PI's trapezoid
weights): ``m_k = sum_i (1 - w_i) m_i`` (``m_i`` the mass of x1 row i), continuous in the
level, O(h^2) for a density smooth across it. The saved PDFs are the surviving density
``w_i p_k`` (:meth:`Absorber.surviving`).

Before (session 6) the node values were multiplied by ``w_i`` at every step end and the next
spline interpolated that cut field: a node half in ``E`` carried half its value into the next
step, and the survival's error was first order in the x1 spacing (+-0.01 at h1 = 0.05,
depending on where the level fell between the nodes).
"""

from __future__ import annotations

import math

import numpy as np

from ..first_passage import FP_ABOVE, FP_BELOW, FP_CONTACT


def survival_weights(nodes: np.ndarray, code: int, level: float) -> np.ndarray:
    """Fraction ``w_i`` (n1,) of node i's cell outside the event region (1: safe, 0: in the
    region). ``nodes``: the uniform x1 nodes of the box; ``code``: FP_BELOW (``x1 < level``),
    FP_ABOVE (``x1 > level``) or FP_CONTACT (``x1 <= level``, every path armed)."""
    x = np.asarray(nodes, dtype=float)
    h = x[1] - x[0]
    lo = np.maximum(x - 0.5 * h, x[0])
    hi = np.minimum(x + 0.5 * h, x[-1])
    length = hi - lo
    if code in (FP_BELOW, FP_CONTACT):
        safe = np.clip(hi - np.maximum(lo, level), 0.0, None)
    elif code == FP_ABOVE:
        safe = np.clip(np.minimum(hi, level) - lo, 0.0, None)
    else:
        raise ValueError(f"first-passage event code {code}: not an event")
    return np.clip(safe / length, 0.0, 1.0)


class Absorber:
    """The event region of one PI run on its current box (weights rebuilt when the box moves).

    ``wz`` (S,), ``w2`` (n2,): trapezoid weights of the slices and of x2 (the engine's
    :class:`~gearpi.pi.solver.Marginals`)."""

    def __init__(self, code: int, level: float):
        self.code, self.level = code, level
        self._key = None
        self._w = None

    def weights(self, a1) -> np.ndarray:
        key = (a1.min, a1.max, a1.n)
        if key != self._key:
            self._key, self._w = key, survival_weights(a1.nodes, self.code, self.level)
        return self._w

    def __call__(self, p: np.ndarray, a1, w1: np.ndarray, w2: np.ndarray,
                 wz: np.ndarray) -> float:
        """The mass of ``p`` (S, n1, n2) in the event region (probability; ``p`` is not
        changed: the next pullback cuts it), on the x1 axis ``a1`` (weights ``w1`` (n1,),
        ``w2`` (n2,), ``wz`` (S,))."""
        w = self.weights(a1)
        cut = np.flatnonzero(w < 1.0)
        if cut.size == 0:
            return 0.0
        rows = p[:, cut, :]  # (S, n_cut, n2): only the rows the region touches
        row_mass = np.einsum("s,sin,n->i", wz, rows, w2) * w1[cut]
        return float(((1.0 - w[cut]) * row_mass).sum())

    def surviving(self, p: np.ndarray, a1) -> np.ndarray:
        """The surviving density ``w_i p`` (a copy, (S, n1, n2)) on the x1 axis ``a1``."""
        return p * self.weights(a1)[None, :, None]


def pi_setup(engine) -> Absorber | None:
    """The :class:`Absorber` of ``engine`` (a :class:`~gearpi.pi.solver.PIEngine` just
    built; None without ``[first_passage]``): measures the initial density's mass in the
    region (``initial``, the atom ``P(T = 0)``; the first pullback cuts it) and adds
    ``first_passage`` to the step history. contact_loss needs every path armed at t = 0:
    an initial mass at ``x1 <= 1`` above :data:`~gearpi.first_passage.CONTACT_ARMED_TOL`
    is a :class:`ConfigError`."""
    from ..config import ConfigError
    from ..first_passage import CONTACT_ARMED_TOL, FP_NONE, event_code

    code, level = event_code(engine.cfg)
    if code == FP_NONE:
        return None
    ab = Absorber(code, level)
    red = engine.red
    a1 = engine.box[0]
    ab.initial = ab(engine.p, a1, red.w["x1"], red.w["x2"], red.wz)
    if code == FP_CONTACT and ab.initial > CONTACT_ARMED_TOL:
        raise ConfigError(
            f"config error: first_passage.event = 'contact_loss': the initial PDF has "
            f"{ab.initial:.3g} of its mass at x1 <= 1 (not yet in contact); PI supports "
            f"contact_loss only when it is below {CONTACT_ARMED_TOL:g}: use --method mcs, or "
            "an initial PDF above x1 = 1 (initial.mean, initial.std)")
    engine.history["first_passage"] = []
    ab.full0, ab.removed, ab.final = engine.red.mass(engine.p), 0.0, 0.0
    return ab


def finish_step(eng, m_raw: float, loss: float) -> None:
    """The books of a step of ``eng`` (a :class:`~gearpi.pi.solver.PIEngine` with
    ``[first_passage]``) after its masked pullback, its ``Z`` and the clipping: ``m_raw`` the
    field's mass now, ``loss`` the step's face losses.

    The pullback zeroed the nodes whose pulled-back point was in ``E`` and summed what it
    zeroed, ``R`` (``eng.fp.removed``): the previous step end's first-passage probability
    (the atom ``P(T = 0)`` at the first step). The renormalisation is that of the run
    without ``[first_passage]`` applied to the uncut field, ``c = (F_prev - loss) / (m_raw +
    R)`` with ``F_prev`` the previous field's mass (the initial PDF's, 1, at the first step);
    ``p`` and ``R`` are scaled by it. Books: ``first_passage`` gets ``c R``, the previous
    step's ``mass`` becomes the survivors' ``F_prev - c R``, and this step's ``mass`` is the
    field's ``c m_raw`` until the next step (or :func:`final_cut`) takes its own cut out."""
    h, ab = eng.history, eng.fp
    full_prev = h["mass"][-1] if h["t"] else ab.full0
    target = full_prev - loss
    c = target / (m_raw + ab.removed)
    eng.p *= c
    removed = ab.removed * c
    h["first_passage"].append(removed)
    if h["t"]:
        h["mass"][-1] = full_prev - removed
    h["mass"].append(c * m_raw)
    h["defect"].append((m_raw + ab.removed) / target - 1.0)


def final_cut(eng, t: float, dt: float, saved_t: list, saved: list) -> None:
    """After the last step of ``eng`` (ended at ``t``, step ``dt``): the last step end's
    first-passage probability ``eng.fp.final``, from one more masked pullback of the field
    over ``dt`` (into the scratch array; the field is unchanged), scaled as in
    :func:`finish_step` without losses; the last ``mass`` becomes the survivors'. The saves'
    masses (``saved``, in place) become the survivors' at their times."""
    from .pullback import pullback, step_constants
    from .spline import prefilter_slices

    h, ab = eng.history, eng.fp
    Lb, kb, Lf, kf = step_constants(t, dt, eng.fs, eng.gp)
    spec = np.array([eng.box[0].min, eng.box[0].h, eng.box[1].min, eng.box[1].h])
    prefilter_slices(eng.p, eng.coef, eng.f1, eng.f2)
    cm = np.zeros(eng.q.shape[:2])
    pullback(eng.coef, eng.q, spec, spec, t, dt, eng.fs, Lb, kb, Lf, kf, eng.gp,
             math.exp(2.0 * eng.gp.zeta * dt), eng.mode, eng.order, ab.code, ab.level, cm)
    removed = float(eng.red.wz @ cm @ eng.red.w["x1"])
    kept = eng.red.mass(np.maximum(eng.q, 0.0))
    ab.final = removed * h["mass"][-1] / (kept + removed)
    h["mass"][-1] -= ab.final
    times = np.asarray(h["t"])
    for j, ts in enumerate(saved_t):
        if ts == 0.0:
            m = ab.full0 - h["first_passage"][0]
        else:
            m = h["mass"][int(np.argmin(np.abs(times - ts)))]
        saved[j] = (saved[j][0], saved[j][1], m, saved[j][3])


def add_to_result(ab: Absorber, ds, cfg, history: dict):
    """The survival, density and hazard of a PI run into its result ``ds`` (returned):
    the atom ``P(T = 0)`` is the first step's cut, step k's first passages the next
    step's (the last step's: :func:`final_cut`)."""
    from ..first_passage import add_to_result as put
    from ..first_passage import pi_survival

    fp = np.asarray(history["first_passage"], dtype=float)
    ab.initial = float(fp[0])
    absorbed = np.append(fp[1:], ab.final)
    times = np.concatenate([[0.0], np.asarray(history["t"], dtype=float)])
    data_vars, coords = pi_survival(times, ab.initial, absorbed)
    ds = put(ds, cfg, data_vars, coords, ab.initial)
    ds["step_first_passage"] = (("step",), absorbed)
    ds["step_first_passage"].attrs["long_name"] = (
        "probability removed from the event region at the step (first passages), apart "
        "from step_loss (faces) and step_clipped_mass")
    ds.attrs["fp_pdfs"] = "surviving density, not renormalised: its mass is the survival"
    return ds
