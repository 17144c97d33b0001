"""The dimensionless spur-gear pair: backlash, mesh stiffness and loading (paper eqs. 1-6, 22).

Every function here is a numba ``njit`` kernel on scalars, so the same definition runs inside
the PI and MCS inner loops and, called from Python, in plain code (use :func:`gear_accel_array`
for numpy arrays). The model's numbers travel in one immutable :class:`GearParams` named tuple,
which numba accepts as a kernel argument.

State: ``x1 = q`` (dynamic minus static transmission error over half the backlash),
``x2 = dq/dt``; ``F_s`` is the (filtered) noise entering the loading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numba as nb
import numpy as np

from gearpi.model import trig

#: loading cases, eqs. (3)-(6)
CASES = ("A", "B", "C", "D")
#: excitation conventions: c = 1 (eq. 1, the default) or c = Omega_h**2 (eqs. 3-6, A11)
EXCITATIONS = ("force", "transmission_error")

STIFF_CONSTANT, STIFF_HARMONIC, STIFF_TABLE_CONSTANT, STIFF_TABLE_LINEAR = 0, 1, 2, 3


class GearParams(NamedTuple):
    """Packed model numbers for the numba kernels (build with :meth:`GearModel.params`).

    ``knots`` are fractions of the mesh period in ``[0, 1)``, increasing, ``knots[0] == 0``;
    ``values`` the stiffness at (from) each knot.
    """

    zeta: float
    F_m: float
    F_ah: float
    c: float  # excitation factor: 1 ("force") or Omega_h**2 ("transmission_error")
    Omega_h: float
    lam: float  # noise intensity lambda
    case: int  # 0..3 for A..D
    backlash: bool
    k_kind: int
    k_mean: float
    k_eps: float
    knots: np.ndarray
    values: np.ndarray


@nb.njit(cache=True, inline="always")
def backlash(q, enabled):
    """Backlash function f(q), eq. (2); ``f(q) = q`` when backlash is disabled (linear model).

    Parameters
    ----------
    q : float
        Displacement ``x1`` over half the backlash (dimensionless).
    enabled : bool
        Whether the backlash is modelled.

    Returns
    -------
    float
        ``f(q)``, in units of half the backlash.
    """
    if not enabled:
        return q
    # branch-free, ``q - clip(q, -1, 1)``: bit for bit the three pieces (``q - 1``, ``q - (-1)
    # = q + 1``, ``q - q = 0``), but a select, not a jump: a path ensemble in mixed regimes
    # mispredicts the jumps (measured in BENCHMARKS.md, "The reference MCS's speed")
    return q - min(max(q, -1.0), 1.0)


@nb.njit(cache=True, inline="always")
def backlash_region(q):
    """Regime of the backlash function, eq. (2): 1 in contact (q > 1), -1 back side (q < -1),
    0 inside the backlash (|q| <= 1).

    Parameters
    ----------
    q : float
        Displacement ``x1`` over half the backlash (dimensionless).

    Returns
    -------
    int
        1, -1 or 0.
    """
    if q > 1.0:
        return 1
    if q < -1.0:
        return -1
    return 0


@nb.njit(cache=True)
def mesh_stiffness_piece(t, tref, p):
    """Mesh stiffness at ``t`` on the piece of the law that contains ``tref``.

    Constant, harmonic ``k_mean (1 + eps cos(Omega_h t))`` or a periodic table (piecewise
    constant, e.g. the square wave of eq. 22, or piecewise linear). For a table, the piece (and
    its period) is the one containing ``tref``, continued analytically to ``t``: a time step that
    never straddles a switch evaluates all its stages with ``tref`` = its midpoint, so a stage at
    the step's end sees the left limit of a jump, not the value after it.

    Parameters
    ----------
    t : float
        Dimensionless time (units of ``1/omega_n``).
    tref : float
        Dimensionless time that selects the piece of a table law (unused otherwise).
    p : GearParams
        The packed model numbers (:meth:`GearModel.params`).

    Returns
    -------
    float
        The dimensionless stiffness ``k_h`` (mean 1 for the paper's laws).
    """
    if p.k_kind == STIFF_CONSTANT:
        return p.k_mean
    if p.k_kind == STIFF_HARMONIC:
        return p.k_mean * (1.0 + p.k_eps * math.cos(p.Omega_h * t))
    period = 2.0 * math.pi / p.Omega_h
    n_period = math.floor(tref / period)
    s_ref = tref / period - n_period
    # guard the rounding of floor: s_ref must lie in [0, 1)
    if s_ref >= 1.0:
        s_ref = 0.0
        n_period += 1.0
    n = p.knots.shape[0]
    i = np.searchsorted(p.knots, s_ref, side="right") - 1
    if p.k_kind == STIFF_TABLE_CONSTANT:
        return p.values[i]
    j = i + 1
    s1 = p.knots[j] if j < n else 1.0
    v1 = p.values[j] if j < n else p.values[0]
    w = (t / period - n_period - p.knots[i]) / (s1 - p.knots[i])
    return (1.0 - w) * p.values[i] + w * v1


@nb.njit(cache=True, inline="always")
def mesh_stiffness(t, p):
    """Mesh stiffness k_h(t) (right-continuous at the switches of a table), eq. (22).

    Parameters
    ----------
    t : float
        Dimensionless time (units of ``1/omega_n``).
    p : GearParams
        The packed model numbers (:meth:`GearModel.params`).

    Returns
    -------
    float
        The dimensionless stiffness ``k_h(t)``.
    """
    return mesh_stiffness_piece(t, t, p)


@nb.njit(cache=True, inline="always")
def loading(t, fs, p):
    """Loading L(t, F_s) of case A, B, C or D (eqs. 3-6 with ``A = F_ah c``).

    Parameters
    ----------
    t : float
        Dimensionless time (units of ``1/omega_n``).
    fs : float
        The noise ``F_s`` (the filter output; dimensionless).
    p : GearParams
        The packed model numbers (:meth:`GearModel.params`).

    Returns
    -------
    float
        The dimensionless loading ``L(t, F_s)``.
    """
    if p.case == 0:
        return p.F_m + p.lam * fs + p.F_ah * p.c * math.cos(p.Omega_h * t)
    if p.case == 1:
        return p.F_m + (p.F_ah + p.lam * fs) * p.c * math.cos(p.Omega_h * t)
    # cases C and D: a noisy phase at every stage of every MCS path, so the cosine is
    # :func:`gearpi.model.trig.cos`, which a sample loop vectorises (math.cos is a call), and
    # there is one of it: the phase is chosen first (a select), not the cosine (two cosines
    # in a vectorised loop: measured 57 -> 43 ns a path in case C's reference sub-step)
    phase = (p.Omega_h + p.lam * fs) * t if p.case == 2 else p.Omega_h * t + p.lam * fs
    return p.F_m + p.F_ah * p.c * trig.cos(phase)


@nb.njit(cache=True, inline="always")
def gear_accel_piece(t, tref, x1, x2, fs, p):
    """Acceleration dx2/dt = L(t, F_s) - 2 zeta x2 - k_h(t) f(x1), eq. (8) second line, with
    the stiffness on the piece containing ``tref`` (see :func:`mesh_stiffness_piece`).

    Parameters
    ----------
    t : float
        Dimensionless time (units of ``1/omega_n``).
    tref : float
        Dimensionless time that selects the stiffness piece.
    x1 : float
        Displacement over half the backlash.
    x2 : float
        Its velocity (dimensionless).
    fs : float
        The noise ``F_s``.
    p : GearParams
        The packed model numbers (:meth:`GearModel.params`).

    Returns
    -------
    float
        ``dx2/dt`` (dimensionless).
    """
    k = mesh_stiffness_piece(t, tref, p)
    return loading(t, fs, p) - 2.0 * p.zeta * x2 - k * backlash(x1, p.backlash)


@nb.njit(cache=True, inline="always")
def gear_accel(t, x1, x2, fs, p):
    """Acceleration dx2/dt = L(t, F_s) - 2 zeta x2 - k_h(t) f(x1), eq. (8) second line.

    Parameters
    ----------
    t : float
        Dimensionless time (units of ``1/omega_n``).
    x1 : float
        Displacement over half the backlash.
    x2 : float
        Its velocity (dimensionless).
    fs : float
        The noise ``F_s``.
    p : GearParams
        The packed model numbers (:meth:`GearModel.params`).

    Returns
    -------
    float
        ``dx2/dt`` (dimensionless).
    """
    return gear_accel_piece(t, t, x1, x2, fs, p)


@nb.njit(cache=True)
def white_noise_gain(t, p):
    """Factor multiplying white noise N_t in dx2 (white-noise model, cases A and B only).

    Parameters
    ----------
    t : float
        Dimensionless time (units of ``1/omega_n``).
    p : GearParams
        The packed model numbers (:meth:`GearModel.params`).

    Returns
    -------
    float
        ``lam`` (case A) or ``lam c cos(Omega_h t)`` (case B).
    """
    if p.case == 0:
        return p.lam
    return p.lam * p.c * math.cos(p.Omega_h * t)


@nb.njit(cache=True)
def white_noise_variance(t, h, p):
    """Variance of ``int_t^{t+h} g(s) dW(s)`` with ``g`` = :func:`white_noise_gain` (exact):
    ``lam^2 h`` (case A) or ``lam^2 c^2 int cos^2(Omega_h s) ds`` (case B).

    Parameters
    ----------
    t : float
        Dimensionless time (units of ``1/omega_n``).
    h : float
        The step length (dimensionless time).
    p : GearParams
        The packed model numbers (:meth:`GearModel.params`).

    Returns
    -------
    float
        The variance of the noise increment of ``x2``.
    """
    if p.case == 0:
        return p.lam * p.lam * h
    w = p.Omega_h
    integral = 0.5 * h + (math.sin(2.0 * w * (t + h)) - math.sin(2.0 * w * t)) / (4.0 * w)
    return (p.lam * p.c) ** 2 * integral


@nb.njit(cache=True)
def _accel_loop(t, x1, x2, fs, p, out):
    for i in range(out.shape[0]):
        out[i] = gear_accel(t[i], x1[i], x2[i], fs[i], p)


def gear_accel_array(t, x1, x2, fs, p: GearParams) -> np.ndarray:
    """:func:`gear_accel` on broadcast numpy arrays (same kernel, looped in numba).

    Parameters
    ----------
    t, x1, x2, fs : array_like
        Dimensionless time, displacement over half the backlash, velocity and noise
        ``F_s``; broadcast against each other.
    p : GearParams
        The packed model numbers (:meth:`GearModel.params`).

    Returns
    -------
    numpy.ndarray
        ``dx2/dt``, of the broadcast shape.
    """
    t, x1, x2, fs = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (t, x1, x2, fs)))
    out = np.empty(t.size)
    _accel_loop(t.ravel(), x1.ravel(), x2.ravel(), fs.ravel(), p, out)
    return out.reshape(t.shape)


@nb.njit(cache=True)
def _backlash_loop(q, enabled, out):
    for i in range(out.shape[0]):
        out[i] = backlash(q[i], enabled)


def backlash_array(q, enabled: bool) -> np.ndarray:
    """:func:`backlash` on a numpy array (same kernel, looped in numba).

    Parameters
    ----------
    q : array_like
        Displacements over half the backlash, any shape.
    enabled : bool
        Whether the backlash is modelled.

    Returns
    -------
    numpy.ndarray
        ``f(q)``, shape of ``q``.
    """
    q = np.asarray(q, dtype=float)
    out = np.empty(q.size)
    _backlash_loop(q.ravel(), enabled, out)
    return out.reshape(q.shape)


@nb.njit(cache=True)
def _stiffness_loop(t, p, out):
    for i in range(out.shape[0]):
        out[i] = mesh_stiffness(t[i], p)


def mesh_stiffness_array(t, p: GearParams) -> np.ndarray:
    """:func:`mesh_stiffness` on a numpy array of times.

    Parameters
    ----------
    t : array_like
        Dimensionless times, any shape.
    p : GearParams
        The packed model numbers (:meth:`GearModel.params`).

    Returns
    -------
    numpy.ndarray
        ``k_h(t)``, shape of ``t``.
    """
    t = np.asarray(t, dtype=float)
    out = np.empty(t.size)
    _stiffness_loop(t.ravel(), p, out)
    return out.reshape(t.shape)


@dataclass(frozen=True)
class Stiffness:
    """Mesh stiffness law. Build with :meth:`square`, :meth:`constant`, :meth:`harmonic` or
    :meth:`table`."""

    kind: int
    mean: float = 1.0
    eps: float = 0.0
    knots: tuple[float, ...] = (0.0,)
    values: tuple[float, ...] = (1.0,)

    @classmethod
    def square(cls, low: float = 0.8, high: float = 1.2, duty: float = 0.5) -> Stiffness:
        """Square wave, eq. (22): ``low`` on the first ``duty`` of each mesh period, then
        ``high``.

        Parameters
        ----------
        low, high : float
            The dimensionless stiffness on the two parts of the period.
        duty : float
            The fraction of the mesh period, in (0, 1), at ``low``.

        Returns
        -------
        Stiffness
            A piecewise-constant table law.
        """
        return cls(STIFF_TABLE_CONSTANT, knots=(0.0, duty), values=(low, high))

    @classmethod
    def constant(cls, value: float = 1.0) -> Stiffness:
        """Constant stiffness.

        Parameters
        ----------
        value : float
            The dimensionless stiffness.

        Returns
        -------
        Stiffness
            The constant law.
        """
        return cls(STIFF_CONSTANT, mean=value)

    @classmethod
    def harmonic(cls, mean: float = 1.0, eps: float = 0.2) -> Stiffness:
        """``mean (1 + eps cos(Omega_h t))``.

        Parameters
        ----------
        mean : float
            The dimensionless mean stiffness.
        eps : float
            The relative amplitude of the harmonic.

        Returns
        -------
        Stiffness
            The harmonic law.
        """
        return cls(STIFF_HARMONIC, mean=mean, eps=eps)

    @classmethod
    def table(cls, phase, values, interpolation: str = "constant") -> Stiffness:
        """Periodic table: ``phase`` in fractions of the mesh period (increasing, from 0).

        Parameters
        ----------
        phase : sequence of float
            The knots, shape ``(n,)``, in fractions of the mesh period in ``[0, 1)``,
            increasing, ``phase[0] == 0``.
        values : sequence of float
            The dimensionless stiffness at (from) each knot, shape ``(n,)``.
        interpolation : {"constant", "linear"}
            Piecewise constant from each knot, or linear between knots (periodically).

        Returns
        -------
        Stiffness
            The table law.
        """
        kind = STIFF_TABLE_CONSTANT if interpolation == "constant" else STIFF_TABLE_LINEAR
        return cls(kind, knots=tuple(map(float, phase)), values=tuple(map(float, values)))

    def switch_phases(self) -> np.ndarray:
        """Phases (fractions of a period) where k_h jumps (or kinks, for a linear table).

        Returns
        -------
        numpy.ndarray
            The knots, shape ``(n,)``, in fractions of the mesh period; empty for a constant
            or harmonic law, or a one-knot table.
        """
        if self.kind in (STIFF_TABLE_CONSTANT, STIFF_TABLE_LINEAR) and len(self.knots) > 1:
            return np.asarray(self.knots)
        return np.empty(0)


@dataclass(frozen=True)
class GearModel:
    """Dimensionless gear pair of eqs. (1)-(6), in Python form (see :class:`GearParams`)."""

    zeta: float = 0.05
    F_m: float = 0.3
    F_ah: float = 0.1
    Omega_h: float = 0.65
    case: str = "A"
    excitation: str = "force"
    noise_intensity: float = 0.05
    stiffness: Stiffness = Stiffness.square()
    backlash: bool = True

    def __post_init__(self):
        if self.case not in CASES:
            raise ValueError(f"case must be one of {CASES}, got {self.case!r}")
        if self.excitation not in EXCITATIONS:
            raise ValueError(f"excitation must be one of {EXCITATIONS}, got {self.excitation!r}")

    @property
    def t_p(self) -> float:
        """Mesh period ``2 pi / Omega_h``."""
        return 2.0 * math.pi / self.Omega_h

    @property
    def c(self) -> float:
        """Excitation factor (docs/model.md): 1 or ``Omega_h**2``."""
        return 1.0 if self.excitation == "force" else self.Omega_h**2

    def params(self) -> GearParams:
        """The model packed for the numba kernels.

        Returns
        -------
        GearParams
            The numbers of this model, with the case as its index 0..3 and the stiffness
            table as float64 arrays.
        """
        s = self.stiffness
        return GearParams(
            float(self.zeta), float(self.F_m), float(self.F_ah), float(self.c),
            float(self.Omega_h), float(self.noise_intensity), CASES.index(self.case),
            bool(self.backlash), int(s.kind), float(s.mean), float(s.eps),
            np.asarray(s.knots, dtype=np.float64), np.asarray(s.values, dtype=np.float64),
        )

    def switch_times(self, t0: float, t1: float) -> np.ndarray:
        """Times in the open interval ``(t0, t1)`` where the stiffness switches (sorted).

        Parameters
        ----------
        t0, t1 : float
            The interval, in dimensionless time (units of ``1/omega_n``).

        Returns
        -------
        numpy.ndarray
            The switch times, shape ``(k,)``, dimensionless; empty without a table law.
        """
        phases = self.stiffness.switch_phases()
        if phases.size == 0:
            return np.empty(0)
        tp = self.t_p
        n0, n1 = math.floor(t0 / tp), math.ceil(t1 / tp)
        t = (np.arange(n0, n1 + 1)[:, None] + phases[None, :]).ravel() * tp
        return np.sort(t[(t > t0) & (t < t1)])
