"""The path integration engine: evolve the response PDF on the grid (paper eqs. 15-21).

The density is stored as slices over the filter nodes: ``p[s, i1, i2]`` (S, n1, n2) with
``S = 1`` (white noise, 2D), ``n3`` (first-order filter, 3D) or ``n3 * n4`` (second order, 4D;
slice ``s = i3 * n4 + i4``). One step of the chain (:mod:`gearpi.model.sde`),
``Z(dt/2) X(dt) Z(dt/2)``, is applied to it as

- ``X(dt)``: per slice, prefilter the cubic spline (:mod:`.spline`) and pull the (x1, x2) grid
  back through the RK4 gear step with the slice's frozen ``F_s`` (:mod:`.pullback`);
- ``Z(h)``: the Gaussian transition integrated against the spline basis (:mod:`.kernel`), one
  dense product over the filter axes (or along x2 for white noise).

Adjacent half steps are merged (``Z(a) Z(b) = Z(a + b)`` exactly for the chain), except at save
times. The filter dimension only changes the ``Z`` operator and the slice values ``F_s``.

Bookkeeping, each step: the mass leaving through each face (x faces: the advective flux
``dt * int p v_n`` over the face before the step, first order; filter faces and the x2 faces of
white noise: the kernel's exact out-fractions), the negative values clipped (count and mass),
and the renormalisation: the new density is scaled so that its mass is the old mass minus the
face losses; ``defect`` = the relative mass change this corrects (the discretisation's own
mass error, recorded per step, not hidden).
"""

from __future__ import annotations

import ctypes
import functools
import math
import os
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import partial

import numpy as np
import xarray as xr

from ..grid import Grid
from ..model.gear import backlash_array, white_noise_variance
from ..problem import Problem, as_problem
from ..tolerances import SAME_INSTANT_RTOL
from .absorb import add_to_result as fp_result
from .absorb import pi_setup
from .active import ActiveSet
from .box import next_box
from .checkpointing import checkpoint_state, restore
from .kernel import gaussian_kernel
from .losses import advective_losses, merge_losses, trim_losses
from .pullback import MODE_BACKWARD, MODE_EVENT, MODE_NEWTON, pullback, step_constants
from .result import assemble, snapshot
from .spline import band_factors, clip_and_mass, new_coefficients, prefilter_slices
from .stepping import Schedule

PULLBACK_MODES = {"backward": MODE_BACKWARD, "newton": MODE_NEWTON, "event": MODE_EVENT}
#: digits of the half-step length used as the kernel cache key (model time)
KERNEL_KEY_DIGITS = 12
#: most kernels kept (adaptive stepping makes many distinct lengths)
KERNEL_CACHE_SIZE = 64


# -- BLAS threads -------------------------------------------------------------------------------
@functools.cache
def _openblas_controls() -> tuple:
    """``(get, set)`` thread-count functions of every OpenBLAS loaded in this process (numpy's
    and scipy's each bring one), found through /proc/self/maps (Linux); () elsewhere."""
    try:
        with open("/proc/self/maps") as f:
            paths = {line.split()[-1] for line in f if "openblas" in line.lower()}
    except OSError:
        return ()
    out = []
    for path in sorted(p for p in paths if os.path.isfile(p)):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for prefix in ("scipy_openblas", "openblas"):
            for suffix in ("64_", "_64_", ""):
                get = getattr(lib, f"{prefix}_get_num_threads{suffix}", None)
                put = getattr(lib, f"{prefix}_set_num_threads{suffix}", None)
                if get is not None and put is not None:
                    get.restype, put.argtypes = ctypes.c_int, [ctypes.c_int]
                    out.append((get, put))
                    break
            else:
                continue
            break
    return tuple(out)


@contextmanager
def blas_threads(n: int):
    """Limit OpenBLAS to ``n`` threads inside the block (restored after).

    A PI step calls BLAS for products of a few MFLOP at most (the 31 x 31 filter kernel,
    marginals); with more than one thread OpenBLAS's idle workers spin after every call and
    took the cores from the numba kernels that follow (measured: pullback 2x slower inside
    a run than alone). Every OpenBLAS loaded in the process is limited (Linux; elsewhere the
    block runs unchanged).

    Parameters
    ----------
    n : int
        Number of BLAS threads inside the block.

    Yields
    ------
    None
        Control to the block.
    """
    ctl = _openblas_controls()
    old = [get() for get, _ in ctl]
    for _, put in ctl:
        put(n)
    try:
        yield
    finally:
        for (_, put), k in zip(ctl, old, strict=True):
            put(k)


def _single_threaded_blas(method):
    @functools.wraps(method)
    def wrapper(*args, **kwargs):
        with blas_threads(1):
            return method(*args, **kwargs)

    return wrapper


# -- the Z operators ---------------------------------------------------------------------------
class _CachedKernels:
    def __init__(self):
        self._cache: dict = {}

    def get(self, key, build):
        k = self._cache.get(key)
        if k is None:
            if len(self._cache) >= KERNEL_CACHE_SIZE:
                self._cache.pop(next(iter(self._cache)))
            k = self._cache[key] = build()
        return k


class FirstOrderZ:
    """``Z(h)`` of a first-order filter: ``p[:, i1, i2] <- K p[:, i1, i2]`` (one BLAS product)."""

    def __init__(self, grid: Grid, flt):
        self.z = grid["x3"].nodes
        self.flt = flt
        self.kernels = _CachedKernels()
        self.faces = ("x3_lo", "x3_hi")

    def kernel(self, h):
        """The :class:`~gearpi.pi.kernel.Kernel1D` of ``Z(h)`` on the x3 nodes (cached).

        Parameters
        ----------
        h : float
            The half step (model time).

        Returns
        -------
        Kernel1D
            The Gaussian transition of x3 over ``h`` (:func:`~gearpi.pi.kernel.gaussian_kernel`).
        """
        def build():
            Phi, Q = self.flt.transition(h)
            return gaussian_kernel(self.z, Phi[0, 0], Q[0, 0])

        return self.kernels.get(round(h, KERNEL_KEY_DIGITS), build)

    def apply(self, t, h, src, dst, slice_mass):
        """``dst = Z(h) src`` on the slices: the kernel ``K`` (n3, n3) along the x3 slices.

        Parameters
        ----------
        t : float
            The time (model time; the transition does not depend on it).
        h : float
            The half step (model time).
        src : numpy.ndarray
            Shape (S, n1, n2), ``S = n3``, the density's slices.
        dst : numpy.ndarray
            Shape (S, n1, n2), overwritten with the result.
        slice_mass : numpy.ndarray
            Shape (S,), the (x1, x2) mass of each slice of ``src``.

        Returns
        -------
        dict
            ``{"x3_lo": mass lost, "x3_hi": mass lost}``: the probability leaving through
            the x3 faces (the kernel's exact out-fractions).
        """
        k = self.kernel(h)
        np.matmul(k.K, src.reshape(src.shape[0], -1), out=dst.reshape(dst.shape[0], -1))
        return {"x3_lo": float(k.lo @ slice_mass), "x3_hi": float(k.hi @ slice_mass)}


class WhiteZ:
    """``Z(h)`` of white noise: ``x2 <- x2 + N(0, v)`` as a kernel along x2 (2D system)."""

    def __init__(self, grid: Grid, gp):
        self.gp = gp
        self.kernels = _CachedKernels()
        self.faces = ()
        self.set_box(grid["x1"], grid["x2"])

    def set_box(self, a1, a2) -> None:
        """Set the (x1, x2) axes the density lives on now (the engine's adaptive box).

        Parameters
        ----------
        a1, a2 : gearpi.grid.Axis
            The x1 and x2 axes.
        """
        self.x2 = a2.nodes
        self.w1 = a1.weights
        self.box_key = round(a2.h, KERNEL_KEY_DIGITS)  # the kernel depends on the spacing only

    def apply(self, t, h, src, dst, slice_mass):
        """``dst = Z(h) src``: ``x2 <- x2 + N(0, v)``, ``v`` the noise variance over
        ``[t, t + h]`` (:func:`~gearpi.model.gear.white_noise_variance`).

        Parameters
        ----------
        t : float
            The start of the half step (model time; case B's variance depends on it).
        h : float
            The half step (model time).
        src : numpy.ndarray
            Shape (1, n1, n2), the density.
        dst : numpy.ndarray
            Shape (1, n1, n2), overwritten with the result.
        slice_mass : numpy.ndarray or None
            Not used (the interface of the filters' operators).

        Returns
        -------
        dict
            ``{"x2_lo": mass lost, "x2_hi": mass lost}``: the probability leaving through
            the x2 faces (the kernel's exact out-fractions).
        """
        v = white_noise_variance(t, h, self.gp)
        k = self.kernels.get((round(v, KERNEL_KEY_DIGITS + 3), self.box_key),
                             lambda: gaussian_kernel(self.x2, 1.0, v))
        np.matmul(src[0], k.K.T, out=dst[0])
        # per x1 row the x2 profile leaves with fractions lo / hi
        return {"x2_lo": float(self.w1 @ (src[0] @ k.lo)),
                "x2_hi": float(self.w1 @ (src[0] @ k.hi))}


def make_z_operator(grid: Grid, problem: Problem):
    """The ``Z(h)`` operator of ``problem``'s noise on ``grid``.

    Parameters
    ----------
    grid : Grid
        The run's grid (2D, 3D or 4D).
    problem : Problem
        The run: its noise filter (and, for white noise, the gear's numbers).

    Returns
    -------
    WhiteZ, FirstOrderZ or SecondOrderZ
        :class:`WhiteZ` (white noise), :class:`FirstOrderZ` (first-order filter) or the 4D
        system's :class:`~gearpi.pi.kernel2d.SecondOrderZ`.
    """
    flt = problem.noise
    if flt.n_states == 0:
        return WhiteZ(grid, problem.gear.params())
    if flt.n_states == 1:
        return FirstOrderZ(grid, flt)
    from .kernel2d import SecondOrderZ  # the 4D system

    return SecondOrderZ(grid, flt)


# -- the state --------------------------------------------------------------------------------
def slice_values(grid: Grid, flt) -> np.ndarray:
    """Frozen F_s of every slice: the filter output's node value (0 for white noise).

    Parameters
    ----------
    grid : Grid
        The run's grid.
    flt : NoiseFilter
        The noise filter (``n_states`` 0, 1 or 2).

    Returns
    -------
    numpy.ndarray
        (S,): ``S = 1`` (white noise), ``n3`` (the x3 nodes) or ``n3 * n4`` (the x4 nodes,
        slice ``s = i3 * n4 + i4``).
    """
    if flt.n_states == 0:
        return np.zeros(1)
    if flt.n_states == 1:
        return grid["x3"].nodes.copy()
    return np.tile(grid["x4"].nodes, grid["x3"].n)  # slice s = i3 * n4 + i4, F_s = x4


def initial_density(problem: Problem, grid: Grid) -> np.ndarray:
    """The initial PDF at the nodes: eq. (20) for (x1, x2) times the filter's stationary
    density.

    Parameters
    ----------
    problem : Problem
        The run (a Config is turned into one): ``initial_mean``, ``initial_std`` (model
        units) and the noise filter.
    grid : Grid
        The run's grid.

    Returns
    -------
    numpy.ndarray
        (S, n1, n2), C-contiguous, not normalised on the grid (the engine does that).
    """
    problem = as_problem(problem)
    m, s = problem.initial_mean, problem.initial_std
    x1, x2 = grid["x1"].nodes, grid["x2"].nodes
    g1 = np.exp(-0.5 * ((x1 - m[0]) / s[0]) ** 2) / (math.sqrt(2 * math.pi) * s[0])
    g2 = np.exp(-0.5 * ((x2 - m[1]) / s[1]) ** 2) / (math.sqrt(2 * math.pi) * s[1])
    flt = problem.noise
    if flt.n_states == 0:
        fz = np.ones(1)
    else:
        P = flt.stationary_covariance()
        zs = np.stack(np.meshgrid(*[grid[a].nodes for a in grid.names[2:]], indexing="ij"),
                      axis=-1).reshape(-1, flt.n_states)
        Pinv = np.linalg.inv(P)
        fz = np.exp(-0.5 * np.einsum("si,ij,sj->s", zs, Pinv, zs)) / math.sqrt(
            (2 * math.pi) ** flt.n_states * np.linalg.det(P))
    return np.ascontiguousarray(fz[:, None, None] * np.outer(g1, g2)[None])


@dataclass
class Marginals:
    """Trapezoid weights of every axis and the reductions of a slice array."""

    grid: Grid
    w: dict = field(init=False)
    wz: np.ndarray = field(init=False)

    def __post_init__(self):
        self.w = {a.name: a.weights for a in self.grid.axes}
        wz = np.ones(1)
        for name in self.grid.names[2:]:
            wz = np.outer(wz, self.w[name]).ravel()
        self.wz = wz
        self.set_box(self.grid["x1"], self.grid["x2"])

    def set_box(self, a1, a2) -> None:
        """Set the weights of the (x1, x2) axes the density lives on now (the adaptive box).

        Parameters
        ----------
        a1, a2 : gearpi.grid.Axis
            The x1 and x2 axes.
        """
        self.w["x1"], self.w["x2"] = a1.weights, a2.weights
        self.w12 = np.outer(self.w["x1"], self.w["x2"]).ravel()

    def slice_mass(self, p):
        """The (x1, x2) mass of each slice.

        Parameters
        ----------
        p : numpy.ndarray
            (S, n1, n2): the density's slices on the current box.

        Returns
        -------
        numpy.ndarray
            (S,).
        """
        return p.reshape(p.shape[0], -1) @ self.w12

    def mass(self, p) -> float:
        """The total mass (probability on the grid, trapezoid rule on every axis).

        Parameters
        ----------
        p : numpy.ndarray
            (S, n1, n2): the density's slices on the current box.

        Returns
        -------
        float
            The mass.
        """
        return float(self.wz @ self.slice_mass(p))

    def joint(self, p):
        """The joint PDF of (x1, x2): the slices integrated over the filter axes.

        Parameters
        ----------
        p : numpy.ndarray
            (S, n1, n2): the density's slices on the current box.

        Returns
        -------
        numpy.ndarray
            (n1, n2).
        """
        return np.tensordot(self.wz, p, axes=1)

    def all(self, p) -> tuple[dict, np.ndarray]:
        """Every marginal and the joint PDF of (x1, x2).

        Parameters
        ----------
        p : numpy.ndarray
            (S, n1, n2): the density's slices on the current box.

        Returns
        -------
        marginals : dict
            Axis name -> marginal PDF on its nodes: ``"x1"`` (n1,), ``"x2"`` (n2,) and the
            filter's ``"x3"`` (n3,), ``"x4"`` (n4,).
        joint : numpy.ndarray
            (n1, n2): the joint PDF of (x1, x2).
        """
        j = self.joint(p)
        out = {"x1": j @ self.w["x2"], "x2": self.w["x1"] @ j}
        sm = self.slice_mass(p)
        names = self.grid.names[2:]
        if len(names) == 1:
            out["x3"] = sm
        elif len(names) == 2:
            sm2 = sm.reshape(self.grid["x3"].n, self.grid["x4"].n)
            out["x3"] = sm2 @ self.w["x4"]
            out["x4"] = self.w["x3"] @ sm2
        return out, j


def box_spec(box) -> np.ndarray:
    """``(x1min, h1, x2min, h2)`` of a box for :func:`~gearpi.pi.pullback.pullback`.

    Parameters
    ----------
    box : tuple of gearpi.grid.Axis
        ``(x1 axis, x2 axis)``.

    Returns
    -------
    numpy.ndarray
        (4,) float64: the first node and the spacing of x1, then of x2 (model units).
    """
    a1, a2 = box
    return np.array([a1.min, a1.h, a2.min, a2.h])


# -- the engine -----------------------------------------------------------------------------------
class PIEngine:
    """One PI run: state, operators and bookkeeping. ``run()`` returns the result Dataset.

    Parameters
    ----------
    problem : Problem
        The run (a Config is turned into one); its ``pi`` options and grid.
    pullback_mode : {"backward", "newton"}, optional
        Overrides ``problem.pi.pullback`` (event stepping always uses the event pullback).
    """

    def __init__(self, problem: Problem, pullback_mode: str | None = None):
        problem = as_problem(problem)
        self.problem = problem
        self.opt = opt = problem.pi
        self.grid = problem.grid
        self.gp = problem.gear.params()
        self.flt = problem.noise
        self.red = Marginals(self.grid)
        self.fs = slice_values(self.grid, self.flt)
        self.zop = make_z_operator(self.grid, problem)
        mode = "event" if opt.stepping == "event" else (pullback_mode or opt.pullback)
        if mode not in PULLBACK_MODES:
            raise ValueError(f"pullback = {mode!r}: allowed: backward, newton")
        self.mode_name = mode
        self.mode = PULLBACK_MODES[mode]
        a1, a2 = self.grid["x1"], self.grid["x2"]
        self.order = opt.spline_order
        self.f1, self.f2 = band_factors(a1.n, self.order), band_factors(a2.n, self.order)
        S = self.fs.size
        self.p = initial_density(problem, self.grid)
        self.initial_truncation = 1.0 - self.red.mass(self.p)
        self.p /= self.red.mass(self.p)
        self.q = np.empty_like(self.p)
        self.coef = new_coefficients(S, a1.n, a2.n)
        #: the active set (issue 17, :mod:`.active`); None: the dense engine
        self.active = (ActiveSet(self, opt.active_threshold) if opt.active_threshold
                       else None)
        self.faces = ("x1_lo", "x1_hi", "x2_lo", "x2_hi", *self.zop.faces,
                      *(("dropped",) if self.active else ()))
        #: the configured (x1, x2) axes: the domain, and the grid of the saved PDFs
        self.domain = (a1, a2)
        #: the axes the density lives on now (the domain unless ``[pi] adapt_box``)
        self.box = self.domain
        self.adapt = opt.adapt_box
        self.history: dict[str, list] = {k: [] for k in
                                         ("t", "dt", "mass", "loss", "defect", "clipped_mass",
                                          "clipped_nodes", *(f"loss_{f}" for f in self.faces),
                                          "box_x1_min", "box_x1_max", "box_x2_min",
                                          "box_x2_max")}
        if self.active:
            self.history["active_nodes"] = []
        self.timing = {"x": 0.0, "z": 0.0, "other": 0.0}
        #: the absorbing event region of [first_passage] (issue 18), None without it
        self.fp = pi_setup(self)

    # -- operators on the state ------------------------------------------------------------
    def z_step(self, t: float, h: float) -> dict:
        """``Z(h)`` on the density (the noise's half step, from ``p`` into ``q``, then swapped).

        Parameters
        ----------
        t : float
            The start of the half step (model time).
        h : float
            The half step (model time; merged half steps: their sum).

        Returns
        -------
        dict
            Face -> probability lost through it (the operator's faces: :meth:`WhiteZ.apply`,
            :meth:`FirstOrderZ.apply`, :meth:`~gearpi.pi.kernel2d.SecondOrderZ.apply`).
        """
        t0 = time.perf_counter()
        if self.active:
            losses = self.active.z_step(self, t, h)
        else:
            losses = self.zop.apply(t, h, self.p, self.q, self.red.slice_mass(self.p))
        self.p, self.q = self.q, self.p
        self.timing["z"] += time.perf_counter() - t0
        return losses

    def x_step(self, t: float, dt: float) -> dict:
        """``X(dt)``, the gear step: prefilter, then pull the nodes of the next box (the
        current one, or :func:`~gearpi.pi.box.next_box` with ``adapt_box``) back into the
        current spline.

        Parameters
        ----------
        t : float
            The start of the step (model time).
        dt : float
            The step (model time).

        Returns
        -------
        dict
            Face -> probability lost through it: the advective losses through the x faces
            (:func:`~gearpi.pi.losses.advective_losses`) and, when the box moves, the mass
            trimmed off (:func:`~gearpi.pi.losses.trim_losses`).
        """
        t0 = time.perf_counter()
        opt = self.problem.pi
        Lb, kb, Lf, kf = step_constants(t, dt, self.fs, self.gp, opt.substeps, opt.chain,
                                        self.flt)
        old = self.box
        new = self._next_box(t, dt, Lf, kf) if self.adapt else old
        losses = advective_losses(self, dt, Lf, kf, new)
        if new != old:
            merge_losses(losses, trim_losses(self, new))
        if self.active:
            self.active.x_step(self, t, dt, Lb, kb, Lf, kf, old, new)
        else:
            prefilter_slices(self.p, self.coef, self.f1, self.f2)
            pullback(self.coef, self.q, box_spec(old), box_spec(new), t, dt, self.fs, Lb, kb,
                     Lf, kf, self.gp, math.exp(2.0 * self.gp.zeta * dt), self.mode,
                     self.order)
        self.p, self.q = self.q, self.p
        self.set_box(new)
        if self.fp is not None:  # the previous step end's cut, at the departure points
            self.fp.after_pullback(self, t, dt, (Lb, kb, Lf, kf), new)
        self.timing["x"] += time.perf_counter() - t0
        return losses

    def set_box(self, box) -> None:
        """Move the density's (x1, x2) axes to ``box`` (the weights and the operators with it).

        Parameters
        ----------
        box : tuple of gearpi.grid.Axis
            ``(x1 axis, x2 axis)``.
        """
        self.box = box
        self.red.set_box(*box)
        if hasattr(self.zop, "set_box"):
            self.zop.set_box(*box)

    def native_marginals(self) -> tuple[np.ndarray, np.ndarray]:
        """The x1 and x2 marginals on the nodes of the current box.

        Returns
        -------
        pdf_x1 : numpy.ndarray
            (n1,) on the box's x1 nodes.
        pdf_x2 : numpy.ndarray
            (n2,) on the box's x2 nodes.
        """
        if self.active:
            m1, m2 = self.active.marginals(self)
            if self.fp is None:
                return m1, m2
            # [first_passage]: the survivors', not the ghosts' (pi.absorb)
            j = self.red.joint(self.fp.surviving(self.p, self.box[0]))
            return j @ self.red.w["x2"], self.red.w["x1"] @ j
        j = self.red.joint(self.p)
        if self.fp is None:
            return j @ self.red.w["x2"], self.red.w["x1"] @ j
        w = self.fp.weights(self.box[0])  # the survivors: the cut row by row (pi.absorb)
        return (j @ self.red.w["x2"]) * w, (self.red.w["x1"] * w) @ j

    def _next_box(self, t: float, dt: float, Lf: np.ndarray, kf: np.ndarray):
        """:func:`gearpi.pi.box.next_box` for the step from ``t``: the drift bound from this
        step's stage loadings ``Lf`` (all slices) and stiffness ``kf``."""
        m1, m2 = self.native_marginals()
        zeta2, load, kmax = 2.0 * self.gp.zeta, float(np.abs(Lf).max()), float(kf.max())

        def accel_bound(lo1, hi1, lo2, hi2):
            f = max(abs(backlash_array(np.array([lo1, hi1]), self.gp.backlash)))
            return load + zeta2 * max(abs(lo2), abs(hi2)) + kmax * f

        noise = 0.0
        if self.flt.n_states == 0:
            noise = math.sqrt(max(white_noise_variance(t, dt, self.gp), 0.0))
        return next_box(self.box, self.domain, m1, m2, self.opt.box_tail, dt, accel_bound,
                        noise)

    def finish_step(self, t1: float, dt: float, m_before: float, losses: dict) -> None:
        """Finish a step: absorb the event region (``[first_passage]``), clip negatives (not
        with ``[first_passage]``: the signed ringing at the cut keeps its mass), renormalise
        to ``m_before - losses``, record the step in :attr:`history`.

        Parameters
        ----------
        t1 : float
            The step's end (model time).
        dt : float
            The step (model time).
        m_before : float
            The mass before the step.
        losses : dict
            Face -> probability lost through it in the step (``"dropped"`` is added with the
            active set).
        """
        t0 = time.perf_counter()
        # [first_passage]: the event region's probability removed (pi.absorb), and, on the
        # dense engine, no clipping: the cut density's spline rings at the level, and clipping
        # the negative lobes gained mass that the renormalisation then took from the survivors
        # (measured: 5 % of the survival at 6 t_p, docs/first-passage.md)
        absorbed, ghosts = 0.0, 0.0
        if self.fp is not None:  # this step's first passages, the stored ghosts' mass
            absorbed = self.fp.take()
            ghosts = self._ghost_mass()
        if self.active:
            # the tiles below the threshold are dropped: a loss with its name (pi.active)
            m_raw, clipped, n_neg, dropped, _ = self.active.finish(self)
            m_raw -= dropped  # the kept tiles' mass
            if self.fp is not None:
                # a dropped tile's ghosts (next to the level) are not probability: the loss
                # is its survivors' mass, and the ghosts left are those of the kept tiles
                self.active.zero_dropped(self)
                kept = self._ghost_mass()
                dropped -= ghosts - kept
                ghosts = kept
            losses["dropped"] = dropped
            m_raw += absorbed - ghosts
        elif self.fp is not None:
            m_raw, clipped, n_neg = self.red.mass(self.p) - ghosts + absorbed, 0.0, 0
        else:
            m_raw, clipped, n_neg = clip_and_mass(self.p, self.red.w["x1"],
                                                  self.red.w["x2"], self.red.wz)
        loss = sum(losses.values())
        target = m_before - loss
        if self.active:
            self.active.scale(self, target / m_raw)
        else:
            self.p *= target / m_raw
        absorbed *= target / m_raw
        h = self.history
        h["t"].append(t1)
        h["dt"].append(dt)
        h["mass"].append(target - absorbed)
        if self.fp is not None:
            h["first_passage"].append(absorbed)
        h["loss"].append(loss)
        h["defect"].append(m_raw / target - 1.0)
        h["clipped_mass"].append(clipped)
        h["clipped_nodes"].append(int(n_neg))
        for f in self.faces:
            h[f"loss_{f}"].append(losses.get(f, 0.0))
        if self.active:
            h["active_nodes"].append(self.active.nodes)
        for a in self.box:
            h[f"box_{a.name}_min"].append(a.min)
            h[f"box_{a.name}_max"].append(a.max)
        self.timing["other"] += time.perf_counter() - t0

    def _ghost_mass(self) -> float:
        """The stored field's ghost mass (:meth:`gearpi.pi.absorb.Absorber.ghost_mass`)."""
        return self.fp.ghost_mass(self.p, self.box[0], self.red.w["x1"], self.red.w["x2"],
                                  self.red.wz)

    # -- the run -----------------------------------------------------------------------------
    @_single_threaded_blas
    def run(self, progress: bool = True, checkpoint=None, on_save=None) -> xr.Dataset:
        """Evolve to the last save time (OpenBLAS single-threaded meanwhile,
        :func:`blas_threads`).

        Parameters
        ----------
        progress : bool
            Show a progress bar (in mesh periods t_p).
        checkpoint : Checkpointer, optional
            A :class:`gearpi.checkpoint.Checkpointer`: the state after each step is offered
            to it, and a run it resumes continues bit-identically to an uninterrupted one.
        on_save : callable, optional
            ``on_save(saved_t, saved)``: called after each save (not the one at t = 0) with
            the lists of saved times (model time) and :func:`~gearpi.pi.result.snapshot` s,
            which it may shorten; True ends the run there
            (:func:`gearpi.pi.stationary.solve_pi_stationary`).

        Returns
        -------
        xarray.Dataset
            The result (:func:`gearpi.pi.result.assemble`; with ``[first_passage]`` its
            survival, density and hazard, :func:`gearpi.pi.absorb.add_to_result`).
        """
        sched = Schedule(self.problem, self.grid["x1"].nodes)
        x1_now = lambda: self.box[0].nodes  # noqa: E731 - the adaptive box moves the nodes

        def eq21_marginal():  # only eq. (21) steps read the x1 marginal: a pass over p saved
            return self.native_marginals()[0] if sched.kind == "adaptive" else None

        save = np.asarray(self.problem.save_times)
        saved_t, saved = [], []
        mass = self.red.mass(self.p)
        if self.fp is not None:  # the survivors: the initial mass less the region's
            mass = 1.0 - self.fp.initial
        if np.any(np.isclose(save, 0.0, atol=1e-15)):
            saved_t.append(0.0)
            saved.append(snapshot(self, mass))
        t_end = sched.t_end
        wall0 = time.perf_counter()
        bar = _progress_bar(self.problem, t_end, progress)
        t = 0.0
        if t_end <= 0.0:  # nothing to evolve: the result is the initial PDF
            bar.close()
            return assemble(self, saved_t, saved, 0, time.perf_counter() - wall0)
        pdf_x1 = eq21_marginal()
        t1 = sched.next_time(t, pdf_x1, x1_now())
        losses = self.z_step(t, 0.5 * (t1 - t))
        n_steps = 0
        if checkpoint is not None and (state := checkpoint.load()) is not None:
            t, t1, mass, losses, n_steps, wall0 = restore(self, state, saved_t, saved)
        while t < t_end:
            dt = t1 - t
            losses_x = self.x_step(t, dt)
            losses = {k: losses.get(k, 0.0) + losses_x.get(k, 0.0) for k in self.faces}
            at_save = bool(np.any(np.isclose(save, t1, rtol=SAME_INSTANT_RTOL,
                                             atol=SAME_INSTANT_RTOL)))
            if at_save or t1 >= t_end:
                lz = self.z_step(t + 0.5 * dt, 0.5 * dt)
                merge_losses(losses, lz)
                self.finish_step(t1, dt, mass, losses)
                mass = self.history["mass"][-1]
                saved_t.append(t1)
                saved.append(snapshot(self, mass))
                if on_save is not None and on_save(saved_t, saved):
                    t_end = t1
                if t1 >= t_end:
                    t, n_steps = t1, n_steps + 1
                    break
                pdf_x1 = eq21_marginal()
                t2 = sched.next_time(t1, pdf_x1, x1_now())
                losses = self.z_step(t1, 0.5 * (t2 - t1))
            else:
                pdf_x1 = eq21_marginal()
                t2 = sched.next_time(t1, pdf_x1, x1_now())
                lz = self.z_step(t + 0.5 * dt, 0.5 * dt + 0.5 * (t2 - t1))
                merge_losses(losses, lz)
                self.finish_step(t1, dt, mass, losses)
                mass = self.history["mass"][-1]
                losses = {}
            n_steps += 1
            if progress:
                _show(bar, self.problem.time_scale, t1, n_steps, mass,
                      time.perf_counter() - wall0, None if self.active is None
                      else self.active.nodes)
            t = t1
            t1 = t2
            if checkpoint is not None:
                checkpoint.after_step(partial(checkpoint_state, self, t, t1, mass, losses,
                                              n_steps, saved_t, saved, wall0), 1,
                                      {"history": self.history, "step": n_steps, "t": t})
        bar.close()
        wall = time.perf_counter() - wall0
        ds = assemble(self, saved_t, saved, n_steps, wall)
        return ds if self.fp is None else fp_result(self.fp, ds, self.problem, self.history)


def _progress_bar(problem: Problem, t_end: float, progress: bool):
    """The run's tqdm bar, in mesh periods (``t_end``: model time)."""
    from tqdm.auto import tqdm

    return tqdm(total=round(t_end / problem.time_scale, 6), disable=not progress,
                desc=f"PI {problem.case} {problem.grid.shape}", leave=False, mininterval=0.5,
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} t_p "
                           "[{elapsed}<{remaining}{postfix}]")


def _show(bar, time_scale: float, t1: float, n_steps: int, mass: float, elapsed: float,
          active: int | None = None) -> None:
    """Move ``bar`` to model time ``t1``, with the steps per second, the mass and the nodes
    the active set computed (``active``; None: the dense engine)."""
    bar.n = round(t1 / time_scale, 6)
    extra = {} if active is None else {"active": f"{active:,}"}
    bar.set_postfix(steps_s=f"{n_steps / max(elapsed, 1e-9):.0f}", mass=f"{mass:.8f}",
                    **extra, refresh=False)
    bar.update(0)


def solve_pi(problem: Problem, *, progress: bool = True, pullback: str | None = None,
             checkpoint=None) -> xr.Dataset:
    """Evolve the response PDF of ``problem`` by path integration (no guards: those are
    :func:`gearpi.api.solve`'s, which calls this).

    Parameters
    ----------
    problem : Problem
        The run (:meth:`~gearpi.problem.Problem.from_config`; a Config is turned into one),
        with a numeric ``[time] end``; ``"stationary"`` is the steady-state driver's,
        :func:`gearpi.pi.stationary.solve_pi_stationary`.
    progress : bool
        Show a progress bar.
    pullback : {"backward", "newton"}, optional
        Overrides ``[pi] pullback`` (``"event"`` stepping always uses the event pullback).
    checkpoint : Checkpointer, optional
        See :meth:`PIEngine.run`.

    Returns
    -------
    xarray.Dataset
        The result (:func:`gearpi.io.make_result`: PDFs over ``time`` and the grid's axes,
        model units), with the step history as ``step_*`` variables over ``step``.

    Raises
    ------
    ValueError
        ``[time] end = "stationary"``, or an unknown ``pullback``.
    """
    problem = as_problem(problem)
    if problem.stationary:
        raise ValueError('time.end = "stationary": run it with gearpi.api.solve (or '
                         "gearpi.pi.stationary.solve_pi_stationary)")
    return PIEngine(problem, pullback).run(progress, checkpoint)
