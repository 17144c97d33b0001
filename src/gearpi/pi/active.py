"""The active set of a PI run (issue 17): compute only where the probability is.

The density stays stored densely, ``p[s, i1, i2]`` (S, n1, n2), but is split into tiles of
:data:`TILE` x :data:`TILE` (x1, x2) nodes per slice, and a boolean tile mask ``M[s, b1, b2]``
(S, B1, B2), ``B = ceil(n / TILE)``, says where ``p`` may be nonzero: outside the mask ``p``
is exactly 0. Every operator then works on the masked tiles only:

- after each step (:meth:`ActiveSet.finish`), with the tile masses
  ``m_t = w_z(s) sum_{i in t} w_1(i1) w_2(i2) p_i`` and ``M = sum_t m_t``, the smallest
  tiles holding together at most ``threshold * M`` are the candidates to drop
  (:func:`drop_cutoff`), the others are *holding*; the tiles kept are the holding ones
  and their ring of adjacent tiles (:func:`dilate`), the others are zeroed and their mass is
  booked as the loss ``dropped`` (``step_loss_dropped``, checked by the loss guard like a
  face): nothing is renormalised away silently, and a step drops at most
  ``threshold`` of the mass (a threshold per tile would drop up to ``threshold`` times the
  number of tiles, 1e5 of them in case D: measured 9e-4 over 1 t_p at 1e-7 a tile);
- the gear step (:func:`pullback_active`) computes the destination tiles one step can
  carry the kept tiles' mass into (:func:`forward_tiles`: per tile, the displacement
  ``dt x2`` along x1 and ``dt dx2/dt`` plus the white-noise spread along x2 bounded over
  the tile, times :data:`REACH_SAFETY`, plus :data:`EVAL_HALO` nodes of the spline's
  support); the others are exactly 0;
- the spline prefilter (:func:`prefilter_tiles`) solves each slice's interpolation problem
  along x1 on each tile column's runs of kept tiles widened by :data:`PREFILTER_RING` tile,
  then along x2 on each tile row's runs of those widened again (:func:`prefilter_regions`),
  with the dense engine's zero padding at each run's ends: the B-spline coefficients of data
  that vanish beyond the tiles decay like 0.27^k (cubic) or 0.43^k (quintic) with the
  distance k in nodes, so the ring bounds the difference to the full-slice prefilter at
  ``rho^16`` times the data of the border tiles (which hold together at most the
  threshold's mass). The bounding rectangles of the kept tiles (session 7) covered 0.8 of
  the nodes of case D's box from 5 t_p on, these runs 0.24-0.28 (D-F2, BENCHMARKS.md);
- ``Z`` (the filter kernel): first order, per (x1, x2) tile, the kernel's columns of the
  slices active on the tile and its rows they reach (entries above :data:`KERNEL_CUT` of
  the largest), one small product each (:func:`z_tiles`): the mask stays per slice;
  second order (4D), on the (i1, i2) columns of the tiles active in any slice, in place
  (tasks of 128 of those columns, each gathered into a contiguous tile:
  :func:`gearpi.pi.kernel2d.band_product`); white noise (2D), on the x1 rows of the active
  tiles;
- clipping, tile masses and marginals run over the masked tiles only.

Dense storage, active-set compute: memory is that of the dense engine (under 2 GiB for the
paper's grids); the work per step scales with the active nodes. Every kernel works per
slice or per (slice, tile row) with results reduced in a fixed order, so the result does not
depend on the thread count.

numba's on-disk cache keys these kernels on this file only (the caveat of
:mod:`gearpi.pi.pullback`): :func:`pullback_active` inlines the spline and RK4 kernels of
:mod:`.spline`, :mod:`.pullback` and :mod:`gearpi.model`, so a change to those bumps
:data:`INLINED_KERNELS_REVISION` here as well as ``SPLINE_KERNELS_REVISION`` there.
"""

from __future__ import annotations

import math
import time

import numba as nb
import numpy as np

from ..model.gear import backlash
from .pullback import departures
from .spline import PAD, PAD_LO, spline_cells, spline_gather

#: bumped with every change to the kernels :func:`pullback_active` inlines (module docstring)
INLINED_KERNELS_REVISION = 4
#: tile edge in nodes (x1 and x2)
TILE = 16
#: nodes beyond the spline's support where the destination of a pullback can still read a
#: coefficient of the kept tiles: the quintic B-spline reads cells j-2 .. j+3
EVAL_HALO = 3
#: slack on one step's displacement bounds (:func:`forward_tiles`): RK4's stages sample the
#: drift off the path by O(dt^2), the bounds are first order in the path's motion
REACH_SAFETY = 1.25
#: nodes around the holding tiles that are kept: 1 keeps the ring of adjacent tiles (the
#: neighbour halo of GBEES-like active-cell solvers)
KEEP_RING = 1
#: tiles of zero data around a slice's kept tiles in its prefilter passes (along x1, then
#: along x2): the coefficients of data that vanish beyond them decay like rho^k with the
#: distance k in nodes (cubic rho = 0.268, quintic 0.431), so cutting the passes TILE = 16
#: nodes beyond changes the coefficients by rho^16 (7e-10, 1.4e-6) times the data at the
#: kept set's border, the ring tiles, which hold together at most the threshold's mass
PREFILTER_RING = 1


# -- masks ------------------------------------------------------------------------------------
def n_tiles(n: int) -> int:
    """Tiles of :data:`TILE` nodes covering an axis of ``n`` nodes (the last one partial).

    Parameters
    ----------
    n : int
        Nodes on the axis.

    Returns
    -------
    int
        ``ceil(n / TILE)``.
    """
    return (n + TILE - 1) // TILE


def geometry(a1, a2) -> np.ndarray:
    """``(x1min, h1, n1, x2min, h2, n2)`` of a box ``(x1 axis, x2 axis)`` for :func:`dilate`.

    Parameters
    ----------
    a1 : Axis
        The box's x1 axis.
    a2 : Axis
        The box's x2 axis.

    Returns
    -------
    numpy.ndarray
        Shape (6,), float: the minimum, spacing and node count of each axis (model units).
    """
    return np.array([a1.min, a1.h, a1.n, a2.min, a2.h, a2.n], dtype=float)


@nb.njit(cache=True, inline="always")
def _node_range(lo, hi, xmin, h, n, halo):
    """Node indices ``[i0, i1]`` of an axis (``xmin``, ``h``, ``n``) within ``halo`` nodes of
    the interval ``[lo, hi]``, clamped; ``i0 > i1`` when none."""
    i0 = math.floor((lo - xmin) / h) - halo
    i1 = math.ceil((hi - xmin) / h) + halo
    return max(i0, 0), min(i1, int(n) - 1)


@nb.njit(cache=True, parallel=True)
def dilate(src, gs, gd, T, r1, r2, halo, out):
    """``out[s, a, b]`` = some tile of ``src[s]`` (on the box ``gs``) lies within ``r1`` (x1)
    and ``r2`` (x2) of tile ``(a, b)`` of the box ``gd``, widened by ``halo`` nodes of ``gs``.

    ``src`` (S, B1s, B2s) bool, ``out`` (S, B1d, B2d) bool; ``gs``, ``gd`` from
    :func:`geometry`; ``T`` the tile edge in nodes; ``r1``, ``r2`` in model units. Exact for
    any two boxes (the adaptive box moves between steps) through per-slice 2D prefix counts
    of ``src``: O(tiles) per slice.

    Parameters
    ----------
    src : numpy.ndarray
        Shape (S, B1s, B2s), bool, the source tiles.
    gs : numpy.ndarray
        Shape (6,), the source box (:func:`geometry`).
    gd : numpy.ndarray
        Shape (6,), the destination box.
    T : int
        The tile edge in nodes.
    r1 : float
        The reach along x1 (units of half the backlash).
    r2 : float
        The reach along x2 (model units of x2).
    halo : int
        Nodes of ``gs`` added around the reach.
    out : numpy.ndarray
        Shape (S, B1d, B2d), bool, receives the destination tiles.
    """
    S, B1s, B2s = src.shape
    B1d, B2d = out.shape[1], out.shape[2]
    x1min, h1, n1, x2min, h2, n2 = gs[0], gs[1], gs[2], gs[3], gs[4], gs[5]
    y1min, k1, m1, y2min, k2, m2 = gd[0], gd[1], int(gd[2]), gd[3], gd[4], int(gd[5])
    # per destination tile row / column: the source tile range it reaches (same every slice)
    a_lo, a_hi = np.empty(B1d, np.int64), np.empty(B1d, np.int64)
    for a in range(B1d):
        lo = y1min + a * T * k1 - r1
        hi = y1min + (min((a + 1) * T, m1) - 1) * k1 + r1
        i0, i1 = _node_range(lo, hi, x1min, h1, n1, halo)
        a_lo[a], a_hi[a] = i0 // T, (i1 // T if i1 >= i0 else -1)
    b_lo, b_hi = np.empty(B2d, np.int64), np.empty(B2d, np.int64)
    for b in range(B2d):
        lo = y2min + b * T * k2 - r2
        hi = y2min + (min((b + 1) * T, m2) - 1) * k2 + r2
        j0, j1 = _node_range(lo, hi, x2min, h2, n2, halo)
        b_lo[b], b_hi[b] = j0 // T, (j1 // T if j1 >= j0 else -1)
    for s in nb.prange(S):
        c = np.zeros((B1s + 1, B2s + 1), np.int64)
        for a in range(B1s):
            for b in range(B2s):
                c[a + 1, b + 1] = (c[a, b + 1] + c[a + 1, b] - c[a, b]
                                   + (1 if src[s, a, b] else 0))
        for a in range(B1d):
            for b in range(B2d):
                u0, u1, v0, v1 = a_lo[a], a_hi[a], b_lo[b], b_hi[b]
                if u1 < u0 or v1 < v0:
                    out[s, a, b] = False
                else:
                    out[s, a, b] = (c[u1 + 1, v1 + 1] - c[u0, v1 + 1] - c[u1 + 1, v0]
                                    + c[u0, v0]) > 0


@nb.njit(cache=True, parallel=True)
def forward_tiles(src, gs, gd, T, dt, Lmin, Lmax, kmin, kmax, zeta2, bl, noise, halo, out):
    """``out[s]``: the tiles of the box ``gd`` that one gear step of length ``dt`` can carry
    mass of the tiles ``src[s]`` (on the box ``gs``) into, widened by ``halo`` nodes of
    ``gs`` (the spline's support) and the white noise's spread ``noise`` along x2.

    Per source tile, the drift ``(x2, L - zeta2 x2 - k f(x1))`` is bounded over the tile
    (``Lmin[s]``, ``Lmax[s]``: the slice's stage loadings; ``kmin``, ``kmax``: the step's
    stiffness; f monotone), plus what the path's own motion during the step adds (x2 moves
    by <= dt A, x1 by <= dt V, f has slope <= 1), the displacement interval widened by
    :data:`REACH_SAFETY`. A per-tile image: the uniform bound of :mod:`gearpi.pi.box` (the
    drift at the box's corners) reached 2-4 tiles around every tile in case D.

    Parameters
    ----------
    src : numpy.ndarray
        Shape (S, B1s, B2s), bool, the source tiles.
    gs : numpy.ndarray
        Shape (6,), the source box (:func:`geometry`).
    gd : numpy.ndarray
        Shape (6,), the destination box.
    T : int
        The tile edge in nodes.
    dt : float
        The gear step (model time).
    Lmin, Lmax : numpy.ndarray
        Shape (S,), the smallest and largest stage loading of each slice.
    kmin, kmax : float
        The smallest and largest stage stiffness of the step.
    zeta2 : float
        ``2 zeta``.
    bl : bool
        Whether the backlash is modelled.
    noise : float
        The white noise's spread along x2 over the step (0 with a filter).
    halo : int
        Nodes of ``gs`` added around the reach (the spline's support).
    out : numpy.ndarray
        Shape (S, B1d, B2d), bool, receives the destination tiles.
    """
    S, B1s, B2s = src.shape
    x1min, h1, n1, x2min, h2, n2 = gs[0], gs[1], int(gs[2]), gs[3], gs[4], int(gs[5])
    y1min, k1, m1, y2min, k2, m2 = gd[0], gd[1], gd[2], gd[3], gd[4], gd[5]
    widen = REACH_SAFETY - 1.0
    for s in nb.prange(S):
        out[s] = False
        for a in range(B1s):
            x1lo = x1min + a * T * h1
            x1hi = x1min + (min((a + 1) * T, n1) - 1) * h1
            flo, fhi = backlash(x1lo, bl), backlash(x1hi, bl)
            kf0 = min(kmin * flo, kmin * fhi, kmax * flo, kmax * fhi)
            kf1 = max(kmin * flo, kmin * fhi, kmax * flo, kmax * fhi)
            for b in range(B2s):
                if not src[s, a, b]:
                    continue
                x2lo = x2min + b * T * h2
                x2hi = x2min + (min((b + 1) * T, n2) - 1) * h2
                amin = Lmin[s] - zeta2 * x2hi - kf1
                amax = Lmax[s] - zeta2 * x2lo - kf0
                A = max(abs(amin), abs(amax))
                V = max(abs(x2lo), abs(x2hi)) + dt * A
                da = kmax * dt * V + zeta2 * dt * A
                d1lo, d1hi = dt * (x2lo - dt * (A + da)), dt * (x2hi + dt * (A + da))
                d2lo, d2hi = dt * (amin - da) - noise, dt * (amax + da) + noise
                w1 = widen * max(abs(d1lo), abs(d1hi)) + halo * h1
                w2 = widen * max(abs(d2lo), abs(d2hi)) + halo * h2
                i0, i1 = _node_range(x1lo + d1lo - w1, x1hi + d1hi + w1, y1min, k1, m1, 0)
                j0, j1 = _node_range(x2lo + d2lo - w2, x2hi + d2hi + w2, y2min, k2, m2, 0)
                if i1 < i0 or j1 < j0:
                    continue
                out[s, i0 // T:i1 // T + 1, j0 // T:j1 // T + 1] = True


def drop_cutoff(masses: np.ndarray, budget: float) -> float:
    """The largest tile mass ``c`` such that the tiles of mass <= ``c`` hold at most
    ``budget`` together (the smallest tiles first; -1 when even the smallest holds more):
    tiles above ``c`` are the holding ones. Sorting makes it independent of the order.

    Parameters
    ----------
    masses : numpy.ndarray
        Shape (k,), the tile masses.
    budget : float
        The most mass the dropped tiles may hold together (``threshold`` times the total).

    Returns
    -------
    float
        The cutoff ``c``; -1 when no tile may go.
    """
    m = np.sort(masses, kind="stable")
    k = int(np.searchsorted(np.cumsum(m), budget, side="right"))
    return float(m[k - 1]) if k > 0 else -1.0


def tile_nodes(mask: np.ndarray, n1: int, n2: int) -> int:
    """Nodes in the tiles of ``mask`` (S, B1, B2) (edge tiles are partial).

    Parameters
    ----------
    mask : numpy.ndarray
        Shape (S, B1, B2), bool, the tiles.
    n1, n2 : int
        Nodes along x1 and x2.

    Returns
    -------
    int
        The number of nodes in the masked tiles, over all slices.
    """
    t1 = np.minimum(TILE, n1 - TILE * np.arange(mask.shape[1]))
    t2 = np.minimum(TILE, n2 - TILE * np.arange(mask.shape[2]))
    return int(np.einsum("sab,a,b->", mask.astype(np.int64), t1, t2))


# -- the prefilter on tile regions ----------------------------------------------------------
def prefilter_regions(mask: np.ndarray, ring: int) -> tuple[np.ndarray, np.ndarray]:
    """The tiles of each slice's two prefilter passes: ``r1``, the tiles of ``mask`` (S, B1,
    B2) widened by ``ring`` tiles along x1 (the x1 pass's runs of tiles, per tile column);
    ``r2``, ``r1`` widened by ``ring`` tiles along x2 (the x2 pass's, per tile row).

    Parameters
    ----------
    mask : numpy.ndarray
        Shape (S, B1, B2), bool, the tiles where the data may be nonzero.
    ring : int
        Tiles of zero data added on each side, along each axis.

    Returns
    -------
    r1 : numpy.ndarray
        Shape (S, B1, B2), bool, the x1 pass's tiles.
    r2 : numpy.ndarray
        Shape (S, B1, B2), bool, the x2 pass's tiles (a superset of ``r1``).
    """
    r1 = mask.copy()
    for k in range(1, ring + 1):
        r1[:, k:] |= mask[:, :-k]
        r1[:, :-k] |= mask[:, k:]
    r2 = r1.copy()
    for k in range(1, ring + 1):
        r2[:, :, k:] |= r1[:, :, :-k]
        r2[:, :, :-k] |= r1[:, :, k:]
    return r1, r2


@nb.njit(cache=True)
def _prefilter_region(p, c, f1, f2, r1, r2, R1, R2, old):
    """:func:`gearpi.pi.spline._prefilter_one` of the slice ``p`` (n1, n2) on its tiles:
    along x1 on each tile column's runs of ``R1`` (B1, B2) tiles, then along x2 on each tile
    row's runs of ``R2``, each run one interpolation problem with the engine's zero padding
    at its ends (the LU factors of a size-m system are the leading m columns of ``f1``,
    ``f2``: no pivoting). The coefficients ``c`` of the tiles of ``old`` or ``R2`` and not
    ``R1`` are zeroed first, so both passes read zeros beyond their runs and ``c`` is zero
    outside ``R2`` after."""
    n1, n2 = p.shape
    B1, B2 = R1.shape
    T = TILE
    o = PAD_LO
    for a in range(B1):
        for b in range(B2):
            if (old[a, b] or R2[a, b]) and not R1[a, b]:
                c[o + a * T:o + min((a + 1) * T, n1), o + b * T:o + min((b + 1) * T, n2)] = 0.0
    # the first node of the x1 run each R1 tile is in (-1: not in R1)
    start = np.full((B1, B2), -1, np.int64)
    for b in range(B2):
        for a in range(B1):
            if R1[a, b]:
                start[a, b] = start[a - 1, b] if a > 0 and R1[a - 1, b] else a * T
    # along x1, row by row, vectorised over each tile's columns (zeros before and after a run:
    # the rows beyond it are not in R1, so zeroed above, or the padding)
    for i in range(n1):
        a = i // T
        R = o + i
        ci, cm1, cm2 = c[R], c[R - 1], c[R - 2]
        pi = p[i]
        for b in range(B2):
            st = start[a, b]
            if st < 0:
                continue
            k = i - st
            l1, l2 = f1[0, k], f1[1, k]
            for j in range(b * T, min((b + 1) * T, n2)):
                ci[o + j] = pi[j] - l1 * cm1[o + j] - l2 * cm2[o + j]
    for i in range(n1 - 1, -1, -1):
        a = i // T
        R = o + i
        ci, cp1, cp2 = c[R], c[R + 1], c[R + 2]
        for b in range(B2):
            st = start[a, b]
            if st < 0:
                continue
            k = i - st
            u1, u2, ru = f1[3, k], f1[4, k], r1[k]
            for j in range(b * T, min((b + 1) * T, n2)):
                ci[o + j] = (ci[o + j] - u1 * cp1[o + j] - u2 * cp2[o + j]) * ru
    # along x2: each tile row's rows side by side on flat unsigned indices (the dense
    # prefilter's interleaving), over the runs of R2 tiles in the row
    cf = c.reshape(-1)
    w = c.shape[1]
    one, two = np.uint64(1), np.uint64(2)
    for a in range(B1):
        i0, i1 = a * T, min((a + 1) * T, n1)
        b = 0
        while b < B2:
            if not R2[a, b]:
                b += 1
                continue
            e = b
            while e < B2 and R2[a, e]:
                e += 1
            j0 = b * T
            m2 = min(e * T, n2) - j0
            for j in range(m2):
                l1, l2 = f2[0, j], f2[1, j]
                for i in range(i0, i1):
                    k = np.uint64((o + i) * w + o + j0 + j)
                    cf[k] = cf[k] - l1 * cf[k - one] - l2 * cf[k - two]
            for j in range(m2 - 1, -1, -1):
                u1, u2, ru = f2[3, j], f2[4, j], r2[j]
                for i in range(i0, i1):
                    k = np.uint64((o + i) * w + o + j0 + j)
                    cf[k] = (cf[k] - u1 * cf[k + one] - u2 * cf[k + two]) * ru
            b = e


@nb.njit(cache=True, parallel=True)
def prefilter_tiles(p, coef, f1, f2, R1, R2, old):
    """Spline coefficients of every slice on its tile regions ``R1``, ``R2``
    (:func:`prefilter_regions`); ``old`` (S, B1, B2) the tiles where ``coef`` may be nonzero
    before (the last call's ``R2``), so ``coef`` is zero outside ``R2`` after. Parallel over
    slices.

    Parameters
    ----------
    p : numpy.ndarray
        Shape (S, n1, n2), the density's slices, zero outside the tiles of ``R1``.
    coef : numpy.ndarray
        Shape (S, n1 + PAD, n2 + PAD), the padded coefficients; updated.
    f1 : numpy.ndarray
        Shape (5, n1), the x1 LU factors (:func:`gearpi.pi.spline.band_factors`).
    f2 : numpy.ndarray
        Shape (5, n2), the x2 LU factors.
    R1 : numpy.ndarray
        Shape (S, B1, B2), bool, the x1 pass's tiles.
    R2 : numpy.ndarray
        Shape (S, B1, B2), bool, the x2 pass's tiles (a superset of ``R1``).
    old : numpy.ndarray
        Shape (S, B1, B2), bool, the tiles where ``coef`` may be nonzero before.
    """
    r1, r2 = 1.0 / f1[2], 1.0 / f2[2]
    for s in nb.prange(p.shape[0]):
        _prefilter_region(p[s], coef[s], f1, f2, r1, r2, R1[s], R2[s], old[s])


# -- the pullback on tiles ---------------------------------------------------------------------
@nb.njit(cache=True, parallel=True)
def pullback_active(coef, q, src, dst, t, dt, fs, Lb, kb, Lf, kf, gp, jac, mode, order,
                    cmask, zmask):
    """:func:`gearpi.pi.pullback.pullback` on the destination tiles ``cmask`` (S, B1, B2)
    only (runs of adjacent tiles of a row as one segment, the same per-node arithmetic);
    tiles in ``zmask`` and not in ``cmask`` are set to 0, the rest of ``q`` is left as it is
    (the caller's mask says it is 0). Parallel over (slice, tile row).

    Parameters
    ----------
    coef : numpy.ndarray
        Shape (S, n1 + PAD, n2 + PAD), the padded spline coefficients of ``p``.
    q : numpy.ndarray
        Shape (S, m1, m2), receives the pulled-back density on ``cmask``.
    src : numpy.ndarray
        Shape (4,), ``(x1min, h1, x2min, h2)`` of ``p``'s nodes.
    dst : numpy.ndarray
        Shape (4,), ``(y1min, k1, y2min, k2)`` of ``q``'s nodes.
    t : float
        The start of the step (model time).
    dt : float
        The step (model time), > 0.
    fs : numpy.ndarray
        Shape (S,), the frozen ``F_s`` of each slice.
    Lb, kb : numpy.ndarray
        The backward step's stage loadings (S, 4) or (S, 4 m) and stiffness (4,) or (4 m,).
    Lf, kf : numpy.ndarray
        The forward step's (read by ``"newton"`` only).
    gp : GearParams
        The model's numbers (:meth:`gearpi.model.gear.GearModel.params`).
    jac : float
        The Jacobian factor on every value, ``exp(2 zeta dt)``.
    mode : int
        The pullback mode, an index into :data:`gearpi.pi.pullback.MODES`.
    order : int
        The spline's degree, 3 or 5.
    cmask : numpy.ndarray
        Shape (S, B1, B2), bool, the destination tiles to compute.
    zmask : numpy.ndarray
        Shape (S, B1, B2), bool, the tiles of ``q`` that may be nonzero (zeroed if not
        computed).
    """
    S, m1, m2 = q.shape
    n1, n2 = coef.shape[1] - PAD, coef.shape[2] - PAD
    w = coef.shape[2]
    bl = gp.backlash
    x1min, h1, x2min, h2 = src[0], src[1], src[2], src[3]
    y1min, k1, y2min, k2 = dst[0], dst[1], dst[2], dst[3]
    ih1, ih2 = 1.0 / h1, 1.0 / h2
    zeta2 = 2.0 * gp.zeta
    B1, B2 = cmask.shape[1], cmask.shape[2]
    T = TILE
    sub = Lb.shape[1] > 4  # X(dt) in sub-steps: the constants of stage_constants_chain
    for task in nb.prange(S * B1):
        s = task // B1
        a = task % B1
        r_lo, r_hi = a * T, min((a + 1) * T, m1)
        u1, u2 = np.empty(m2), np.empty(m2)
        off = np.empty(m2, np.uint64)
        wa, wb = np.empty((6, m2)), np.empty((6, m2))
        lb = Lb[s]
        lf = Lf[s]
        b = 0
        while b < B2:
            if not cmask[s, a, b]:
                if zmask[s, a, b]:
                    q[s, r_lo:r_hi, b * T:min((b + 1) * T, m2)] = 0.0
                b += 1
                continue
            e = b
            while e < B2 and cmask[s, a, e]:
                e += 1
            j0, j1 = b * T, min(e * T, m2)
            L = j1 - j0
            for i1 in range(r_lo, r_hi):
                departures(y1min + i1 * k1, y2min, k2, j0, L, t, dt, lb, kb, lf, kf, fs[s],
                           gp, zeta2, bl, mode, sub, x1min, ih1, x2min, ih2, u1, u2)
                spline_cells(u1[:L], u2[:L], n1, n2, w, order, jac, off, wa, wb)
                spline_gather(coef[s].reshape(-1), w, order, off, wa, wb, q[s, i1, j0:j1])
            b = e


# -- Z on tiles -----------------------------------------------------------------------------
#: kernel entries below this fraction of the largest are not applied (first-order filter):
#: what they would move is below 1e-18 of a column's mass, under double rounding of the sum
KERNEL_CUT = 1e-18


def kernel_band(K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per source slice j, the first and last target slice ``(lo[j], hi[j])`` where
    ``|K[:, j]| > KERNEL_CUT max|K|`` (int64 (S,) each).

    Parameters
    ----------
    K : numpy.ndarray
        Shape (S, S), the first-order filter's kernel on node values.

    Returns
    -------
    lo : numpy.ndarray
        Shape (S,), int64, the first target slice of each column (0 for an empty column).
    hi : numpy.ndarray
        Shape (S,), int64, the last (-1 for an empty column).
    """
    big = np.abs(K) > KERNEL_CUT * np.abs(K).max()
    S = K.shape[0]
    lo = np.where(big.any(axis=0), big.argmax(axis=0), 0)
    hi = np.where(big.any(axis=0), S - 1 - big[::-1].argmax(axis=0), -1)
    return lo.astype(np.int64), hi.astype(np.int64)


@nb.njit(cache=True, parallel=True)
def z_tiles(K, olo, ohi, p, q, pm, qm, newm, w1, w2, tsm):
    """``q[:, tile] = K[rows, cols] @ p[cols, tile]`` per (x1, x2) tile: ``cols`` the range
    of the slices active on the tile in ``pm``, ``rows`` the targets their kernel columns
    reach (``olo``, ``ohi``: :func:`kernel_band`). ``newm`` (S, B1, B2) receives the
    targets; tiles of ``q`` in ``qm`` and not targets are zeroed; ``tsm[s, a, b]`` the
    tile's trapezoid mass in slice s before (for the face bookkeeping). One small BLAS
    product per tile (single-threaded BLAS inside the engine: the same bits for any thread
    count).

    Parameters
    ----------
    K : numpy.ndarray
        Shape (S, S), the kernel on node values.
    olo, ohi : numpy.ndarray
        Shape (S,), int64, each column's target range (:func:`kernel_band`).
    p : numpy.ndarray
        Shape (S, n1, n2), the source density.
    q : numpy.ndarray
        Shape (S, n1, n2), receives the result on the target tiles.
    pm : numpy.ndarray
        Shape (S, B1, B2), bool, the tiles where ``p`` may be nonzero.
    qm : numpy.ndarray
        Shape (S, B1, B2), bool, the tiles where ``q`` may be nonzero before.
    newm : numpy.ndarray
        Shape (S, B1, B2), bool, receives the target tiles.
    w1 : numpy.ndarray
        Shape (n1,), the x1 trapezoid weights.
    w2 : numpy.ndarray
        Shape (n2,), the x2 trapezoid weights.
    tsm : numpy.ndarray
        Shape (S, B1, B2), receives the (x1, x2) mass of each tile of ``p`` per slice.
    """
    S, n1, n2 = p.shape
    B1, B2 = pm.shape[1], pm.shape[2]
    T = TILE
    for task in nb.prange(B1 * B2):
        a = task // B2
        b = task % B2
        r0, r1 = a * T, min((a + 1) * T, n1)
        c0, c1 = b * T, min((b + 1) * T, n2)
        lo, hi = S, -1
        for s in range(S):
            tsm[s, a, b] = 0.0
            if pm[s, a, b]:
                lo = min(lo, s)
                hi = max(hi, s)
        if hi < lo:
            for s in range(S):
                newm[s, a, b] = False
                if qm[s, a, b]:
                    q[s, r0:r1, c0:c1] = 0.0
            continue
        t_lo, t_hi = S, -1
        for s in range(lo, hi + 1):
            if olo[s] <= ohi[s]:
                t_lo = min(t_lo, olo[s])
                t_hi = max(t_hi, ohi[s])
        nt = (r1 - r0) * (c1 - c0)
        X = np.empty((hi - lo + 1, nt))
        for s in range(lo, hi + 1):
            k = 0
            m = 0.0
            for i in range(r0, r1):
                acc = 0.0
                for j in range(c0, c1):
                    v = p[s, i, j]
                    X[s - lo, k] = v
                    acc += w2[j] * v
                    k += 1
                m += w1[i] * acc
            tsm[s, a, b] = m
        if t_hi < t_lo:  # nothing reaches a slice (an empty kernel): all zero
            t_lo, t_hi = lo, lo - 1
        Ks = np.ascontiguousarray(K[t_lo:t_hi + 1, lo:hi + 1])
        Y = np.dot(Ks, X) if t_hi >= t_lo else np.zeros((0, nt))
        for s in range(S):
            inside = t_lo <= s <= t_hi
            newm[s, a, b] = inside
            if inside:
                k = 0
                for i in range(r0, r1):
                    for j in range(c0, c1):
                        q[s, i, j] = Y[s - t_lo, k]
                        k += 1
            elif qm[s, a, b]:
                q[s, r0:r1, c0:c1] = 0.0


# -- tile reductions ----------------------------------------------------------------------
@nb.njit(cache=True, parallel=True)
def clip_tiles(p, mask, w1, w2, wz, tm, tneg, tcnt, rs, cs):
    """Clip the negatives of ``p`` on the tiles of ``mask`` (S, B1, B2); per tile its mass
    after clipping ``tm``, the clipped mass ``tneg`` (>= 0) and count ``tcnt``, and its
    partial marginals after clipping, ``rs`` (the x2 trapezoid sum of each of its rows) and
    ``cs`` (the x1 sum of each of its columns) (``tm``, ``tneg``, ``tcnt`` 0 off the mask,
    ``rs``, ``cs`` not written there). Strict IEEE, per tile: the same for any thread
    count.

    Parameters
    ----------
    p : numpy.ndarray
        Shape (S, n1, n2), the density; clipped in place on ``mask``.
    mask : numpy.ndarray
        Shape (S, B1, B2), bool, the tiles.
    w1 : numpy.ndarray
        Shape (n1,), the x1 trapezoid weights.
    w2 : numpy.ndarray
        Shape (n2,), the x2 trapezoid weights.
    wz : numpy.ndarray
        Shape (S,), the slices' filter-axis weights.
    tm : numpy.ndarray
        Shape (S, B1, B2), receives the tile masses after clipping.
    tneg : numpy.ndarray
        Shape (S, B1, B2), receives the clipped masses (>= 0).
    tcnt : numpy.ndarray
        Shape (S, B1, B2), int64, receives the clipped node counts.
    rs : numpy.ndarray
        Shape (S, B1, B2, TILE), receives each masked tile's row sums ``sum_j w2_j p_ij``
        (0 past the last node).
    cs : numpy.ndarray
        Shape (S, B1, B2, TILE), receives each masked tile's column sums
        ``sum_i w1_i p_ij`` (0 past the last node).
    """
    S, n1, n2 = p.shape
    B1, B2 = mask.shape[1], mask.shape[2]
    T = TILE
    for task in nb.prange(S * B1):
        s = task // B1
        a = task % B1
        for b in range(B2):
            if not mask[s, a, b]:
                tm[s, a, b], tneg[s, a, b], tcnt[s, a, b] = 0.0, 0.0, 0
                continue
            rs[s, a, b, :] = 0.0
            cs[s, a, b, :] = 0.0
            m, g, k = 0.0, 0.0, 0
            col = cs[s, a, b]
            for i in range(a * T, min((a + 1) * T, n1)):
                row = p[s, i]
                acc, nacc = 0.0, 0.0
                for j in range(b * T, min((b + 1) * T, n2)):
                    v = row[j]
                    if v < 0.0:
                        nacc += w2[j] * v
                        k += 1
                        row[j] = 0.0
                    else:
                        acc += w2[j] * v
                        col[j - b * T] += w1[i] * v
                rs[s, a, b, i - a * T] = acc
                m += w1[i] * acc
                g += w1[i] * nacc
            tm[s, a, b], tneg[s, a, b], tcnt[s, a, b] = wz[s] * m, -wz[s] * g, k


@nb.njit(cache=True, parallel=True)
def marginals_from_sums(rs, cs, mask, wz, factor, m1, part2):
    """The x1 marginal ``m1`` (n1,) and per tile row partial x2 marginals ``part2`` (B1, n2)
    of the density ``factor`` times the one whose tile sums :func:`clip_tiles` gave
    (``rs``, ``cs``), over the tiles of ``mask`` (``m2 = part2.sum(0)``, in a fixed order):
    :func:`marginals_tiles` without a pass over the density.

    Parameters
    ----------
    rs, cs : numpy.ndarray
        Shape (S, B1, B2, TILE), the tiles' row and column sums (:func:`clip_tiles`).
    mask : numpy.ndarray
        Shape (S, B1, B2), bool, the tiles (within the mask of that clipping).
    wz : numpy.ndarray
        Shape (S,), the slices' filter-axis weights.
    factor : float
        The factor on the density since the sums.
    m1 : numpy.ndarray
        Shape (n1,), receives the x1 marginal.
    part2 : numpy.ndarray
        Shape (B1, n2), receives the partial x2 marginals.
    """
    S, B1, B2, T = rs.shape
    n1, n2 = m1.shape[0], part2.shape[1]
    for a in nb.prange(B1):
        r = np.zeros(T)
        part2[a, :] = 0.0
        for s in range(S):
            for b in range(B2):
                if not mask[s, a, b]:
                    continue
                for k in range(T):
                    r[k] += wz[s] * rs[s, a, b, k]
                for k in range(min(T, n2 - b * T)):
                    part2[a, b * T + k] += wz[s] * cs[s, a, b, k]
        for k in range(min(T, n1 - a * T)):
            m1[a * T + k] = factor * r[k]
        for j in range(n2):
            part2[a, j] *= factor


@nb.njit(cache=True, parallel=True)
def scale_tiles(p, keep, drop, factor):
    """``p *= factor`` on the tiles of ``keep``; 0 on those of ``drop`` (S, B1, B2).

    Parameters
    ----------
    p : numpy.ndarray
        Shape (S, n1, n2), the density; scaled in place.
    keep : numpy.ndarray
        Shape (S, B1, B2), bool, the tiles scaled.
    drop : numpy.ndarray
        Shape (S, B1, B2), bool, the tiles zeroed (where not in ``keep``).
    factor : float
        The factor.
    """
    S, n1, n2 = p.shape
    B1, B2 = keep.shape[1], keep.shape[2]
    T = TILE
    for task in nb.prange(S * B1):
        s = task // B1
        a = task % B1
        for b in range(B2):
            if keep[s, a, b] or drop[s, a, b]:
                f = factor if keep[s, a, b] else 0.0
                for i in range(a * T, min((a + 1) * T, n1)):
                    for j in range(b * T, min((b + 1) * T, n2)):
                        p[s, i, j] *= f


@nb.njit(cache=True, parallel=True)
def marginals_tiles(p, mask, wz, w1, w2, m1, part2):
    """x1 marginal ``m1`` (n1,) and per tile row partial x2 marginals ``part2`` (B1, n2) of
    ``p`` over the tiles of ``mask`` (``m2 = part2.sum(0)``, in a fixed order).

    Parameters
    ----------
    p : numpy.ndarray
        Shape (S, n1, n2), the density.
    mask : numpy.ndarray
        Shape (S, B1, B2), bool, the tiles.
    wz : numpy.ndarray
        Shape (S,), the slices' filter-axis weights.
    w1 : numpy.ndarray
        Shape (n1,), the x1 trapezoid weights.
    w2 : numpy.ndarray
        Shape (n2,), the x2 trapezoid weights.
    m1 : numpy.ndarray
        Shape (n1,), receives the x1 marginal.
    part2 : numpy.ndarray
        Shape (B1, n2), receives the partial x2 marginals.
    """
    S, n1, n2 = p.shape
    B1, B2 = mask.shape[1], mask.shape[2]
    T = TILE
    for a in nb.prange(B1):
        part2[a, :] = 0.0
        for i in range(a * T, min((a + 1) * T, n1)):
            m1[i] = 0.0
        for s in range(S):
            for b in range(B2):
                if not mask[s, a, b]:
                    continue
                for i in range(a * T, min((a + 1) * T, n1)):
                    row = p[s, i]
                    acc = 0.0
                    for j in range(b * T, min((b + 1) * T, n2)):
                        acc += w2[j] * row[j]
                        part2[a, j] += wz[s] * w1[i] * row[j]
                    m1[i] += wz[s] * acc


def _spec(box) -> np.ndarray:
    """``(x1min, h1, x2min, h2)`` of a box (:func:`gearpi.pi.solver.box_spec`)."""
    return np.array([box[0].min, box[0].h, box[1].min, box[1].h])


# -- the engine's state ---------------------------------------------------------------------
class ActiveSet:
    """The tile masks of one PI run (:class:`gearpi.pi.solver.PIEngine` with ``[pi]
    active_threshold``) and the active versions of its operators.

    ``pm`` (S, B1, B2): tiles where the density ``p`` may be nonzero (part of a checkpoint);
    ``qm``: the same for the engine's second buffer ``q``; ``creg`` (S, B1, B2): the
    prefilter's tiles of the last step (its coefficients are zero outside them); ``nodes``: nodes
    the last gear step computed."""

    def __init__(self, eng, threshold: float):
        S, n1, n2 = eng.p.shape
        self.threshold = float(threshold)
        self.n1, self.n2 = n1, n2
        shape = (S, n_tiles(n1), n_tiles(n2))
        self.pm = np.ones(shape, bool)
        self.qm = np.ones(shape, bool)
        self.none = np.zeros(shape, bool)
        self.creg = np.zeros(shape, bool)  # the coefficients start zero
        #: the tiles' row and column sums of the last clipping (clip_tiles), and the factor
        #: p was scaled by since (None once p changes otherwise): :meth:`marginals` reads
        #: them, when a run needs marginals, instead of a pass over p
        self.rs, self.cs = np.empty((*shape, TILE)), np.empty((*shape, TILE))
        self.sums_factor = None
        self.nodes = tile_nodes(self.pm, n1, n2)
        self.white = eng.flt.n_states == 0
        self.band = None  # (kernel, lo, hi) of the last first-order Z
        #: seconds in the gear step's parts (diagnostics: benchmarks/bench_active.py)
        self.timing = {"masks": 0.0, "prefilter": 0.0, "pullback": 0.0}

    def restored(self, mask: np.ndarray) -> None:
        """Back to a checkpoint's mask ``pm``: the other buffer and the coefficients are
        treated as dirty everywhere (zeroed where not computed: no value changes).

        Parameters
        ----------
        mask : numpy.ndarray
            Shape (S, B1, B2), bool, the checkpoint's ``pm``.
        """
        self.pm = np.ascontiguousarray(mask, dtype=bool)
        self.qm = np.ones_like(self.pm)
        self.sums_factor = None
        self.creg = np.ones_like(self.pm)

    def x_step(self, eng, t, dt, Lb, kb, Lf, kf, old, new) -> None:
        """Prefilter on the tile regions and pull back the destination tiles within one step's
        reach of ``pm``, from ``eng.p`` into ``eng.q`` (the caller swaps them).

        Parameters
        ----------
        eng : PIEngine
            The engine (:class:`gearpi.pi.solver.PIEngine`).
        t : float
            The start of the step (model time).
        dt : float
            The gear step (model time).
        Lb, kb : numpy.ndarray
            The backward step's stage loadings (S, 4) and stiffness (4,)
            (:func:`gearpi.pi.pullback.step_constants`).
        Lf, kf : numpy.ndarray
            The forward step's.
        old : tuple of Axis
            The (x1, x2) box of ``eng.p``.
        new : tuple of Axis
            The (x1, x2) box of ``eng.q``.
        """
        noise = 0.0
        if self.white:
            from ..model.gear import white_noise_variance
            from .box import NOISE_STDS

            noise = NOISE_STDS * math.sqrt(max(white_noise_variance(t, dt, eng.gp), 0.0))
        t0 = time.perf_counter()
        self.sums_factor = None
        cm = np.empty(self.pm.shape, bool)
        forward_tiles(self.pm, geometry(*old), geometry(*new), TILE, dt, Lf.min(axis=1),
                      Lf.max(axis=1), float(kf.min()), float(kf.max()), 2.0 * eng.gp.zeta,
                      eng.gp.backlash, noise, EVAL_HALO, cm)
        r1, r2 = prefilter_regions(self.pm, PREFILTER_RING)
        t1 = time.perf_counter()
        prefilter_tiles(eng.p, eng.coef, eng.f1, eng.f2, r1, r2, self.creg)
        self.creg = r2
        t2 = time.perf_counter()
        pullback_active(eng.coef, eng.q, _spec(old), _spec(new), t, dt, eng.fs, Lb, kb,
                        Lf, kf, eng.gp, math.exp(2.0 * eng.gp.zeta * dt), eng.mode, eng.order,
                        cm, self.qm)
        self.pm, self.qm = cm, self.pm
        self.nodes = tile_nodes(cm, self.n1, self.n2)
        t3 = time.perf_counter()
        for key, dt_ in (("masks", t1 - t0), ("prefilter", t2 - t1), ("pullback", t3 - t2)):
            self.timing[key] += dt_

    def z_step(self, eng, t, h) -> dict:
        """``Z(h)`` from ``eng.p`` into ``eng.q`` on the (i1, i2) columns of the tiles active
        in any slice (white noise: on the x1 rows of the active tiles, the kernel spreading
        along x2); returns the losses.

        Parameters
        ----------
        eng : PIEngine
            The engine (:class:`gearpi.pi.solver.PIEngine`).
        t : float
            The time (model time).
        h : float
            The half step (model time).

        Returns
        -------
        dict
            Face -> probability lost in the step: ``"x3_lo"``, ``"x3_hi"`` (first-order
            filter), ``"x3x4"`` (second order), ``"x2_lo"``, ``"x2_hi"`` (white noise).
        """
        S = eng.p.shape[0]
        self.sums_factor = None
        if self.white:
            rows = self.pm.any(axis=2)  # (1, B1)
            losses = eng.zop.apply(t, h, eng.p, eng.q, None)
            new = np.broadcast_to(rows[:, :, None], self.pm.shape).copy()
        elif eng.flt.n_states == 1:  # banded in the filter slices: per tile
            k = eng.zop.kernel(h)
            if self.band is None or self.band[0] is not k:
                self.band = (k, *kernel_band(k.K))
            new = np.empty_like(self.pm)
            tsm = np.empty(self.pm.shape)
            z_tiles(k.K, self.band[1], self.band[2], eng.p, eng.q, self.pm, self.qm, new,
                    eng.red.w["x1"], eng.red.w["x2"], tsm)
            sm = tsm.sum(axis=(1, 2))
            losses = {"x3_lo": float(k.lo @ sm), "x3_hi": float(k.hi @ sm)}
        else:  # 4D: the columns active in any slice, in place
            cols = self.pm.any(axis=0)
            node = np.repeat(np.repeat(cols, TILE, 0), TILE, 1)[:self.n1, :self.n2]
            idx = np.flatnonzero(node)
            new = np.broadcast_to(cols[None], self.pm.shape).copy()
            scale_tiles(eng.q, self.none, self.qm & ~new, 0.0)
            # p is 0 outside the active columns: its slice masses over their flat range
            part = slice(int(idx[0]), int(idx[-1]) + 1) if idx.size else slice(0, 0)
            sm = eng.p.reshape(S, -1)[:, part] @ eng.red.w12[part]
            losses = eng.zop.apply(t, h, eng.p, eng.q, sm, idx.astype(np.int64, copy=False))
        self.pm, self.qm = new, self.pm
        return losses

    def finish(self, eng) -> tuple[float, float, int, float, np.ndarray]:
        """Clip the negatives on ``pm`` (not with ``[first_passage]``), find the holding tiles
        (:func:`drop_cutoff`) and the kept ones (holding, and their ring of adjacent
        tiles); returns ``(mass after clipping, clipped mass, clipped nodes, dropped mass,
        tile masses)``. The caller then calls :meth:`scale`.

        Parameters
        ----------
        eng : PIEngine
            The engine (:class:`gearpi.pi.solver.PIEngine`).

        Returns
        -------
        tuple
            ``(mass, clipped, count, dropped, tile_masses)``: the mass after clipping (with
            ``[first_passage]``: unclipped, clipped and count 0), the clipped mass, the
            clipped nodes, the mass of the dropped tiles, and the tile masses (S, B1, B2).
        """
        p = eng.p
        tm, tneg = np.empty(self.pm.shape), np.empty(self.pm.shape)
        tcnt = np.empty(self.pm.shape, np.int64)
        w = eng.red.w
        if eng.fp is None:
            clip_tiles(p, self.pm, w["x1"], w["x2"], eng.red.wz, tm, tneg, tcnt, self.rs,
                       self.cs)
        else:  # [first_passage]: no clipping, as the dense engine (PIEngine.finish_step)
            clip_tiles(p.copy(), self.pm, w["x1"], w["x2"], eng.red.wz, tm, tneg, tcnt,
                       self.rs, self.cs)
            tm -= tneg
            tneg[...], tcnt[...] = 0.0, 0
        m_raw = float(tm.sum())
        holding = tm > drop_cutoff(tm[self.pm], self.threshold * m_raw)
        keep = np.empty_like(holding)
        g = geometry(*eng.box)
        dilate(holding, g, g, TILE, 0.0, 0.0, KEEP_RING, keep)
        keep &= self.pm
        self.drop = self.pm & ~keep
        self.pm = keep
        return m_raw, float(tneg.sum()), int(tcnt.sum()), float(tm[self.drop].sum()), tm

    def scale(self, eng, factor: float) -> None:
        """``p *= factor`` on the kept tiles, 0 on the dropped ones (:meth:`finish`).

        Parameters
        ----------
        eng : PIEngine
            The engine (:class:`gearpi.pi.solver.PIEngine`).
        factor : float
            The factor (the engine's renormalisation).
        """
        scale_tiles(eng.p, self.pm, self.drop, factor)
        # the clipping's tile sums times factor are p's (with [first_passage] they are of a
        # clipped copy, not of p)
        self.sums_factor = factor if eng.fp is None else None

    def zero_dropped(self, eng) -> None:
        """``p = 0`` on the tiles :meth:`finish` dropped, the kept ones untouched.

        Parameters
        ----------
        eng : PIEngine
            The engine (:class:`gearpi.pi.solver.PIEngine`).
        """
        scale_tiles(eng.p, self.none, self.drop, 0.0)
        self.sums_factor = None

    def marginals(self, eng) -> tuple[np.ndarray, np.ndarray]:
        """The (x1, x2) marginals of ``eng.p`` on its box's nodes, from the active tiles.

        Parameters
        ----------
        eng : PIEngine
            The engine (:class:`gearpi.pi.solver.PIEngine`).

        Returns
        -------
        m1 : numpy.ndarray
            Shape (n1,), the x1 marginal.
        m2 : numpy.ndarray
            Shape (n2,), the x2 marginal.
        """
        m1 = np.empty(self.n1)
        part = np.empty((self.pm.shape[1], self.n2))
        if self.sums_factor is not None:  # from the last clipping's tile sums (scale)
            marginals_from_sums(self.rs, self.cs, self.pm, eng.red.wz, self.sums_factor, m1,
                                part)
        else:
            marginals_tiles(eng.p, self.pm, eng.red.wz, eng.red.w["x1"], eng.red.w["x2"],
                            m1, part)
        return m1, part.sum(axis=0)
