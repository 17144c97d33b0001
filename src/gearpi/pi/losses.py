"""Face-loss accounting of a PI step: the probability leaving the (x1, x2) box through each
face, by the advective flux and by trimming the adaptive box (:mod:`gearpi.pi.solver`'s module
docstring, "Bookkeeping")."""

from __future__ import annotations

import math

import numpy as np

from ..model.gear import backlash_array
from .box import outside_mass


def face_density(p: np.ndarray, axis: int, a, pos: float, rw: np.ndarray | None = None):
    """``p`` (S, n1, n2) interpolated linearly along ``axis`` (1: x1, 2: x2) at ``pos`` on the
    axis ``a``; None outside ``[a.min, a.max]`` (the density is zero there).

    Parameters
    ----------
    p : numpy.ndarray
        Shape (S, n1, n2), the density on the box (S filter slices).
    axis : int
        The axis of ``p`` to interpolate along: 1 (x1) or 2 (x2).
    a : Axis
        The box's axis along ``axis``.
    pos : float
        The face's position on that axis (model units).
    rw : numpy.ndarray, optional
        (n1,): weights of the x1 rows applied first (the survivors of ``[first_passage]``,
        :meth:`gearpi.pi.absorb.Absorber.surviving`).

    Returns
    -------
    numpy.ndarray or None
        ``p`` at ``pos``: shape (S, n2) along x1, (S, n1) along x2; None outside the axis.
    """
    u = (pos - a.min) / a.h
    if u < -1e-9 or u > a.n - 1 + 1e-9:
        return None
    i = min(max(int(math.floor(u)), 0), a.n - 2)
    w = min(max(u - i, 0.0), 1.0)
    lo, hi = np.take(p, i, axis=axis), np.take(p, i + 1, axis=axis)
    if rw is not None:
        if axis == 1:
            lo, hi = lo * rw[i], hi * rw[i + 1]
        else:
            lo, hi = lo * rw[None, :], hi * rw[None, :]
    return (1.0 - w) * lo + w * hi


def trim_losses(eng, new) -> dict:
    """Mass of the engine ``eng``'s density outside the ``new`` box, per face (module
    :mod:`gearpi.pi.box`: at most ``box_tail`` per side and axis).

    Parameters
    ----------
    eng : PIEngine
        The engine, its density on its current ``box``.
    new : tuple of Axis
        The new (x1, x2) box.

    Returns
    -------
    dict
        Face (``"x1_lo"``, ``"x1_hi"``, ``"x2_lo"``, ``"x2_hi"``) -> probability trimmed.
    """
    m1, m2 = eng.native_marginals()
    out = {}
    for (face_lo, face_hi), a, m, b in ((("x1_lo", "x1_hi"), eng.box[0], m1, new[0]),
                                        (("x2_lo", "x2_hi"), eng.box[1], m2, new[1])):
        out[face_lo], out[face_hi] = outside_mass(a.nodes, m, b.min, b.max)
    return out


def advective_losses(eng, dt: float, Lf: np.ndarray, k: np.ndarray, new=None) -> dict:
    """First-order outflow ``dt * int_face p max(v_n, 0)`` through the four faces of the
    box ``new`` (default: the current one) of the engine ``eng``'s density; the density on a
    face is interpolated linearly between the current nodes (0 outside the current box).

    Parameters
    ----------
    eng : PIEngine
        Its density ``p`` (S, n1, n2) on its ``box``, quadrature ``red`` and gear ``gp``.
    dt : float
        The step (model time).
    Lf, k : numpy.ndarray
        The step's stage loadings (S, 4) and stiffness (4,) (:func:`~gearpi.pi.pullback.
        step_constants`).
    new : tuple of Axis, optional
        The (x1, x2) box of the step's end.

    Returns
    -------
    dict
        Face (``"x1_lo"``, ``"x1_hi"``, ``"x2_lo"``, ``"x2_hi"``) -> probability lost.
    """
    a1, a2 = eng.box
    new = eng.box if new is None else new
    p, w, wz = eng.p, eng.red.w, eng.red.wz
    # [first_passage]: the survivors, not the ghosts next to the level (pi.absorb)
    rw = None if eng.fp is None else eng.fp.weights(a1)
    x1, x2 = a1.nodes, a2.nodes
    f = backlash_array(x1, eng.gp.backlash)
    out = {}
    for face, pos, sign in (("x1_lo", new[0].min, -1.0), ("x1_hi", new[0].max, 1.0)):
        pf = face_density(p, 1, a1, pos, rw)
        out[face] = 0.0 if pf is None else dt * wz @ (pf @ (w["x2"] * np.maximum(
            sign * x2, 0.0)))
    for face, pos, sign in (("x2_lo", new[1].min, -1.0), ("x2_hi", new[1].max, 1.0)):
        pf = face_density(p, 2, a2, pos, rw)
        if pf is None:
            out[face] = 0.0
            continue
        acc = Lf[:, :1] - 2.0 * eng.gp.zeta * pos - k[0] * f[None, :]
        out[face] = dt * wz @ ((pf * np.maximum(sign * acc, 0.0)) @ w["x1"])
    return {k_: float(v) for k_, v in out.items()}


def merge_losses(losses: dict, more: dict) -> None:
    """Add the per-face losses ``more`` into ``losses`` (in place).

    Parameters
    ----------
    losses : dict
        Face -> probability lost so far; updated.
    more : dict
        Face -> probability lost to add.
    """
    for k, v in more.items():
        losses[k] = losses.get(k, 0.0) + v
