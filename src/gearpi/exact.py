"""Exact Gaussian response of the LINEAR model (backlash disabled), cases A and B.

With ``f(q) = q`` the state ``x = (x1, x2, z...)`` obeys the linear SDE
``dx = (M(t) x + a(t)) dt + B(t) dW`` and stays Gaussian from a Gaussian start. Its mean and
covariance follow the moment ODEs

    m' = M(t) m + a(t),        P' = M(t) P + P M(t)^T + B(t) B(t)^T,

integrated here to near machine precision between stiffness switches (so the square wave's
jumps are hit exactly). :func:`chain_moments` gives instead the exact moments of the discrete
Markov chain that PI and MCS ``"rkm"`` realise (:mod:`gearpi.model.sde`), so a method can be
tested without its time-discretisation bias.

Initial law: ``(x1, x2)`` Gaussian from ``[initial]``, filter stationary and independent.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from .defaults import EXACT_ATOL, EXACT_RTOL
from .io import make_result
from .model.gear import mesh_stiffness_piece, white_noise_gain, white_noise_variance
from .model.sde import gear_rk4_step
from .problem import Problem, as_problem
from .schedule import breakpoints


def _require_linear(problem: Problem) -> None:
    if problem.gear.backlash:
        raise ValueError("exact moments need the linear model: set model.backlash.enabled = false")
    if problem.case not in ("A", "B"):
        raise ValueError(f"exact moments exist for cases A and B only, not {problem.case!r}")


def initial_moments(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """Mean (d,) and covariance (d, d) at t = 0: eq. (20) for (x1, x2), filter stationary.

    Parameters
    ----------
    problem : Problem
        The run (a Config is turned into one).

    Returns
    -------
    mean : numpy.ndarray
        Shape (d,), ``d = 2 + `` the filter's states: ``(x1, x2, z...)``, model units.
    cov : numpy.ndarray
        Shape (d, d): ``[initial] std`` squared on (x1, x2), the filter's stationary
        covariance on z, independent.
    """
    problem = as_problem(problem)
    flt = problem.noise
    d = 2 + flt.n_states
    m = np.zeros(d)
    m[:2] = problem.initial_mean
    P = np.zeros((d, d))
    P[0, 0], P[1, 1] = (s**2 for s in problem.initial_std)
    P[2:, 2:] = flt.stationary_covariance()
    return m, P


def linear_system(
    problem: Problem, t: float, tref: float | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``M(t)`` (d, d), ``a(t)`` (d,), ``B(t)`` (d,) of the linear SDE at time ``t`` (stiffness
    on the piece containing ``tref``, default ``t``).

    Parameters
    ----------
    problem : Problem
        The run (linear model).
    t : float
        The time (model time).
    tref : float, optional
        A time on the stiffness piece to use (the square wave jumps at the piece ends);
        default ``t``.

    Returns
    -------
    M : numpy.ndarray
        Shape (d, d), the drift matrix, ``d = 2 + `` the filter's states.
    a : numpy.ndarray
        Shape (d,), the drift's constant part (the mean and harmonic loads on x2).
    B : numpy.ndarray
        Shape (d,), the diffusion vector: on x2 for white noise, on the filter states
        otherwise.
    """
    gp = problem.gear.params()
    flt = problem.noise
    nf = flt.n_states
    d = 2 + nf
    cosw = math.cos(gp.Omega_h * t)
    M = np.zeros((d, d))
    M[0, 1] = 1.0
    M[1, 0] = -mesh_stiffness_piece(t, t if tref is None else tref, gp)
    M[1, 1] = -2.0 * gp.zeta
    a = np.zeros(d)
    a[1] = gp.F_m + gp.F_ah * gp.c * cosw
    B = np.zeros(d)
    noise_gain = gp.lam if gp.case == 0 else gp.lam * gp.c * cosw
    if nf == 0:
        B[1] = white_noise_gain(t, gp)
    else:
        M[1, 2 + flt.out] = noise_gain
        M[2:, 2:] = flt.drift_matrix
        B[2:] = flt.diffusion_vector
    return M, a, B


def gaussian_moments(problem: Problem, times) -> tuple[np.ndarray, np.ndarray]:
    """Exact mean (n_t, d) and covariance (n_t, d, d) at model ``times`` (sorted, >= 0).

    Parameters
    ----------
    problem : Problem
        The run (a Config is turned into one): linear, case A or B.
    times : array_like
        Shape (n_t,), sorted, >= 0 (model time).

    Returns
    -------
    mean : numpy.ndarray
        Shape (n_t, d), ``d = 2 + `` the filter's states, model units.
    cov : numpy.ndarray
        Shape (n_t, d, d), symmetrised.

    Raises
    ------
    ValueError
        Backlash enabled, or case C or D.
    """
    problem = as_problem(problem)
    _require_linear(problem)
    times = np.asarray(times, dtype=float)
    m, P = initial_moments(problem)
    d = m.size

    def rhs(t, y, tref):
        M, a, B = linear_system(problem, t, tref)
        Pm = y[d:].reshape(d, d)
        return np.concatenate([M @ y[:d] + a, (M @ Pm + Pm @ M.T + np.outer(B, B)).ravel()])

    stops = np.union1d(breakpoints(problem, float(times.max(initial=0.0))), times)
    y = np.concatenate([m, P.ravel()])
    out_m, out_P = np.empty((times.size, d)), np.empty((times.size, d, d))
    for t0, t1 in zip(stops[:-1], stops[1:], strict=True):
        # the stiffness of the interval's own piece (its jumps are at the ends)
        sol = solve_ivp(rhs, (t0, t1), y, method="DOP853", rtol=EXACT_RTOL, atol=EXACT_ATOL,
                        args=(0.5 * (t0 + t1),))
        y = sol.y[:, -1]
        _store(times, t1, y, d, out_m, out_P)
    _store(times, 0.0, np.concatenate([m, P.ravel()]), d, out_m, out_P)
    return out_m, out_P


def _store(times, t, y, d, out_m, out_P):
    for i in np.flatnonzero(np.isclose(times, t, rtol=1e-13, atol=1e-13)):
        out_m[i] = y[:d]
        out_P[i] = 0.5 * (y[d:].reshape(d, d) + y[d:].reshape(d, d).T)


def chain_moments(problem: Problem, step_times) -> tuple[np.ndarray, np.ndarray]:
    """Exact mean (n, d) and covariance (n, d, d) of THE discrete chain of
    :mod:`gearpi.model.sde` (Strang: ``Z(dt/2) X(dt) Z(dt/2)``) at ``step_times``, with
    ``X(dt)`` as ``[pi] substeps`` RK4 steps of ``dt / substeps`` and ``[pi] chain``'s factor
    on ``F_s`` (issue 17).

    Parameters
    ----------
    problem : Problem
        The run (a Config is turned into one): linear, case A or B.
    step_times : array_like
        Shape (n,), the chain's step times from the first (model time), increasing.

    Returns
    -------
    mean : numpy.ndarray
        Shape (n, d), ``d = 2 + `` the filter's states; row 0 the initial mean.
    cov : numpy.ndarray
        Shape (n, d, d), symmetrised.

    Raises
    ------
    ValueError
        Backlash enabled, or case C or D.
    """
    problem = as_problem(problem)
    _require_linear(problem)
    step_times = np.asarray(step_times, dtype=float)
    gp = problem.gear.params()
    flt = problem.noise
    d = 2 + flt.n_states
    m, P = initial_moments(problem)
    out_m, out_P = [m], [P]
    chain = problem.pi.chain
    for t, t1 in zip(step_times[:-1], step_times[1:], strict=True):
        dt = t1 - t
        G, g = _affine_gear_step(t, dt, gp, flt.out, d, problem.pi.substeps,
                                 _forcing_factor(chain, flt, gp, t, dt, problem.case))
        m, P = _z_half_step(problem, t, 0.5 * dt, m, P)
        m, P = G @ m + g, G @ P @ G.T
        m, P = _z_half_step(problem, t + 0.5 * dt, 0.5 * dt, m, P)
        out_m.append(m)
        out_P.append(0.5 * (P + P.T))
    return np.array(out_m), np.array(out_P)


def _z_half_step(problem, t, h, m, P):
    """Moments after ``Z(h)`` from ``t``: exact filter transition, or white noise on x2."""
    flt = problem.noise
    d = m.size
    G, noise = np.eye(d), np.zeros((d, d))
    if flt.n_states:
        G[2:, 2:], noise[2:, 2:] = flt.transition(h)
    else:
        noise[1, 1] = white_noise_variance(t, h, problem.gear.params())
    return G @ m, G @ P @ G.T + noise


def _forcing_factor(chain, flt, gp, t, dt, case) -> float:
    """The factor the chain puts on ``F_s`` in the gear step of cases A and B: 1 for the
    frozen chain, :func:`gearpi.model.sde.forcing_match_factor` for the matched one (its
    stage factors are ``c`` = that, ``a = 1``: :func:`gearpi.model.sde.chain_factors`)."""
    if chain == "frozen":
        return 1.0
    from .model.sde import chain_factors

    cf, af = chain_factors(chain, flt, gp.lam, t + 0.5 * dt, dt, np.array([t]), case)
    if not (np.all(af == 1.0) and np.all(cf == cf.flat[0])):  # not a chain of cases A, B
        raise ValueError(f"chain = {chain!r}: the exact chain moments take a factor on F_s")
    return float(cf.flat[0])


def _affine_gear_step(t, dt, gp, out, d, m=1, fs_factor=1.0):
    """``X(dt)`` of the linear model as ``x -> G x + g`` on the full state (z unchanged), in
    ``m`` RK4 steps of ``dt / m`` (each with the stiffness piece of the whole step: a step
    never straddles a switch; :func:`gearpi.model.gear.mesh_stiffness_piece` picks the piece by
    the sub-step's own midpoint, inside the step's piece), the gear driven by ``fs_factor``
    times the filter output (the chain's, :func:`_forcing_factor`)."""
    h = dt / m

    def step(x):
        fs = fs_factor * x[2 + out] if d > 2 else 0.0
        y = x.copy()
        for j in range(m):
            y[:2] = gear_rk4_step(t + j * h, h, y[0], y[1], fs, gp)
        return y

    g = step(np.zeros(d))
    G = np.column_stack([step(e) - g for e in np.eye(d)])
    return G, g


def solve_exact(problem: Problem):
    """The linear model's exact Gaussian PDFs (every marginal and the joint (x1, x2)).

    Parameters
    ----------
    problem : Problem
        The run (a Config is turned into one): linear (backlash disabled), case A or B.

    Returns
    -------
    xarray.Dataset
        The PDFs on the problem's grid at its save times, a result of the contract
        (:func:`gearpi.io.make_result`, method "exact"), model units.

    Raises
    ------
    ValueError
        Backlash enabled, or case C or D.
    """
    from scipy.stats import multivariate_normal

    problem = as_problem(problem)
    grid = problem.grid
    times = list(problem.save_times)
    mean, cov = gaussian_moments(problem, times)
    marg = {ax.name: np.stack([gaussian_marginal_pdf(m[i], c[i, i], ax.nodes)
                               for m, c in zip(mean, cov, strict=True)])
            for i, ax in enumerate(grid.axes)}
    g = np.stack(np.meshgrid(grid["x1"].nodes, grid["x2"].nodes, indexing="ij"), -1)
    joint = np.stack([multivariate_normal(m[:2], c[:2, :2]).pdf(g)
                      for m, c in zip(mean, cov, strict=True)])
    mass = np.trapezoid(marg["x1"], grid["x1"].nodes, axis=-1)
    return make_result(problem, "exact", grid, times, marg, joint, mass)


def gaussian_marginal_pdf(mean: float, var: float, x) -> np.ndarray:
    """Normal density N(mean, var) at ``x``.

    Parameters
    ----------
    mean : float
        The mean.
    var : float
        The variance, > 0.
    x : array_like
        The points, in the units of ``mean``.

    Returns
    -------
    numpy.ndarray
        The density at ``x``, its shape, per unit of ``x``.
    """
    x = np.asarray(x, dtype=float)
    return np.exp(-0.5 * (x - mean) ** 2 / var) / math.sqrt(2.0 * math.pi * var)
