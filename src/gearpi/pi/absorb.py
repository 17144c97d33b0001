"""PI's absorbing event region (issue 18): the density in the region is removed each step.

The chain's rule (:mod:`gearpi.first_passage`): a path's first passage is the first step end
with x1 in the event region ``E``. On PI's density that is, after every step,

.. math:: m_k = \\int_E p(x, t_k)\\, dx, \\qquad p \\leftarrow p\\, 1_{x \\notin E},

``m_k`` booked as the first-passage probability of step k (``step_first_passage``), kept
apart from the probability lost through the grid's faces (``step_loss_*``) and the clipped
negatives (``step_clipped_mass``). The density is not renormalised after it: its mass is the
survival (up to the face losses).

The indicator is applied by the fraction of each x1 node's cell outside ``E`` (the cell
``[x_i - h/2, x_i + h/2]`` clipped to the box, the cells of PI's trapezoid weights), not by
a threshold on the nodes: the removed mass ``sum_i (1 - w_i) m_i`` (``m_i`` the mass of the
x1 row i) is the integral over ``E`` of the cell-constant density, continuous in the level,
and exact to O(h^2) for a smooth density. ``Z`` does not move x1 and so commutes with the
indicator: applying it after the step's last operator is the rule at the step end.
"""

from __future__ import annotations

import numpy as np

from ..first_passage import FP_ABOVE, FP_BELOW, FP_CONTACT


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

    Called on the density after each step (:meth:`__call__`); ``wz`` (S,), ``w2`` (n2,):
    trapezoid weights of the slices and of x2 (the engine's
    :class:`~gearpi.pi.solver.Marginals`).

    Parameters
    ----------
    code : int
        The event code (:func:`survival_weights`).
    level : float
        The event level (x1, half-backlash units).
    """

    def __init__(self, code: int, level: float):
        self.code, self.level = code, level
        self._key = None
        self._w = None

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

    def __call__(self, p: np.ndarray, a1, w1: np.ndarray, w2: np.ndarray,
                 wz: np.ndarray) -> float:
        """Remove the density in the event region from ``p`` (in place): ``p <- p w``.

        Parameters
        ----------
        p : numpy.ndarray
            (S, n1, n2): the density's slices (model units), changed in place.
        a1 : gearpi.grid.Axis
            The x1 axis of ``p`` (the engine's box).
        w1, w2, wz : numpy.ndarray
            Trapezoid weights of x1 (n1,), x2 (n2,) and the slices (S,).

        Returns
        -------
        float
            The removed mass ``m_k`` (probability).
        """
        w = self.weights(a1)
        cut = np.flatnonzero(w < 1.0)
        if cut.size == 0:
            return 0.0
        rows = p[:, cut, :]  # (S, n_cut, n2): only the rows the region touches
        row_mass = np.einsum("s,sin,n->i", wz, rows, w2) * w1[cut]
        removed = float(((1.0 - w[cut]) * row_mass).sum())
        p[:, cut, :] = rows * w[cut][None, :, None]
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
    ab.initial = ab(engine.p, a1, red.w["x1"], red.w["x2"], red.wz)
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
