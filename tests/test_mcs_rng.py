"""The MCS's random numbers (gearpi.mcs.rng): the xoshiro256++ bit stream against an
independent big-integer implementation of its recurrence, the ziggurat's tables against the
equal-area construction, and the normals against the exact law (a chi-square over
equiprobable cells, the tails, the moments), with the sampling error of each statistic
stated."""

from __future__ import annotations

import math

import numpy as np
from scipy import stats
from scipy.special import erfc

from gearpi.mcs import rng as R

MASK = (1 << 64) - 1


def _xoshiro256pp(state, n):
    """The reference recurrence (Blackman and Vigna 2021) in Python integers."""
    s = [int(v) for v in state]

    def rotl(x, k):
        return ((x << k) | (x >> (64 - k))) & MASK

    out = []
    for _ in range(n):
        out.append((rotl((s[0] + s[3]) & MASK, 23) + s[0]) & MASK)
        t = (s[1] << 17) & MASK
        s[2] ^= s[0]
        s[3] ^= s[1]
        s[1] ^= s[2]
        s[0] ^= s[3]
        s[2] ^= t
        s[3] = rotl(s[3], 45)
    return out, s


def test_bit_stream_is_xoshiro256pp():
    """5000 outputs of a spawned state and of the state (1, 2, 3, 4), whose first output is
    rotl(1 + 4, 23) + 1 = 41943041 by hand; the state advances in place to the reference's."""
    for state in (R.chunk_state(2026, 7), np.array([1, 2, 3, 4], np.uint64)):
        want, end = _xoshiro256pp(state, 5000)
        s = state.copy()
        got = np.empty(5000, np.uint64)
        R.fill_u64(s, got)
        assert [int(v) for v in got] == want
        assert [int(v) for v in s] == end
    got = np.empty(1, np.uint64)
    R.fill_u64(np.array([1, 2, 3, 4], np.uint64), got)
    assert int(got[0]) == (5 << 23) + 1


def test_ziggurat_layers_have_equal_area():
    """Every layer i >= 1 (the rectangle [0, X_i] x [f(X_i), f(X_{i+1})]) has the base strip's
    area v = r f(r) + int_r^inf f, to 1e-12 relative (the recurrence defines each boundary by
    this area; the top layer, which the recurrence does not set, carries the closure error of
    r's 17 digits: 3e-15 absolute, 7e-13 relative), and the accept-at-once bounds are the
    boundary ratios."""
    k, w, f, x = R.ziggurat_tables()
    r = R.R_TAIL
    v = r * math.exp(-0.5 * r * r) + math.sqrt(math.pi / 2) * erfc(r / math.sqrt(2))
    assert x[1] == r and x[-1] == 0.0 and np.all(np.diff(x) < 0)
    area = x[1:-1] * (f[2:] - f[1:-1])
    np.testing.assert_allclose(area, v, rtol=1e-12)
    assert x[0] * math.exp(-0.5 * r * r) == np.float64(v)
    np.testing.assert_allclose(k / 2.0**55, x[1:] / x[:-1], rtol=1e-15, atol=2.0**-55)
    np.testing.assert_allclose(w * 2.0**55, x[:-1], rtol=1e-15)


def test_normals_have_the_normal_law():
    """2^22 normals of one stream: a chi-square over 1000 equiprobable cells (the ziggurat's
    layer edges fall inside the cells, so a wrong wedge or layer shows), P(|x| > r) (the tail
    sampler alone makes those), P(|x| > 4.5), the first four moments, and the law of |x|
    beyond r over 2^25 normals (Kolmogorov-Smirnov against the truncated normal). Thresholds:
    the chi-square's 0.9999 quantile; 5 binomial standard errors for the tails; 5 standard
    errors of the sample moments (sd of the mean 1/sqrt(n), of the variance sqrt(2/n), of the
    third moment sqrt(15/n), of the fourth sqrt(96/n)); the KS statistic's 0.999 quantile
    1.95 / sqrt(n_tail). The seed is fixed, so the test is deterministic; a fair generator
    fails one of these with probability below 1e-3. Mutations it catches: the wedge test
    dropped, the layer index from other bits, the tail's rejection step dropped, the tail's
    scale off by 20 %."""
    n = 1 << 22
    x = np.empty(n)
    R.fill_normals(R.chunk_state(17, 0), x)
    edges = stats.norm.ppf(np.linspace(0.0, 1.0, 1001))
    counts = np.histogram(x, edges)[0]
    chi2 = ((counts - n / 1000) ** 2 / (n / 1000)).sum()
    assert chi2 < stats.chi2.ppf(0.9999, 999)
    for a in (R.R_TAIL, 4.5):
        p = 2 * stats.norm.sf(a)
        assert abs((np.abs(x) > a).mean() - p) < 5 * math.sqrt(p * (1 - p) / n)
    assert abs(x.mean()) < 5 / math.sqrt(n)
    assert abs(x.var() - 1.0) < 5 * math.sqrt(2 / n)
    assert abs((x**3).mean()) < 5 * math.sqrt(15 / n)
    assert abs((x**4).mean() - 3.0) < 5 * math.sqrt(96 / n)
    s, tail = R.chunk_state(17, 1), [np.abs(x[np.abs(x) > R.R_TAIL])]
    for _ in range(7):  # 2^25 normals in all: ~8600 from the tail sampler
        R.fill_normals(s, x)
        tail.append(np.abs(x[np.abs(x) > R.R_TAIL]))
    tail = np.concatenate(tail)
    assert tail.size > 7000
    truncated = stats.truncnorm(R.R_TAIL, np.inf)
    assert stats.kstest(tail, truncated.cdf).statistic < 1.95 / math.sqrt(tail.size)


def test_streams_of_chunks_differ_and_repeat():
    """Two chunks' streams share no output among their first 10^5 (a common value has
    probability ~1e-9 for independent 64-bit draws); the same state gives the same normals."""
    a, b = np.empty(100_000, np.uint64), np.empty(100_000, np.uint64)
    R.fill_u64(R.chunk_state(5, 0), a)
    R.fill_u64(R.chunk_state(5, 1), b)
    assert np.intersect1d(a, b).size == 0
    x, y = np.empty(1000), np.empty(1000)
    R.fill_normals(R.chunk_state(5, 3), x)
    R.fill_normals(R.chunk_state(5, 3), y)
    np.testing.assert_array_equal(x, y)
