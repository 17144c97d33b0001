"""An independent Monte Carlo oracle for the gear pair under first-order filtered noise.

It shares nothing with gearpi but the equations (written out again here from the paper):

    dx1 = x2 dt
    dx2 = [ L(t, F) - 2 zeta x2 - k(t) f(x1) ] dt                     (eq. 8)
    dF  = -alpha F dt + gamma dW                                      (eq. 7)
    f(q) = q - 1 (q > 1), 0 (|q| <= 1), q + 1 (q < -1)                 (eq. 2)
    k(t) = low on [n t_p, n t_p + t_p/2), high on the second half     (eq. 22)
    L(t, F):  A  F_m + lam F + F_ah cos(Om t)        B  F_m + (F_ah + lam F) cos(Om t)
              C  F_m + F_ah cos((Om + lam F) t)      D  F_m + F_ah cos(Om t + lam F)

(``excitation = "force"``, c = 1.) The scheme is not gearpi's chain nor its reference: each
path's filter is sampled EXACTLY (Ornstein-Uhlenbeck transitions) at every RK4 stage time
``t, t + h/2, t + h``, and the gear is integrated by classic RK4 along that sampled path, with
``h = t_p / n`` (``n`` even, so the steps meet the stiffness switches at ``t_p / 2``; each step
uses the stiffness of its midpoint). As ``h -> 0`` it converges to the SDE's solution given
the exact noise path; it is checked in its own step by running two steps
(tests/test_independent_oracle.py, benchmarks/bench_case_c.py ``oracle``).

Randomness: chunk ``j`` of ``CHUNK`` paths seeds numba's generator with ``seed * 100003 + j``
inside its thread and runs whole, so the result is independent of the thread count.
"""

from __future__ import annotations

# numba's legacy np.random API: a per-thread generator seeded inside each chunk, which is what
# makes the oracle independent of the thread count (a Generator object per chunk would work as
# well; this keeps the oracle free of gearpi's chunk machinery)
# ruff: noqa: NPY002
import math

import numba as nb
import numpy as np

CHUNK = 2048
CASES = "ABCD"


@nb.njit(cache=True, inline="always")
def _f(q, backlash):
    if not backlash:
        return q
    if q > 1.0:
        return q - 1.0
    if q < -1.0:
        return q + 1.0
    return 0.0


@nb.njit(cache=True, inline="always")
def _load(case, t, F, F_m, F_ah, Om, lam):
    if case == 0:
        return F_m + lam * F + F_ah * math.cos(Om * t)
    if case == 1:
        return F_m + (F_ah + lam * F) * math.cos(Om * t)
    if case == 2:
        return F_m + F_ah * math.cos((Om + lam * F) * t)
    return F_m + F_ah * math.cos(Om * t + lam * F)


@nb.njit(cache=True, parallel=True)
def _simulate(n_paths, n_per_period, n_periods_save, case, zeta, F_m, F_ah, Om, lam,
              low, high, alpha, gamma, m1, m2, s1, s2, seed, lo, width, nbin, backlash):
    # lo, width, nbin: (2,) arrays, the x1 and x2 histograms' first edge, bin width, count
    t_p = 2.0 * math.pi / Om
    h = t_p / n_per_period
    # OU transition over h/2: F <- a F + b N(0, 1)
    a = math.exp(-alpha * 0.5 * h)
    b = gamma * math.sqrt((1.0 - a * a) / (2.0 * alpha))
    s_f = gamma / math.sqrt(2.0 * alpha)
    n_save = n_periods_save.shape[0]
    n_chunks = (n_paths + CHUNK - 1) // CHUNK
    hist = np.zeros((n_chunks, n_save, 2, nbin.max()), dtype=np.int64)
    mom = np.zeros((n_chunks, n_save, 4))  # sum x1, x1^2, x2, x2^2
    last = n_periods_save.max() * n_per_period
    for j in nb.prange(n_chunks):
        np.random.seed(seed * 100003 + j)
        n = min(CHUNK, n_paths - j * CHUNK)
        for _ in range(n):
            x1 = m1 + s1 * np.random.standard_normal()
            x2 = m2 + s2 * np.random.standard_normal()
            F = s_f * np.random.standard_normal()
            s = 0
            for k in range(last + 1):
                if s < n_save and k == n_periods_save[s] * n_per_period:
                    pos = (x1 - lo[0]) / width[0]
                    if pos >= 0.0 and pos < nbin[0]:
                        hist[j, s, 0, int(pos)] += 1
                    pos = (x2 - lo[1]) / width[1]
                    if pos >= 0.0 and pos < nbin[1]:
                        hist[j, s, 1, int(pos)] += 1
                    mom[j, s, 0] += x1
                    mom[j, s, 1] += x1 * x1
                    mom[j, s, 2] += x2
                    mom[j, s, 3] += x2 * x2
                    s += 1
                if k == last:
                    break
                t = k * h
                # stiffness of this step: its midpoint's half period
                ph = (k + 0.5) / n_per_period
                kk = low if ph - math.floor(ph) < 0.5 else high
                Fm = a * F + b * np.random.standard_normal()
                Fe = a * Fm + b * np.random.standard_normal()
                la = _load(case, t, F, F_m, F_ah, Om, lam)
                lm = _load(case, t + 0.5 * h, Fm, F_m, F_ah, Om, lam)
                le = _load(case, t + h, Fe, F_m, F_ah, Om, lam)
                k1x = x2
                k1v = la - 2.0 * zeta * x2 - kk * _f(x1, backlash)
                y1 = x1 + 0.5 * h * k1x
                y2 = x2 + 0.5 * h * k1v
                k2x = y2
                k2v = lm - 2.0 * zeta * y2 - kk * _f(y1, backlash)
                y1 = x1 + 0.5 * h * k2x
                y2 = x2 + 0.5 * h * k2v
                k3x = y2
                k3v = lm - 2.0 * zeta * y2 - kk * _f(y1, backlash)
                y1 = x1 + h * k3x
                y2 = x2 + h * k3v
                k4x = y2
                k4v = le - 2.0 * zeta * y2 - kk * _f(y1, backlash)
                x1 = x1 + h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
                x2 = x2 + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
                F = Fe
    return hist.sum(axis=0), mom.sum(axis=0)


def simulate(case: str, n_paths: int, n_per_period: int, save_periods, *, alpha: float,
             gamma: float | None = None, seed: int = 1, zeta: float = 0.05, F_m: float = 0.3,
             F_ah: float = 0.1, Omega_h: float = 0.65, lam: float = 0.05, low: float = 0.8,
             high: float = 1.2, mean=(0.0, 0.0), std=(0.5, 0.25),
             backlash: bool = True, x1=(-2.475, 3.475, 120), x2=(-2.975, 2.975, 120)
             ) -> dict:
    """Run the oracle.

    ``save_periods``: whole mesh periods (ints); ``gamma``: default ``sqrt(2 alpha)`` (unit
    variance); ``backlash=False``: ``f(q) = q``, the linear model; ``x1``, ``x2``: ``(first
    node, last node, n)`` of the histogram, bins of width
    ``h = (last - first) / (n - 1)`` centred on the nodes (gearpi's MCS convention, so a result
    on the same ``[grid]`` axis compares bin for bin). Returns a dict: ``x1``, ``x2`` (the
    nodes), ``pdf_x1`` (n_save, n1), ``pdf_x2`` (n_save, n2) (counts over ``n_paths h``: a path
    outside an axis counts nowhere on it), ``mean_x1``, ``var_x1``, ``mean_x2``, ``var_x2``
    (n_save,) from every path, and ``n``."""
    if n_per_period % 2:
        raise ValueError("n_per_period must be even (steps meet the stiffness switches)")
    gamma = math.sqrt(2.0 * alpha) if gamma is None else gamma
    save = np.asarray(save_periods, dtype=np.int64)
    nodes = [np.linspace(a, b, int(n)) for a, b, n in (x1, x2)]
    width = np.array([nd[1] - nd[0] for nd in nodes])
    lo = np.array([nd[0] for nd in nodes]) - 0.5 * width
    nbin = np.array([nd.size for nd in nodes], dtype=np.int64)
    hist, mom = _simulate(int(n_paths), int(n_per_period), save, CASES.index(case), zeta, F_m,
                          F_ah, Omega_h, lam, low, high, alpha, gamma, mean[0], mean[1],
                          std[0], std[1], int(seed), lo, width, nbin, bool(backlash))
    n = float(n_paths)
    m1, m2 = mom[:, 0] / n, mom[:, 2] / n
    return {"x1": nodes[0], "x2": nodes[1],
            "pdf_x1": hist[:, 0, : nbin[0]] / (n * width[0]),
            "pdf_x2": hist[:, 1, : nbin[1]] / (n * width[1]),
            "mean_x1": m1, "var_x1": mom[:, 1] / n - m1**2,
            "mean_x2": m2, "var_x2": mom[:, 3] / n - m2**2, "n": int(n_paths)}


def l1(p, q, width: float) -> float:
    """``sum |p - q| width`` of two histogram densities on the same bins."""
    return float(np.abs(np.asarray(p) - np.asarray(q)).sum() * width)


def l1_noise(p, n: int, width: float, n_other: int | None = None) -> float:
    """Expected L1 between a histogram of ``n`` paths and the truth (``n_other=None``) or an
    independent histogram of ``n_other`` paths, from sampling alone (normal approximation per
    bin: ``E|X| = sqrt(2 var / pi)``)."""
    prob = np.clip(np.asarray(p) * width, 0.0, 1.0)
    var = prob * (1.0 - prob) / n
    if n_other is not None:
        var = var * (1.0 + n / n_other)
    return float(np.sqrt(2.0 * var / math.pi).sum())
