"""The Gaussian transition kernel integrated against the cubic B-spline basis (1D).

The half step ``Z(h)`` of the chain (:mod:`gearpi.model.sde`) moves a filter state by
``z' ~ N(phi z, var)`` (first-order filter: ``phi = exp(-alpha h)``, ``var = Q_h``) or, for
white noise, ``x2`` by ``x2' ~ N(x2, v)`` (``phi = 1``). On the grid, the density ``q`` along
that axis is the zero-padded cubic spline interpolant of its node values
(:mod:`gearpi.pi.spline`), ``q(z) = sum_j q_j C_j(z)`` with the cardinal functions
``C_j = sum_k B_k M^{-1}_{kj}``, and the new node values are EXACT integrals of it:

    p'(z_i) = sum_j K_ij q_j,     K_ij = int_{z_min}^{z_max} N(z_i; phi z, var) C_j(z) dz.

A kernel narrower than the spacing is therefore as exact as a wide one (as ``var -> 0``,
``phi -> 1``, ``K -> identity``); nothing is sampled at points. The integrals are taken by
Gauss-Legendre quadrature on sub-intervals no wider than a fraction of the kernel's width
(:data:`PIECES_PER_STD`), so the integrand (cubic times Gaussian) is resolved to rounding.

Mass leaving through each end, per unit ``q_j``:
``lo_j = int C_j(z) P(phi z + noise < z_min) dz``, ``hi_j`` likewise above ``z_max``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.special import ndtr

from .spline import collocation_matrix

#: Gauss-Legendre points per sub-interval
GL_POINTS = 8
#: sub-intervals per kernel standard deviation (in the source variable z): with 8 points on
#: half a standard deviation the Gaussian factor is resolved to ~1e-15 relative
PIECES_PER_STD = 2.0
#: a kernel narrower than this fraction of the spacing is treated as a Dirac delta
DELTA_FRACTION = 1e-6


class Kernel1D(NamedTuple):
    """``K`` (n, n) acting on node values; ``lo``, ``hi`` (n,) fractions leaving below/above."""

    K: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


def _basis_values(z: np.ndarray, z0: float, h: float, n: int) -> np.ndarray:
    """``B_k(z)`` for k = 0..n-1 at points ``z`` inside ``[z0, z0 + (n-1) h]``, (len(z), n)."""
    u = (z - z0) / h
    i = np.clip(np.floor(u).astype(int), 0, n - 2)
    tau = u - i
    w = np.stack([(1 - tau) ** 3, 3 * tau**3 - 6 * tau**2 + 4,
                  -3 * tau**3 + 3 * tau**2 + 3 * tau + 1, tau**3], axis=1) / 6.0
    out = np.zeros((z.size, n + 3))
    rows = np.arange(z.size)[:, None]
    np.add.at(out, (rows, i[:, None] + np.arange(4)[None, :]), w)  # padded index k + 1
    return out[:, 1:n + 1]


def _quadrature(z0: float, h: float, n: int, pieces: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre points and weights over ``[z0, z0 + (n-1) h]``, ``pieces`` per interval."""
    x, w = np.polynomial.legendre.leggauss(GL_POINTS)
    m = (n - 1) * pieces
    width = h / pieces
    left = z0 + width * np.arange(m)
    pts = (left[:, None] + 0.5 * width * (x[None, :] + 1.0)).ravel()
    wts = np.tile(0.5 * width * w, m)
    return pts, wts


def gaussian_kernel(nodes: np.ndarray, phi: float, var: float) -> Kernel1D:
    """The kernel of ``z' ~ N(phi z, var)`` on the uniform ``nodes`` (see module docstring).

    Parameters
    ----------
    nodes : numpy.ndarray
        Shape (n,), the uniform nodes of the axis (a filter state, or x2 for white noise).
    phi : float
        The transition's factor on ``z`` (1 for white noise).
    var : float
        The transition's variance, in the axis' units squared; below
        ``(DELTA_FRACTION h)^2`` the kernel is the deterministic map ``z' = phi z``.

    Returns
    -------
    Kernel1D
        ``K`` (n, n) acting on node values, ``lo`` and ``hi`` (n,) the fractions leaving below
        ``nodes[0]`` and above ``nodes[-1]`` per unit node value.
    """
    nodes = np.asarray(nodes, dtype=float)
    n = nodes.size
    z0, h = nodes[0], nodes[1] - nodes[0]
    Minv = np.linalg.inv(collocation_matrix(n))
    s = math.sqrt(max(var, 0.0))
    if s < DELTA_FRACTION * h:
        return _delta_kernel(nodes, phi, Minv)
    pieces = max(1, math.ceil(PIECES_PER_STD * h * phi / s))
    zq, wq = _quadrature(z0, h, n, pieces)
    Bw = _basis_values(zq, z0, h, n) * wq[:, None]
    d = (nodes[:, None] - phi * zq[None, :]) / s
    G = np.exp(-0.5 * d * d) @ Bw / (s * math.sqrt(2.0 * math.pi))
    lo = ndtr((nodes[0] - phi * zq) / s) @ Bw
    hi = ndtr((phi * zq - nodes[-1]) / s) @ Bw
    return Kernel1D(G @ Minv, lo @ Minv, hi @ Minv)


def _delta_kernel(nodes, phi, Minv) -> Kernel1D:
    """``var = 0``: ``p'(z_i) = q(z_i / phi) / phi``, the deterministic linear pullback."""
    n = nodes.size
    z = nodes / phi
    inside = (z >= nodes[0]) & (z <= nodes[-1])
    B = np.zeros((n, n))
    B[inside] = _basis_values(z[inside], nodes[0], nodes[1] - nodes[0], n)
    zero = np.zeros(n)
    return Kernel1D(B @ Minv / phi, zero, zero)


def identity_kernel(n: int) -> Kernel1D:
    """The kernel of ``z' = z`` (nothing moves, nothing leaves).

    Parameters
    ----------
    n : int
        Nodes on the axis.

    Returns
    -------
    Kernel1D
        ``K`` the (n, n) identity, ``lo`` and ``hi`` zero (n,).
    """
    zero = np.zeros(n)
    return Kernel1D(np.eye(n), zero, zero)
