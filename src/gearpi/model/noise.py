"""Noise models: white noise and the first- and second-order shaping filters (eqs. 7-12).

A filter is the linear SDE ``dz = A z dt + b dW`` whose output ``F_s = z[out]`` enters the
loading. First order, eq. (7): ``z = (F,)``, ``A = [[-alpha]]``, ``b = (gamma,)``.
Second order, eq. (10) (eq. 11 of the paper drops the coupling: a typo):
``z = (G, F)``, ``dG = -alpha F dt``, ``dF = (G - beta F) dt + gamma dW``.
White noise has no state: ``N_t`` enters ``dx2`` directly (a 2D system).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.linalg import expm, solve_continuous_lyapunov

NOISE_KINDS = ("white", "first_order", "second_order")


class FilterParams(NamedTuple):
    """Packed filter for numba kernels: ``nf`` states (0, 1 or 2), drift ``A`` (2 x 2, only
    the leading ``nf x nf`` block used) and the index ``out`` of F_s in the state."""

    nf: int
    A: np.ndarray
    out: int


@dataclass(frozen=True)
class NoiseFilter:
    """A noise model. ``kind`` in :data:`NOISE_KINDS`; ``alpha``, ``beta`` and ``gamma`` as in
    eqs. (7) and (10) (``beta`` only for the second order; white noise ignores all three)."""

    kind: str = "first_order"
    alpha: float = 1.0
    beta: float = 0.5
    gamma: float = math.sqrt(2.0)

    def __post_init__(self):
        if self.kind not in NOISE_KINDS:
            raise ValueError(f"noise kind must be one of {NOISE_KINDS}, got {self.kind!r}")

    # -- constructors ---------------------------------------------------------------------
    @classmethod
    def white(cls) -> NoiseFilter:
        """White noise (no filter state).

        Returns
        -------
        NoiseFilter
            ``kind="white"``.
        """
        return cls("white", 0.0, 0.0, 1.0)

    @classmethod
    def first_order_equal_energy(cls, alpha: float, variance: float = 1.0) -> NoiseFilter:
        """First-order filter with stationary variance ``gamma**2 / (2 alpha) = variance``.

        Parameters
        ----------
        alpha : float
            The filter's rate, eq. (7), in units of ``omega_n``.
        variance : float
            The stationary variance of F_s (dimensionless).

        Returns
        -------
        NoiseFilter
            The first-order filter.
        """
        return cls("first_order", alpha, 0.0, math.sqrt(2.0 * alpha * variance))

    @classmethod
    def second_order_equal_energy(
        cls, alpha: float, beta: float, variance: float = 1.0
    ) -> NoiseFilter:
        """Second-order filter with ``Var F = gamma**2 / (2 beta) = variance``.

        Parameters
        ----------
        alpha, beta : float
            The filter's coefficients, eq. (10) (the PSD peaks at ``sqrt(alpha)``, in units
            of ``omega_n``; ``beta`` sets its width).
        variance : float
            The stationary variance of F_s (dimensionless).

        Returns
        -------
        NoiseFilter
            The second-order filter.
        """
        return cls("second_order", alpha, beta, math.sqrt(2.0 * beta * variance))

    # -- linear-system form ---------------------------------------------------------------
    @property
    def n_states(self) -> int:
        """Number of filter states ``nf``: 0 (white), 1 (first order) or 2 (second order)."""
        return {"white": 0, "first_order": 1, "second_order": 2}[self.kind]

    @property
    def out(self) -> int:
        """Index of F_s in the filter state."""
        return 1 if self.kind == "second_order" else 0

    @property
    def drift_matrix(self) -> np.ndarray:
        """``A`` of ``dz = A z dt + b dW``, shape (nf, nf)."""
        if self.kind == "first_order":
            return np.array([[-self.alpha]])
        if self.kind == "second_order":
            return np.array([[0.0, -self.alpha], [1.0, -self.beta]])
        return np.zeros((0, 0))

    @property
    def diffusion_vector(self) -> np.ndarray:
        """``b`` of ``dz = A z dt + b dW``, shape (nf,)."""
        if self.kind == "second_order":
            return np.array([0.0, self.gamma])
        if self.kind == "first_order":
            return np.array([self.gamma])
        return np.zeros(0)

    def params(self) -> FilterParams:
        """The filter packed for the numba kernels.

        Returns
        -------
        FilterParams
            ``nf``, the drift embedded in a 2 x 2 array, and ``out``.
        """
        A = np.zeros((2, 2))
        n = self.n_states
        A[:n, :n] = self.drift_matrix
        return FilterParams(n, A, self.out)

    # -- statistics -----------------------------------------------------------------------
    def psd(self, omega) -> np.ndarray:
        """Two-sided PSD of F_s, eq. (9) (first order) or eq. (12) (second order); white
        noise has ``1 / (2 pi)``. Integrates over the real line to :attr:`variance`.

        Parameters
        ----------
        omega : array_like
            Angular frequencies in units of ``omega_n``, any shape.

        Returns
        -------
        numpy.ndarray
            The PSD (variance of F_s per unit of dimensionless angular frequency), shape of
            ``omega``.
        """
        w2 = np.asarray(omega, dtype=float) ** 2
        g2 = self.gamma**2 / (2.0 * math.pi)
        if self.kind == "first_order":
            return g2 / (w2 + self.alpha**2)
        if self.kind == "second_order":
            return g2 * w2 / ((self.alpha - w2) ** 2 + self.beta**2 * w2)
        return np.full(w2.shape, 1.0 / (2.0 * math.pi))

    @property
    def variance(self) -> float:
        """Stationary variance of F_s: ``gamma^2/(2 alpha)`` or ``gamma^2/(2 beta)``."""
        if self.kind == "first_order":
            return self.gamma**2 / (2.0 * self.alpha)
        if self.kind == "second_order":
            return self.gamma**2 / (2.0 * self.beta)
        return math.inf

    @property
    def peak_frequency(self) -> float:
        """Where the PSD peaks: 0 (first order) or ``sqrt(alpha)`` (second order)."""
        return math.sqrt(self.alpha) if self.kind == "second_order" else 0.0

    def stationary_covariance(self) -> np.ndarray:
        """Solution P of the Lyapunov equation ``A P + P A^T + b b^T = 0``, shape (nf, nf).

        Returns
        -------
        numpy.ndarray
            The stationary covariance of the filter state, shape ``(nf, nf)`` (``(0, 0)`` for
            white noise).
        """
        A, b = self.drift_matrix, self.diffusion_vector
        if A.size == 0:
            return np.zeros((0, 0))
        return solve_continuous_lyapunov(A, -np.outer(b, b))

    def transition(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact transition over ``dt``: ``z(t+dt) | z(t) ~ N(Phi z(t), Q)``.

        ``Phi = expm(A dt)``, ``Q = int_0^dt expm(A s) b b^T expm(A s)^T ds`` by Van Loan's
        block exponential (accurate also for ``dt`` much smaller than the filter's time scale).

        Parameters
        ----------
        dt : float
            The time step (dimensionless time, units of ``1/omega_n``).

        Returns
        -------
        Phi : numpy.ndarray
            The transition matrix, shape ``(nf, nf)`` (``(0, 0)`` for white noise).
        Q : numpy.ndarray
            The covariance of the increment, shape ``(nf, nf)``.
        """
        if self.n_states == 0:
            return np.zeros((0, 0)), np.zeros((0, 0))
        return van_loan(self.drift_matrix, self.diffusion_vector, dt)


def van_loan(A: np.ndarray, b: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact transition ``(Phi, Q)`` over ``h`` of the linear SDE ``dy = A y dt + b dW``
    (A: (n, n), b: (n,)): ``Phi = expm(A h)``, ``Q = int_0^h expm(A s) b b^T expm(A s)^T ds``,
    from one block exponential (Van Loan 1978).

    Parameters
    ----------
    A : numpy.ndarray
        The drift matrix, shape ``(n, n)``.
    b : numpy.ndarray
        The diffusion vector, shape ``(n,)``.
    h : float
        The time step (dimensionless time).

    Returns
    -------
    Phi : numpy.ndarray
        The transition matrix, shape ``(n, n)``.
    Q : numpy.ndarray
        The covariance of the increment (symmetrised), shape ``(n, n)``.
    """
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = np.outer(b, b)
    M[n:, n:] = A.T
    E = expm(M * h)
    Phi = E[n:, n:].T
    Q = Phi @ E[:n, n:]
    return Phi, 0.5 * (Q + Q.T)
