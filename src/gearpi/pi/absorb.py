"""PI's absorbing event region (issue 18): the density in the region is removed each step.

The chain's rule (:mod:`gearpi.first_passage`): a path's first passage is the first step end
with x1 in the event region ``E``. On PI's density that is, after every step,

.. math:: m_k = \\int_E p(x, t_k)\\, dx, \\qquad p \\leftarrow p\\, 1_{x \\notin E},

``m_k`` booked as the first-passage probability of step k (``step_first_passage``), kept
apart from the probability lost through the grid's faces (``step_loss_*``) and the clipped
negatives (``step_clipped_mass``). The density is not renormalised after it: its mass is the
survival (up to the face losses).

**The cut in the step, with a ghost extension** (issue 18, session 8). The paths that reach
``E`` in a step are those whose departure point lies within ``|d|`` of the level (``d = x1 -
R^{-1}(x)_1``, about ``x2 dt``): a layer of about one cell or less at the default grids.
Cutting the node values at the step end (``p <- p w``, sessions 6-7) left the stored density
with a jump at the level, and the next step's spline evaluated the layer's mass right next
to that jump: a first-order error in the x1 spacing that did not converge steadily (case A's
survival at 10 t_p 0.75 % below MCS's band). Now:

- the stored field ``g`` is the survivors' density on the safe side and, on the
  :data:`GHOST_ROWS` x1 rows next to the level inside ``E``, a *ghost*: the smooth
  continuation that the pullback carries there from the safe side (kept where the flow
  points into ``E``, 0 where it points out, where the survivors' side is empty). The
  survivors are ``g 1_{x1 not in E}``, measured by the cell fractions ``w_i`` of
  :func:`survival_weights`; the spline sees no jump at the level;
- after each gear step's pullback (:meth:`Absorber.after_pullback`), every node ``x`` of the
  rows next to the level knows its departure ``y1`` (:func:`gearpi.pi.pullback.departure_x1`,
  the pullback's own points) and the indicator of the previous step end is applied there,
  on the node's cell ``C`` taken as moving rigidly by ``d``: the node's value ``v`` carries
  ``v |C ∩ {x1 - d not in E} ∩ {x1 not in E}|`` of survivors and ``v |C ∩ {x1 - d not in E}
  ∩ E|`` of first passages of this step, both exact sub-cell measures, continuous in the
  level and in ``d``; the stored value is ``v`` times the survivors' fraction of the cell's
  safe part (the gap the survivors leave where the flow points out of ``E``);
- ``Z`` acts on x2 (white noise) or the filter axes, never on x1: it does not move mass
  across the level, so the fractions taken right after the pullback hold at the step end.

Mass: survivors plus first passages of the step equal the previous survivors carried by the
step (exactly, for the rigid cells), and the engine renormalises that sum as every step's. The
ghost values are not probability: every reader of the density (saved PDFs, marginals, the
adaptive box, the face losses) reads the survivors ``g w`` (:meth:`Absorber.surviving`).
"""

from __future__ import annotations

import math

import numpy as np

from ..first_passage import FP_ABOVE, FP_BELOW, FP_CONTACT


def _cells(nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The cells ``[x_i - h/2, x_i + h/2]`` of uniform nodes, clipped to the box (PI's
    trapezoid cells): ``(lo, hi)``, (n,) each."""
    x = np.asarray(nodes, dtype=float)
    h = x[1] - x[0]
    return np.maximum(x - 0.5 * h, x[0]), np.minimum(x + 0.5 * h, x[-1])


def survival_weights(nodes: np.ndarray, code: int, level: float) -> np.ndarray:
    """Fraction ``w_i`` of node i's cell outside the event region (1: safe, 0: in the region).

    Node i's cell is ``[x_i - h/2, x_i + h/2]`` clipped to the box (module docstring).

    Parameters
    ----------
    nodes : array_like
        (n1,): the uniform x1 nodes of the box (half-backlash units), n1 >= 2.
    code : int
        FP_BELOW (``x1 < level``), FP_ABOVE (``x1 > level``) or FP_CONTACT (``x1 <= level``,
        every path armed) of :mod:`gearpi.first_passage`.
    level : float
        The event level (x1, half-backlash units).

    Returns
    -------
    numpy.ndarray
        (n1,) in [0, 1].

    Raises
    ------
    ValueError
        ``code`` is not an event (FP_NONE).
    """
    lo, hi = _cells(nodes)
    length = hi - lo
    if code in (FP_BELOW, FP_CONTACT):
        safe = np.clip(hi - np.maximum(lo, level), 0.0, None)
    elif code == FP_ABOVE:
        safe = np.clip(np.minimum(hi, level) - lo, 0.0, None)
    else:
        raise ValueError(f"first-passage event code {code}: not an event")
    return np.clip(safe / length, 0.0, 1.0)


#: x1 rows inside the event region, next to the level, that keep the ghost extension: the
#: quintic spline's stencil (3 rows) plus the prefilter's reach, whose influence decays by the
#: spline's pole (0.43 a row for quintic): a jump 12 rows away moves the values at the level
#: by 0.43^12 = 4e-5 of itself
GHOST_ROWS = 12
#: safe-side rows kept beyond the farthest departure shift ``max d`` (in rows)
REACH_MARGIN = 2


def beyond_region(side: float, lo: int, hi: int) -> slice:
    """The x1 rows outside the band ``lo .. hi - 1`` on the region's side (all fully in it).

    Parameters
    ----------
    side : float
        +1: the region lies below the level, -1: above it.
    lo, hi : int
        The band (:meth:`Absorber.band`).

    Returns
    -------
    slice
        The rows.
    """
    return slice(0, lo) if side > 0 else slice(hi, None)


def _cubic_antiderivatives(tau: np.ndarray) -> tuple:
    """The integrals over ``[0, tau]`` of the cubic Lagrange basis on the nodes ``t = -1, 0,
    1, 2`` (``t`` in cells from the second node): their sum at ``tau = 1`` is
    ``(-1, 13, 13, -1) / 24``."""
    t2, t3, t4 = tau * tau, tau**3, tau**4
    return (-(t4 / 4.0 - t3 + t2) / 6.0, (t4 / 4.0 - 2.0 * t3 / 3.0 - t2 / 2.0 + 2.0 * tau) / 2.0,
            -(t4 / 4.0 - t3 / 3.0 - t2) / 2.0, (t4 / 4.0 - t2 / 2.0) / 6.0)


def cubic_integral(v: np.ndarray, h: float, alpha, beta) -> np.ndarray:
    """Row by row, the integral over ``[alpha, beta]`` of the piecewise-cubic interpolant of
    the node values ``v`` (each cell's cubic through its four nearest nodes, clamped at the
    ends): fourth order in ``h`` for a smooth row, exact for cubics.

    Parameters
    ----------
    v : numpy.ndarray
        (R, n), n >= 4: the rows' values on the nodes ``0, h, ..., (n - 1) h``.
    h : float
        The spacing.
    alpha, beta : float or numpy.ndarray
        (R,) or scalars: the limits, from the first node (clipped to the nodes' span); 0
        where ``beta <= alpha``.

    Returns
    -------
    numpy.ndarray
        (R,).
    """
    R, n = v.shape
    alpha = np.broadcast_to(np.asarray(alpha, dtype=float), (R,))
    beta = np.broadcast_to(np.asarray(beta, dtype=float), (R,))
    out = np.zeros(R)
    lo_c = int(max(math.floor(float(np.min(alpha)) / h), 0))
    hi_c = int(min(math.ceil(float(np.max(beta)) / h), n - 1))
    for c in range(lo_c, hi_c):
        a_ = np.clip(alpha, c * h, (c + 1) * h)
        b_ = np.clip(beta, c * h, (c + 1) * h)
        on = b_ > a_
        if not on.any():
            continue
        st = min(max(c - 1, 0), n - 4)  # the stencil's first node
        base = (st + 1) * h
        la = _cubic_antiderivatives((a_ - base) / h)
        lb = _cubic_antiderivatives((b_ - base) / h)
        part = sum(v[:, st + k] * (lb[k] - la[k]) for k in range(4))
        out += np.where(on, h * part, 0.0)
    return out


class Absorber:
    """The event region of one PI run on its current box (weights rebuilt when the box moves).

    :meth:`after_pullback` applies the previous step end's indicator at each node's
    departure point and books the step's first passages; :meth:`surviving` is the survivors'
    density for every reader; ``wz`` (S,), ``w2`` (n2,): trapezoid weights of the slices and
    of x2 (the engine's :class:`~gearpi.pi.solver.Marginals`).

    Parameters
    ----------
    code : int
        The event code (:func:`survival_weights`).
    level : float
        The event level (x1, half-backlash units).
    """

    def __init__(self, code: int, level: float):
        self.code, self.level = code, level
        #: +1: the region lies below the level (x1 < a, x1 <= a), -1: above it (x1 > a)
        self.side = -1.0 if code == FP_ABOVE else 1.0
        self._key = None
        self._w = None
        #: the first passages of the step being taken (:meth:`after_pullback`), booked by
        #: :meth:`take`
        self.pending = 0.0

    def weights(self, a1) -> np.ndarray:
        """:func:`survival_weights` of the x1 axis ``a1`` (cached while the axis stays).

        Parameters
        ----------
        a1 : gearpi.grid.Axis
            The x1 axis the density lives on now (the engine's box).

        Returns
        -------
        numpy.ndarray
            (n1,) in [0, 1].
        """
        key = (a1.min, a1.max, a1.n)
        if key != self._key:
            self._key, self._w = key, survival_weights(a1.nodes, self.code, self.level)
        return self._w

    def surviving(self, p: np.ndarray, a1) -> np.ndarray:
        """The survivors' density ``g w`` (a copy of ``p`` scaled row by row).

        Parameters
        ----------
        p : numpy.ndarray
            (S, n1, n2): the stored field (survivors and ghosts).
        a1 : gearpi.grid.Axis
            Its x1 axis.

        Returns
        -------
        numpy.ndarray
            (S, n1, n2).
        """
        return p * self.weights(a1)[None, :, None]

    def ghost_mass(self, p: np.ndarray, a1, w1: np.ndarray, w2: np.ndarray,
                   wz: np.ndarray) -> float:
        """The trapezoid mass of ``p`` that is not survivors: ``sum (1 - w_i) m_i``
        (``m_i`` the mass of x1 row i).

        Parameters
        ----------
        p : numpy.ndarray
            (S, n1, n2): the stored field.
        a1 : gearpi.grid.Axis
            Its x1 axis.
        w1, w2, wz : numpy.ndarray
            Trapezoid weights of x1 (n1,), x2 (n2,) and the slices (S,).

        Returns
        -------
        float
            The mass of the ghosts and of the region's part of the cut cells.
        """
        w = self.weights(a1)
        cut = np.flatnonzero(w < 1.0)
        if cut.size == 0:
            return 0.0
        row_mass = np.einsum("s,sin,n->i", wz, p[:, cut, :], w2) * w1[cut]
        return float(((1.0 - w[cut]) * row_mass).sum())

    def band(self, a1, reach: float) -> tuple[int, int]:
        """The x1 rows ``lo .. hi - 1`` of the axis ``a1`` whose departure matters: the rows
        within ``reach`` (the largest departure shift, x1 units) plus :data:`REACH_MARGIN`
        of the level on both sides, and :data:`GHOST_ROWS` more inside the region.

        Parameters
        ----------
        a1 : gearpi.grid.Axis
            The x1 axis.
        reach : float
            The largest ``|d|`` a node can have (x1 units).

        Returns
        -------
        lo : int
            The first row (clipped to the axis).
        hi : int
            One past the last row (clipped to the axis).
        """
        u = (self.level - a1.min) / a1.h  # the level in row units
        span = math.ceil(reach / a1.h) + REACH_MARGIN
        # both sides: the layer a step carries across the level (``reach``) and, inside the
        # region, the ghosts beyond it
        lo, hi = math.floor(u) - span, math.ceil(u) + span + 1
        if self.side > 0:  # the region is below the level
            lo -= GHOST_ROWS
        else:
            hi += GHOST_ROWS
        return max(lo, 0), min(hi, a1.n)

    def after_pullback(self, eng, t: float, dt: float, consts: tuple, dst) -> None:
        """Apply the previous step end's indicator at the departure points of the rows next
        to the level, keep the ghosts, and note the step's first passages (module
        docstring). ``eng.p`` holds the pullback's values ``v`` on the box ``dst``, before
        the step's second ``Z``; it is changed in place.

        Parameters
        ----------
        eng : PIEngine
            The engine, right after its pullback.
        t, dt : float
            The step's start and length (model time).
        consts : tuple
            ``(Lb, kb, Lf, kf)`` of the step (:func:`gearpi.pi.pullback.step_constants`).
        dst : tuple of gearpi.grid.Axis
            The box ``eng.p`` lives on.

        Raises
        ------
        RuntimeError
            A departure shift larger than the band's reach (the band is sized from the box's
            largest ``|x2|``; a failure is a bug).
        """
        from .pullback import departure_x1

        a1, a2 = dst
        p = eng.p
        vmax = max(abs(a2.min), abs(a2.max))
        # one step moves x1 by at most dt max|x2| plus the acceleration's dt^2 / 2 share;
        # the band is sized with 25 % to spare and checked below
        reach = 1.25 * dt * vmax + 0.5 * dt * dt * self._acc_bound(eng, consts, dst)
        lo, hi = self.band(a1, reach)
        w_all = self.weights(a1)
        if hi <= lo:
            self.pending = 0.0
            p *= w_all[None, :, None]
            return
        S, n2 = p.shape[0], p.shape[2]
        dep = np.empty((S, hi - lo, n2))
        spec = np.array([a1.min, a1.h, a2.min, a2.h])
        departure_x1(dep, lo, spec, t, dt, eng.fs, *consts, eng.gp, eng.mode)
        x = a1.nodes
        d = x[lo:hi][None, :, None] - dep  # (S, nr, n2): the rigid shift of each cell
        if np.abs(d).max() > reach:
            raise RuntimeError(f"first passage: a departure shift {np.abs(d).max():.3g} "
                               f"beyond the band's reach {reach:.3g}")
        # in the region-below frame (x -> -x for a region above): E = {x < a}
        sg = self.side
        c_lo, c_hi = _cells(x)
        if sg > 0:
            cl, ch, a = c_lo[lo:hi], c_hi[lo:hi], self.level
        else:
            cl, ch, a = -c_hi[lo:hi], -c_lo[lo:hi], -self.level
            d = -d
        cl, ch = cl[None, :, None], ch[None, :, None]
        length = ch - cl
        start = a + d  # the cell's part whose departure was safe: x >= a + d
        surv = np.clip(ch - np.maximum(np.maximum(cl, a), start), 0.0, None) / length
        w = w_all[lo:hi][None, :, None]
        v = p[:, lo:hi, :]
        w2, wz = eng.red.w["x2"], eng.red.wz
        self.pending = float(wz @ self._layer(v, dep, x[lo:hi], a1.h) @ w2)
        # the stored field: survivors' fraction of the safe part; the ghosts (region rows,
        # the flow into the region: d < 0) keep v, the others 0
        fully_in = w == 0.0
        ghost = fully_in & (d < 0.0)
        g = np.where(fully_in, np.where(ghost, v, 0.0),
                     v * np.divide(surv, w, out=np.zeros_like(surv), where=w > 0.0))
        p[:, lo:hi, :] = g
        # rows beyond the band: safe rows keep their values (w = 1, untouched), region rows
        # (w = 0: the band holds every cut cell) are 0
        p[:, beyond_region(self.side, lo, hi), :] = 0.0

    def _frame(self, x: np.ndarray, *rows: np.ndarray):
        """The band's nodes ``x`` (nr,) and arrays (S, nr, n2) in the frame where the region
        lies below the level and x1 increases: as they are, or mirrored (x1 -> -x1, the
        rows reversed) for a region above. Returns ``(x', a', *rows')``."""
        if self.side > 0:
            return (x, self.level, *rows)
        return (-x[::-1], -self.level, *(r[:, ::-1, :] for r in rows))

    def _layer(self, v: np.ndarray, dep: np.ndarray, x: np.ndarray, h: float) -> np.ndarray:
        """Per (slice, x2 node), the probability this step carries from the safe side into
        the region: ``int_{x*}^{a} v dx1``, ``x*`` the point whose departure is the level
        (``y1(x*) = a``, linear between the band's nodes), ``v`` the pullback's values,
        smooth across the level (the ghosts), integrated by :func:`cubic_integral`.

        Parameters
        ----------
        v, dep : numpy.ndarray
            (S, nr, n2): the values and the departure x1 on the band's rows.
        x : numpy.ndarray
            (nr,): the band's x1 nodes.
        h : float
            Their spacing.

        Returns
        -------
        numpy.ndarray
            (S, n2), per unit x2 (and filter) density.
        """
        xs, a, vs, ds = self._frame(x, v, dep if self.side > 0 else -dep)
        S, nr, n2 = vs.shape
        rows_v = np.moveaxis(vs, 1, 2).reshape(-1, nr)
        rows_d = np.moveaxis(ds, 1, 2).reshape(-1, nr)
        k = (rows_d < a).sum(axis=1) - 1  # the departure rises through the level after k
        k = np.clip(k, 0, nr - 2)
        i = np.arange(k.size)
        d0, d1 = rows_d[i, k], rows_d[i, k + 1]
        frac = np.clip((a - d0) / np.where(d1 > d0, d1 - d0, 1.0), 0.0, 1.0)
        xstar = xs[k] + frac * h
        rel = cubic_integral(rows_v, h, xstar - xs[0], np.full(k.size, a - xs[0]))
        return rel.reshape(S, n2)

    @staticmethod
    def _acc_bound(eng, consts, box) -> float:
        """A bound on ``|dx2/dt|`` over ``box``: loading, damping and stiffness terms."""
        from ..model.gear import backlash_array

        Lf, kf = consts[2], consts[3]
        a1, a2 = box
        f = np.abs(backlash_array(np.array([a1.min, a1.max]), eng.gp.backlash)).max()
        vmax = max(abs(a2.min), abs(a2.max))
        return float(np.abs(Lf).max() + 2.0 * eng.gp.zeta * vmax + np.abs(kf).max() * f)

    def take(self) -> float:
        """The first passages noted by the last :meth:`after_pullback` (then 0).

        Returns
        -------
        float
            Probability.
        """
        m, self.pending = self.pending, 0.0
        return m

    def cut(self, p: np.ndarray, a1, w1: np.ndarray, w2: np.ndarray,
            wz: np.ndarray) -> float:
        """The initial cut: the mass of ``p`` in the region, and ``p`` made the stored field
        (the ghosts: ``p`` itself on the :data:`GHOST_ROWS` region rows next to the level,
        0 beyond them). In place.

        Parameters
        ----------
        p : numpy.ndarray
            (S, n1, n2): the initial density, changed in place.
        a1 : gearpi.grid.Axis
            Its x1 axis.
        w1, w2, wz : numpy.ndarray
            Trapezoid weights of x1 (n1,), x2 (n2,) and the slices (S,).

        Returns
        -------
        float
            The mass in the region (probability).
        """
        w = self.weights(a1)
        lo, hi = self.band(a1, 0.0)
        # the region's mass: the trapezoid rule over the rows beyond the band, ended with
        # its half weight at the band's first region node, then the cubic through the band's
        # nodes up to the level (node values times cell parts there would be first order in
        # h at the cut cell, and the cells' midpoint sum has an h^2 v' / 24 end error at it)
        xs, a, vs = self._frame(a1.nodes[lo:hi], p[:, lo:hi, :])
        S, nr, n2 = vs.shape
        beyond = beyond_region(self.side, lo, hi)
        removed = float(np.einsum("s,sin,n,i->", wz, p[:, beyond, :], w2, w1[beyond]))
        rows_v = np.moveaxis(vs, 1, 2).reshape(-1, nr)
        if nr >= 4 and xs[0] < a:
            part = 0.5 * a1.h * rows_v[:, 0] + cubic_integral(rows_v, a1.h, 0.0, a - xs[0])
            removed += float(wz @ part.reshape(S, n2) @ w2)
        else:  # a band too short for the cubic (a level at the box's end): cell parts
            removed = self.ghost_mass(p, a1, w1, w2, wz)
        keep = (w > 0.0).astype(float)
        keep[lo:hi] = 1.0
        p *= keep[None, :, None]
        return removed


def pi_setup(engine) -> Absorber | None:
    """The :class:`Absorber` of ``engine``, applied once to its initial density.

    Absorbs the initial density's mass in the region (the absorber's ``initial``, the atom
    ``P(T = 0)``) and adds ``first_passage`` to the engine's step history. contact_loss
    needs every path armed at t = 0.

    Parameters
    ----------
    engine : gearpi.pi.solver.PIEngine
        The engine, just built (its density ``p`` is changed in place).

    Returns
    -------
    Absorber or None
        None without ``[first_passage]``.

    Raises
    ------
    ConfigError
        contact_loss with an initial mass at ``x1 <= 1`` above
        :data:`~gearpi.first_passage.CONTACT_ARMED_TOL`.
    """
    from ..config import ConfigError
    from ..first_passage import CONTACT_ARMED_TOL, FP_NONE, event_code

    code, level = event_code(engine.problem)
    if code == FP_NONE:
        return None
    ab = Absorber(code, level)
    red = engine.red
    a1 = engine.box[0]
    ab.initial = ab.cut(engine.p, a1, red.w["x1"], red.w["x2"], red.wz)
    if code == FP_CONTACT and ab.initial > CONTACT_ARMED_TOL:
        raise ConfigError(
            f"config error: first_passage.event = 'contact_loss': the initial PDF has "
            f"{ab.initial:.3g} of its mass at x1 <= 1 (not yet in contact); PI supports "
            f"contact_loss only when it is below {CONTACT_ARMED_TOL:g}: use --method mcs, or "
            "an initial PDF above x1 = 1 (initial.mean, initial.std)")
    engine.history["first_passage"] = []
    return ab


def add_to_result(ab: Absorber, ds, problem, history: dict):
    """The survival, density and hazard of a PI run into its result ``ds``.

    Parameters
    ----------
    ab : Absorber
        The run's absorber (:func:`pi_setup`), with its ``initial`` mass.
    ds : xarray.Dataset
        The run's result (:func:`gearpi.pi.result.assemble`).
    problem : Problem
        The run.
    history : dict
        The engine's step history: ``"t"`` (step end times, model time) and
        ``"first_passage"`` (the mass removed at each step).

    Returns
    -------
    xarray.Dataset
        ``ds`` with the first-passage variables of
        :func:`gearpi.first_passage.add_to_result` (over the step times from 0, model time).
    """
    from ..first_passage import add_to_result as put
    from ..first_passage import pi_survival

    times = np.concatenate([[0.0], np.asarray(history["t"], dtype=float)])
    data_vars, coords = pi_survival(times, ab.initial, np.asarray(history["first_passage"]))
    ds = put(ds, problem, data_vars, coords, ab.initial)
    ds["step_first_passage"].attrs["long_name"] = (
        "probability removed from the event region at the step (first passages), apart "
        "from step_loss (faces) and step_clipped_mass")
    ds.attrs["fp_pdfs"] = "surviving density, not renormalised: its mass is the survival"
    return ds
