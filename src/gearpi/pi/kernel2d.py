"""The second-order filter's transition kernel on the (x3, x4) grid (the 4D system, issue 5).

``Z(h)``: ``z' ~ N(Phi z, Q)`` with ``z = (x3, x4) = (G, F_s)``, ``Phi = expm(A h)`` and ``Q``
2 x 2 from the filter of eq. (10) (``dG = -alpha F dt``, ``dF = (G - beta F) dt + gamma dW``,
PSD eq. 12; the exact transition is :meth:`~gearpi.model.noise.NoiseFilter.transition`). As
in 1D (:mod:`gearpi.pi.kernel`) the density on the filter plane is the zero-padded tensor
cubic spline ``q(z) = sum_j c_j B_j(z)`` of its node values ``q_j`` (``c = (M3 (x) M4)^-1 q``,
``M`` the collocation matrices) and the new node values are its exact integrals against the
Gaussian:

    p'(z_i) = sum_j G_ij c_j,   G_ij = int N(z_i; Phi z, Q) B_j(z) dz
                                     = E_xi[ B_j(Phi^-1 (z_i - L xi)) ] / |det Phi|,     (1)

``Q = L L^T``, ``xi ~ N(0, I)``. ``L = V diag(sigma)`` from the eigen-decomposition of Q: for
small h, Q is nearly singular (the G direction gets variance ~h^3), so the narrow direction
takes a few Gauss-Hermite points and the wide one Gauss-Legendre points on pieces no longer
than a fraction of the spacing (the integrand is piecewise cubic) nor than one standard
deviation of ``xi`` (the Gaussian weight; a narrow direction too wide for Gauss-Hermite takes
the same pieces). The quadrature stops at
``XI_MAX`` standard deviations, so ``G`` is exactly zero beyond a band.

**Applying it.** ``K = G (M3^-1 (x) M4^-1)`` (:func:`gaussian_kernel_2d`) is dense, since
the inverse collocation matrices are. But ``G`` is block-banded along x3 (slices ``s = i3 n4
+ i4``): over one step G moves by ``-alpha F h`` (a cell or two) and its noise is
``O(h^{3/2})``, so a target row ``i3`` only sees the source rows ``lo(i3) .. lo(i3) + W - 1``.
The operator therefore runs as

    c3 = (M3^-1 (x) I) q                          banded LU solve along x3
    p'[i3] = Gb[i3, :, lo(i3) n4 : (lo(i3) + W) n4] @ c3[lo(i3) n4 : (lo(i3) + W) n4]    (2)

with ``Gb = G (I (x) M4^-1)``: M4^-1 stays folded in along x4, where the F noise spreads over
most of the axis anyway. (2) is the same linear map as ``K`` up to rounding (tested) and
takes ``W / n3`` of its multiply-adds (W = 7 of 25 at dt = t_p/100 on the default filter
grid). It runs per tile of :data:`COLUMN_TILE` (x1, x2) nodes, one thread each: the tile of
``c3`` stays in cache through the solve and the ``n3`` small products (BLAS inside numba),
where one dense product would be a single BLAS call on one thread (the engine holds BLAS to
one thread during a run, :func:`gearpi.pi.solver.blas_threads`). Measured in BENCHMARKS.md
(Path integration, "4D and 2D": 28.8 vs 55.9 ms a step on 81 x 61 x 25 x 25 at load 1.8).

Why not two 1D conditional steps: ``N(z'; Phi z, Q) = N(z3'; (Phi z)_3, Q33) N(z4'; (Phi z)_4
+ r (z3' - (Phi z)_3), s^2)`` (``r = Q43 / Q33``) does factor, but both factors depend on the
whole source ``z`` and the second also on ``z3'``, so the integral over ``z`` does not split
into two 1D integrals along grid axes; splitting it needs shears of the filter plane
(resampling: interpolation error), where (2) is exact against the basis.

Mass leaving through the x3 / x4 faces is not separated per face here: the engine records the
Z step's discrete mass change as ``loss_x3x4``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .kernel import _basis_values
from .spline import band_factors, collocation_matrix

#: Gauss-Hermite points along Q's narrow axis, and Gauss-Legendre points per piece along the
#: wide axis; the wide axis is cut at +-XI_MAX standard deviations in pieces mapping to at most
#: PIECE_FRACTION of the finer grid spacing
GH_POINTS, GL_POINTS, XI_MAX, PIECE_FRACTION = 7, 6, 7.0, 0.5
#: ... and at least this many pieces per standard deviation of xi, so that the Gaussian
#: weight itself is resolved (with 4 pieces over +-7 std, a direction of Q just too wide for
#: Gauss-Hermite lost 3-4e-6 of the mass a step in the interior, F_alpha3 at t_p/50 on 25 x 25
#: filter nodes: 0.0024 over 10 t_p; with 2 per std, 4e-12; tests/test_pi_4d_2d.py)
PIECES_PER_STD = 1.0
#: (x1, x2) nodes per thread task of eq. (2): the task's (n3 n4, COLUMN_TILE) tile (625 x 128
#: doubles = 640 KiB on a 25 x 25 filter grid) stays in L2 through the solve and the products
#: (measured under load: 64 and 128 best, 256 and 512 ~20 % slower)
COLUMN_TILE = 128


def _quadrature_xi(sig_wide: float, span: float, h: float):
    """Nodes/weights of E over xi ~ N(0, 1) along the wide axis (GL on pieces)."""
    pieces = max(math.ceil(2 * XI_MAX * PIECES_PER_STD),
                 math.ceil(2 * XI_MAX * sig_wide * span / (PIECE_FRACTION * h)))
    x, w = np.polynomial.legendre.leggauss(GL_POINTS)
    edges = np.linspace(-XI_MAX, XI_MAX, pieces + 1)
    mid, half = 0.5 * (edges[1:] + edges[:-1]), 0.5 * np.diff(edges)
    xi = (mid[:, None] + half[:, None] * x[None, :]).ravel()
    wt = (half[:, None] * w[None, :]).ravel() * np.exp(-0.5 * xi**2) / math.sqrt(2 * math.pi)
    return xi, wt


def basis_integrals_2d(z3: np.ndarray, z4: np.ndarray, Phi: np.ndarray,
                       Q: np.ndarray) -> np.ndarray:
    """``G`` of eq. (1), ((n3 n4), (n3 n4)), acting on tensor cubic B-spline coefficients,
    rows = target nodes, columns = basis functions, both flattened with ``z4`` fastest (like
    the engine's slices). Exactly zero outside the band the quadrature reaches.

    Parameters
    ----------
    z3 : numpy.ndarray
        Shape (n3,), the uniform x3 (``G``) nodes.
    z4 : numpy.ndarray
        Shape (n4,), the uniform x4 (``F_s``) nodes.
    Phi : numpy.ndarray
        Shape (2, 2), the transition matrix ``expm(A h)``.
    Q : numpy.ndarray
        Shape (2, 2), the transition covariance.

    Returns
    -------
    numpy.ndarray
        Shape (n3 n4, n3 n4), ``G``.
    """
    n3, n4 = z3.size, z4.size
    h3, h4 = z3[1] - z3[0], z4[1] - z4[0]
    evals, V = np.linalg.eigh(0.5 * (Q + Q.T))
    sig = np.sqrt(np.clip(evals, 0.0, None))
    Pinv = np.linalg.inv(Phi)
    xw, ww = _quadrature_xi(sig[1], np.abs(Pinv @ V[:, 1]).max(), min(h3, h4))
    span0 = np.abs(Pinv @ V[:, 0]).max()
    if sig[0] * span0 < 0.1 * min(h3, h4):
        xn, wn = np.polynomial.hermite_e.hermegauss(GH_POINTS)
        wn = wn / wn.sum()
    else:
        xn, wn = _quadrature_xi(sig[0], span0, min(h3, h4))
    # offsets L xi for all quadrature points (m, 2) and their weights (m,)
    off = (xn[:, None, None] * sig[0] * V[:, 0][None, None, :]
           + xw[None, :, None] * sig[1] * V[:, 1][None, None, :]).reshape(-1, 2)
    wq = (wn[:, None] * ww[None, :]).ravel()
    Z = np.stack(np.meshgrid(z3, z4, indexing="ij"), -1).reshape(-1, 2)  # targets (N, 2)
    G = np.zeros((n3 * n4, n3 * n4))
    for i, zi in enumerate(Z):
        src = (zi[None, :] - off) @ Pinv.T  # source points (m, 2)
        inside = ((src[:, 0] >= z3[0]) & (src[:, 0] <= z3[-1])
                  & (src[:, 1] >= z4[0]) & (src[:, 1] <= z4[-1]))
        s, w = src[inside], wq[inside]
        B3 = _basis_values(s[:, 0], z3[0], h3, n3)  # (m, n3)
        B4 = _basis_values(s[:, 1], z4[0], h4, n4)  # (m, n4)
        G[i] = ((B3 * w[:, None]).T @ B4).ravel()
    return G / abs(np.linalg.det(Phi))


def gaussian_kernel_2d(z3: np.ndarray, z4: np.ndarray, Phi: np.ndarray, Q: np.ndarray):
    """The dense ``K = G (M3^-1 (x) M4^-1)`` ((n3 n4), (n3 n4)) of ``z' ~ N(Phi z, Q)``,
    acting on node values (the reference form of :class:`BandedKernel2D`).

    Parameters
    ----------
    z3 : numpy.ndarray
        Shape (n3,), the uniform x3 (``G``) nodes.
    z4 : numpy.ndarray
        Shape (n4,), the uniform x4 (``F_s``) nodes.
    Phi : numpy.ndarray
        Shape (2, 2), the transition matrix ``expm(A h)``.
    Q : numpy.ndarray
        Shape (2, 2), the transition covariance.

    Returns
    -------
    numpy.ndarray
        Shape (n3 n4, n3 n4), ``K``, ``z4`` fastest.
    """
    G = basis_integrals_2d(z3, z4, Phi, Q)
    n3, n4 = z3.size, z4.size
    Minv = np.kron(np.linalg.inv(collocation_matrix(n3)), np.linalg.inv(collocation_matrix(n4)))
    return G @ Minv


class BandedKernel2D:
    """Eq. (2). State: ``Gb`` (n3, n4, n3 n4); derived: the band width ``W`` (source rows of
    x3 per target row), the first source row ``lo`` (n3,) of each target row, and the band
    blocks ``A`` (n3, n4, W n4) (contiguous, zero where Gb is)."""

    def __init__(self, Gb: np.ndarray):
        n3, n4, N = Gb.shape
        self.Gb, self.n3, self.n4 = Gb, n3, n4
        nz = (Gb.reshape(n3, n4, n3, n4) != 0.0).any(axis=(1, 3))  # (target i3, source j3)
        first = np.where(nz.any(axis=1), nz.argmax(axis=1), 0)
        last = np.where(nz.any(axis=1), n3 - nz[:, ::-1].argmax(axis=1), 1)
        self.W = W = max(1, int((last - first).max()))
        self.lo = np.clip(first, 0, n3 - W).astype(np.int64)
        G4 = Gb.reshape(n3, n4, n3, n4)
        self.A = np.ascontiguousarray(np.stack(
            [G4[i, :, self.lo[i]:self.lo[i] + W, :].reshape(n4, W * n4) for i in range(n3)]))
        self.f3 = band_factors(n3)
        self.m3inv = np.linalg.inv(collocation_matrix(n3))

    @classmethod
    def build(cls, z3, z4, Phi, Q) -> BandedKernel2D:
        """The banded kernel of ``z' ~ N(Phi z, Q)``: ``Gb = G (I (x) M4^-1)``.

        Parameters
        ----------
        z3 : numpy.ndarray
            Shape (n3,), the uniform x3 (``G``) nodes.
        z4 : numpy.ndarray
            Shape (n4,), the uniform x4 (``F_s``) nodes.
        Phi : numpy.ndarray
            Shape (2, 2), the transition matrix ``expm(A h)``.
        Q : numpy.ndarray
            Shape (2, 2), the transition covariance.

        Returns
        -------
        BandedKernel2D
            The kernel, ``Gb`` of shape (n3, n4, n3 n4).
        """
        n3, n4 = z3.size, z4.size
        G = basis_integrals_2d(z3, z4, Phi, Q).reshape(n3 * n4, n3, n4)
        Gb = G @ np.linalg.inv(collocation_matrix(n4)).T  # (I (x) M4^-1) along x4
        return cls(np.ascontiguousarray(Gb.reshape(n3, n4, n3 * n4)))

    def apply(self, src2: np.ndarray, dst2: np.ndarray,
              columns: np.ndarray | None = None) -> None:
        """``dst2 = K src2`` for node values ``src2`` ((n3 n4), m) (eq. 2), on every column
        or on the listed ``columns`` only (the others of ``dst2`` are left as they are).

        Parameters
        ----------
        src2 : numpy.ndarray
            Shape (n3 n4, m), node values on the filter plane (``z4`` fastest), one column
            per (x1, x2) node.
        dst2 : numpy.ndarray
            Shape (n3 n4, m), overwritten with the result (on ``columns``).
        columns : numpy.ndarray or None
            Shape (k,), int64, increasing column indices (the active set's columns,
            :meth:`gearpi.pi.active.ActiveSet.z_step`); None: all ``m``.
        """
        if columns is None:
            columns = np.arange(src2.shape[1], dtype=np.int64)
        band_product(self.f3, self.A, self.lo, src2, dst2, self.n3, self.n4, columns)

    def matvec(self, v: np.ndarray) -> np.ndarray:
        """``K v`` for one vector ``v`` (n3 n4,) (dense, for the mass bookkeeping).

        Parameters
        ----------
        v : numpy.ndarray
            Shape (n3 n4,), node values on the filter plane.

        Returns
        -------
        numpy.ndarray
            Shape (n3 n4,), ``K v``.
        """
        N = self.n3 * self.n4
        return self.Gb.reshape(N, N) @ (self.m3inv @ v.reshape(self.n3, self.n4)).ravel()


@nb.njit(cache=True)
def _solve_strided(f, c, first, stride, n, w):
    """In place ``M^-1`` along the rows ``first + i stride`` (i < n) of ``c`` (., w), for
    each of the ``w`` columns; ``f`` (5, n) the LU factors of the banded ``M``
    (:func:`gearpi.pi.spline.band_factors`)."""
    for i in range(1, n):
        r, r1 = c[first + i * stride], c[first + (i - 1) * stride]
        l1, l2 = f[0, i], f[1, i]
        if i >= 2 and l2 != 0.0:
            r2 = c[first + (i - 2) * stride]
            for k in range(w):
                r[k] -= l1 * r1[k] + l2 * r2[k]
        else:
            for k in range(w):
                r[k] -= l1 * r1[k]
    for i in range(n - 1, -1, -1):
        r = c[first + i * stride]
        u0, u1, u2 = f[2, i], f[3, i], f[4, i]
        if i + 1 < n:
            r1 = c[first + (i + 1) * stride]
            for k in range(w):
                r[k] -= u1 * r1[k]
        if i + 2 < n and u2 != 0.0:
            r2 = c[first + (i + 2) * stride]
            for k in range(w):
                r[k] -= u2 * r2[k]
        for k in range(w):
            r[k] /= u0


@nb.njit(cache=True, parallel=True)
def band_product(f3, A, lo, src, dst, n3, n4, columns):
    """Eq. (2) on the ``columns`` of ``src`` -> ``dst`` ((n3 n4), m): per task of
    :data:`COLUMN_TILE` listed columns (a thread each) gather them into a contiguous tile,
    solve the x3 collocation system in place, then one small product ``A[i3] @ tile[lo[i3] n4
    : (lo[i3] + W) n4]`` per target row ``i3``, scattered back to the same columns of ``dst``.
    The tasks are independent, so the result does not depend on the thread count.

    Parameters
    ----------
    f3 : numpy.ndarray
        Shape (5, n3), the LU factors of the x3 collocation matrix
        (:func:`gearpi.pi.spline.band_factors`).
    A : numpy.ndarray
        Shape (n3, n4, W n4), the band blocks (:class:`BandedKernel2D`).
    lo : numpy.ndarray
        Shape (n3,), int64, the first source x3 row of each target row.
    src : numpy.ndarray
        Shape (n3 n4, m), node values, ``z4`` fastest.
    dst : numpy.ndarray
        Shape (n3 n4, m), overwritten with the result on ``columns``.
    n3, n4 : int
        Nodes along x3 and x4.
    columns : numpy.ndarray
        Shape (k,), int64, the columns to compute (all: ``arange(m)``).
    """
    S = src.shape[0]
    Wn = A.shape[2]
    k = columns.size
    n_tasks = (k + COLUMN_TILE - 1) // COLUMN_TILE
    for t in nb.prange(n_tasks):
        j0 = t * COLUMN_TILE
        w = min(k, j0 + COLUMN_TILE) - j0
        c = np.empty((S, w))
        for r in range(S):
            for j in range(w):
                c[r, j] = src[r, columns[j0 + j]]
        for i4 in range(n4):
            _solve_strided(f3, c, i4, n4, n3, w)
        for i3 in range(n3):
            a = lo[i3] * n4
            out = np.dot(A[i3], c[a:a + Wn])
            for r in range(n4):
                row = i3 * n4 + r
                for j in range(w):
                    dst[row, columns[j0 + j]] = out[r, j]


class SecondOrderZ:
    """``Z(h)`` of the second-order filter for the engine (:mod:`gearpi.pi.solver`): eq. (2)
    on the slices ``p[s, i1, i2]``, ``s = i3 n4 + i4``. The kernel cache holds ``Gb`` of eq.
    (2) as (n3, n4, n3 n4) arrays keyed by the rounded step length (part of a checkpoint)."""

    faces = ("x3x4",)

    def __init__(self, grid, flt):
        self.z3, self.z4 = grid["x3"].nodes, grid["x4"].nodes
        self.w = np.outer(_trapezoid(self.z3), _trapezoid(self.z4)).ravel()
        self.flt = flt
        self._cache: dict = {}
        self._kernels: dict = {}  # key -> BandedKernel2D of the cached Gb (derived)

    def kernel(self, h: float) -> BandedKernel2D:
        """The banded kernel of ``Z(h)``, cached by ``h`` rounded to 12 decimals (at most 16
        kept; a ``Gb`` restored from a checkpoint is reused).

        Parameters
        ----------
        h : float
            The half step (model time).

        Returns
        -------
        BandedKernel2D
            The kernel of the filter's transition over ``h``.
        """
        key = round(h, 12)
        Gb = self._cache.get(key)
        if Gb is not None and Gb.ndim != 3:  # a dense K of an older checkpoint: rebuild
            Gb = None
        if Gb is None:
            if len(self._cache) >= 16:
                old = next(iter(self._cache))
                del self._cache[old]
                self._kernels.pop(old, None)
            k = BandedKernel2D.build(self.z3, self.z4, *self.flt.transition(h))
            self._cache[key] = k.Gb
            self._kernels[key] = k
            return k
        k = self._kernels.get(key)
        if k is None or k.Gb is not Gb:  # restored from a checkpoint
            k = self._kernels[key] = BandedKernel2D(Gb)
        return k

    def apply(self, t, h, src, dst, slice_mass, columns=None):
        """``dst = Z(h) src`` on the slices (eq. 2), on every (x1, x2) node or on the listed
        ``columns`` only.

        Parameters
        ----------
        t : float
            The time (model time; the transition does not depend on it).
        h : float
            The half step (model time).
        src : numpy.ndarray
            Shape (S, n1, n2), ``S = n3 n4``, the density's slices.
        dst : numpy.ndarray
            Shape (S, n1, n2), overwritten with the result.
        slice_mass : numpy.ndarray
            Shape (S,), the (x1, x2) mass of each slice of ``src``.
        columns : numpy.ndarray or None
            Shape (k,), int64, increasing flat (i1, i2) indices to compute (the active set's;
            ``dst`` is left as it is elsewhere); None: all.

        Returns
        -------
        dict
            ``{"x3x4": mass lost}``: the step's mass change through the (x3, x4) boundary.
        """
        k = self.kernel(h)
        S = src.shape[0]
        k.apply(src.reshape(S, -1), dst.reshape(S, -1), columns)
        moved = float(self.w @ k.matvec(slice_mass))
        return {"x3x4": float(self.w @ slice_mass) - moved}


def _trapezoid(x):
    w = np.full(x.size, x[1] - x[0])
    w[[0, -1]] *= 0.5
    return w
