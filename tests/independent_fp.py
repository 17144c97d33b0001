"""An independent first-passage solver: the 2D Fokker-Planck equation of the linear oscillator
under white noise, by finite differences (issue 18).

It shares nothing with gearpi but the equations (written out again here):

    dx1 = x2 dt
    dx2 = (F_m - 2 zeta x2 - k x1) dt + g dW            (linear, constant k, white noise)

so the density ``p(x1, x2, t)`` obeys

    p_t = -x2 p_x1 - ((F_m - 2 zeta x2 - k x1) p)_x2 + (g^2 / 2) p_x2x2 .

Discretisation (method of lines on a cell-centred grid, zero density outside the box):

- ``-x2 p_x1``: third-order upwind-biased differences (the side by the sign of x2): for
  ``x2 > 0`` ``p_x1 ~ (2 p[i+1] + 3 p[i] - 6 p[i-1] + p[i-2]) / (6 h1)``, mirrored for
  ``x2 < 0`` (first-order upwind would add a numerical x1 diffusion ``h1 |x2| / 2``, which
  widens the stationary x1 law by ~20 % at h1 = 0.005; this stencil's error is O(h1^3),
  dissipative at fourth order);
- ``-(b p)_x2``: central differences of the flux, ``(g^2/2) p_x2x2`` the 3-point Laplacian
  (cell Peclet number ``|b| h2 / (g^2 / 2)`` below 2 on the grids used);
- time: Crank-Nicolson with ``substeps`` steps per monitoring interval, the first of them
  replaced by two implicit-Euler half steps (Rannacher's start: damps the high modes the cut
  makes; both use the one LU of ``I - (dt/2) A``, ``scipy.sparse.linalg.splu``).

Event ``x1 > a`` ("above"), with the **discrete monitoring of gearpi's chain**: the density
evolves freely, and at every monitoring time ``t_k = k dt_mon`` the cells above ``a`` are
zeroed (``a`` lies on a cell edge: a clean cut) and the removed mass booked. With
``monitor_every = 1`` and ``dt_mon`` the chain's step this is gearpi's rule (the state at
the step ends); finer monitoring (``monitor_every > 1`` cuts at every ``monitor_every``-th
part of ``dt_mon``, :func:`survival`) approaches the continuous crossing.

Measured (tests/test_fp_independent.py, BENCHMARKS.md): the survival converges at first
order in h1 (the free density's layer of width ``|x2| dt_mon`` at the level, cut each
interval, is a few cells wide), second order in h2 and in time barely matters.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu
from scipy.special import ndtr


def _d1(n: int, h: float, positive: bool) -> sp.csr_matrix:
    """Third-order upwind-biased first derivative on ``n`` cells (zero outside)."""
    if positive:  # (2 p[i+1] + 3 p[i] - 6 p[i-1] + p[i-2]) / 6h
        offs, coef = (1, 0, -1, -2), (2.0, 3.0, -6.0, 1.0)
    else:  # (-p[i+2] + 6 p[i+1] - 3 p[i] - 2 p[i-1]) / 6h
        offs, coef = (2, 1, 0, -1), (-1.0, 6.0, -3.0, -2.0)
    return sp.diags([np.full(n - abs(o), c / (6.0 * h)) for o, c in zip(offs, coef, strict=True)],
                    offs, shape=(n, n), format="csr")


def operator(x1, x2, F_m: float, zeta: float, k: float, g: float) -> sp.csc_matrix:
    """The discrete Fokker-Planck operator ``A`` on the cells ``x1`` x ``x2`` (index
    ``i * n2 + j``)."""
    n1, n2 = x1.size, x2.size
    h1, h2 = x1[1] - x1[0], x2[1] - x2[0]
    i1 = sp.identity(n1, format="csr")
    vp, vm = sp.diags(np.maximum(x2, 0.0)), sp.diags(np.minimum(x2, 0.0))
    a_x1 = -(sp.kron(_d1(n1, h1, True), vp) + sp.kron(_d1(n1, h1, False), vm))
    b = (F_m - 2.0 * zeta * x2[None, :] - k * x1[:, None]).ravel()
    c2 = sp.diags([np.full(n2 - 1, 0.5 / h2), np.full(n2 - 1, -0.5 / h2)], (1, -1),
                  shape=(n2, n2))
    l2 = sp.diags([np.full(n2 - 1, 1.0), np.full(n2, -2.0), np.full(n2 - 1, 1.0)],
                  (-1, 0, 1)) / h2**2
    a_x2 = -sp.kron(i1, c2) @ sp.diags(b) + (0.5 * g * g) * sp.kron(i1, l2)
    return (a_x1 + a_x2).tocsc()


def gaussian_cells(edges, mean: float, std: float) -> np.ndarray:
    """Cell averages of the N(mean, std^2) density on cells with the given edges."""
    return np.diff(ndtr((np.asarray(edges) - mean) / std)) / np.diff(edges)


def survival(*, F_m: float, zeta: float, k: float, g: float, mean, std, level: float,
             dt_mon: float, n_mon: int, h1: float, h2: float, x1_min: float, x2_max: float,
             x1_beyond: float = 0.15, substeps: int = 2, monitor_every: int = 1):
    """Survival ``S(t_k) = P(x1(t_j) <= level, j = 0..k)`` of the event ``x1 > level`` for the
    Gaussian initial PDF ``N(mean, diag(std^2))``, at ``t_k = k dt_mon``, ``k = 0..n_mon``.

    Cells: x1 from ``x1_min`` (rounded so that ``level`` is a cell edge) to
    ``level + x1_beyond`` (where the free density goes between two cuts), x2 over
    ``[-x2_max, x2_max]``. Each interval ``dt_mon`` takes ``substeps`` time steps;
    ``monitor_every = m > 1`` cuts also inside it, at every ``substeps / m`` steps (so
    ``substeps`` must be a multiple of ``m``): monitoring ``m`` times finer than the chain.

    Returns ``(t, S, info)``: ``info`` holds the grid ``shape``, the initial mass in the box
    ``mass0``, the cell centres ``x1``, ``x2`` and the final (surviving) density ``p``.
    Mass leaving through the box's faces is lost (the boxes used hold it to < 1e-10)."""
    if substeps % monitor_every:
        raise ValueError("substeps must be a multiple of monitor_every")
    n_below = int(math.ceil((level - x1_min) / h1))
    n_above = int(math.ceil(x1_beyond / h1))
    e1 = level + h1 * np.arange(-n_below, n_above + 1)
    n2 = 2 * int(math.ceil(x2_max / h2))
    e2 = h2 * (np.arange(n2 + 1) - n2 / 2)
    x1, x2 = 0.5 * (e1[1:] + e1[:-1]), 0.5 * (e2[1:] + e2[:-1])
    a = operator(x1, x2, F_m, zeta, k, g)
    dt = dt_mon / substeps
    eye = sp.identity(a.shape[0], format="csc")
    lu = splu((eye - 0.5 * dt * a).tocsc())
    rhs = (eye + 0.5 * dt * a).tocsr()
    p = np.outer(gaussian_cells(e1, mean[0], std[0]), gaussian_cells(e2, mean[1], std[1]))
    p = p.ravel()
    safe = np.repeat(x1 < level, x2.size).astype(float)
    cell = h1 * h2
    mass0 = p.sum() * cell
    p *= safe
    s = [p.sum() * cell]
    every = substeps // monitor_every
    for _ in range(n_mon):
        for j in range(substeps):
            if j % every == 0:  # Rannacher: two implicit-Euler half steps after each cut
                p = lu.solve(p)
                p = lu.solve(p)
            else:
                p = lu.solve(rhs @ p)
            if (j + 1) % every == 0:
                p *= safe
        s.append(p.sum() * cell)
    info = {"shape": (x1.size, x2.size), "mass0": mass0, "x1": x1, "x2": x2,
            "p": p.reshape(x1.size, x2.size)}
    return dt_mon * np.arange(n_mon + 1), np.array(s), info
