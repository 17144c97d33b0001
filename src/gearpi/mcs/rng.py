"""The Monte Carlo engine's random numbers: xoshiro256++ bit streams and standard normals by a
256-layer ziggurat, inlined into the numba kernels.

Why not numba's ``numpy.random.Generator``: its ``standard_normal`` calls the bit generator
through a function pointer that LLVM cannot inline, 9.6-12.8 ns a normal on the 2-core
machine, 62-81 % of a reference sub-step (BENCHMARKS.md, "Where the reference MCS's time goes";
``benchmarks/bench_rng.py``). Here the generator state lives in four local ``uint64`` and the
fast path of a normal is one 64-bit draw, a table look-up and a compare (2.2-2.7 ns a
normal, ``benchmarks/bench_rng.py``).

**Bit stream** -- xoshiro256++ (Blackman and Vigna, "Scrambled linear pseudorandom number
generators", ACM TOMS 47, 2021): 256 bits of state, period ``2^256 - 1``, passes BigCrush and
PractRand. One output::

    r = rotl(s0 + s3, 23) + s0;  t = s1 << 17
    s2 ^= s0;  s3 ^= s1;  s1 ^= s2;  s0 ^= s3;  s2 ^= t;  s3 = rotl(s3, 45)

Chunk ``k`` of a run with seed ``seed`` starts from
``SeedSequence(seed, spawn_key=(k,)).generate_state(4, uint64)`` -- the ``k``-th child of
``SeedSequence(seed).spawn(...)``, built in O(1) -- so the result depends on the seed and the
chunk layout only, never on the thread count. numpy's ``SeedSequence`` hashes the key, so the
chunks' starting points are independent 256-bit draws: two chunks' streams of ``L`` outputs
overlap with probability about ``n_chunks^2 L / 2^256``. (The all-zero state, a fixed point of
the generator, has probability ``2^-256``.)

**Normals** -- Marsaglia and Tsang's ziggurat ("The ziggurat method for generating random
variables", J. Stat. Softw. 5(8), 2000) with ``N = 256`` layers of equal area ``v`` under
``f(x) = exp(-x^2/2)``: layer boundaries ``X_0 = v / f(r)``, ``X_1 = r = 3.6541528853610088``,
``X_{i+1} = f^{-1}(f(X_i) + v / X_i)``, ``X_N = 0``, with
``v = r f(r) + sqrt(pi/2) erfc(r / sqrt 2)`` (base strip plus tail). One 64-bit output gives
the layer ``i`` (low 8 bits) and a signed 56-bit ``j`` (the rest, arithmetic shift: the sign
without a branch); ``x = j X_i / 2^55``. Accepted at once when ``|x| < X_{i+1}`` (98.8 % of
draws); layer 0 beyond ``r`` samples the tail (Marsaglia 1964: ``x = -ln(U1)/r``,
``y = -ln(U2)``, accept if ``2y > x^2``, return ``r + x``), any other layer accepts ``x`` if a
uniform height in ``[f(X_i), f(X_{i+1})]`` lies under ``f(x)``; a rejection starts over. The
tables are computed here at import (:func:`ziggurat_tables`), and the layers' closure
``f(X_{N-1}) + v / X_{N-1} = 1`` holds to 4e-15.

numba's on-disk cache keys a kernel on its own file only: the kernels that inline these
functions (:mod:`.kernels`, :mod:`.step_bias`) carry ``RNG_REVISION``, bumped with every
change here.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from scipy.special import erfc

#: layers of the ziggurat
N_LAYERS = 256
#: the base strip's right edge for 256 layers (Marsaglia and Tsang 2000, Table 1)
R_TAIL = 3.6541528853610088
#: 2^55: the signed 56-bit integer of a draw maps to [-1, 1) by this scale
_SCALE = 2.0**55


def ziggurat_tables(r: float = R_TAIL, n: int = N_LAYERS) -> tuple[np.ndarray, ...]:
    """The ziggurat's tables (module docstring).

    Parameters
    ----------
    r : float
        The base strip's right edge (the tail starts there).
    n : int
        Layers.

    Returns
    -------
    tuple of numpy.ndarray
        ``k`` (n,) int64, the accept-at-once bound ``X_{i+1} / X_i * 2^55``; ``w`` (n,) float64,
        ``X_i / 2^55``; ``f`` (n + 1,) float64, ``exp(-X_i^2 / 2)``; ``x`` (n + 1,) float64, the
        boundaries ``X_0 > X_1 = r > ... > X_n = 0``.

    Raises
    ------
    ValueError
        ``r`` does not close the layers for ``n`` (``f(X_{n-1}) + v / X_{n-1}`` off 1 by more
        than 1e-12).
    """
    v = r * math.exp(-0.5 * r * r) + math.sqrt(math.pi / 2.0) * float(erfc(r / math.sqrt(2.0)))
    x = np.zeros(n + 1)
    x[0], x[1] = v / math.exp(-0.5 * r * r), r
    for i in range(1, n - 1):
        x[i + 1] = math.sqrt(-2.0 * math.log(math.exp(-0.5 * x[i] ** 2) + v / x[i]))
    closure = math.exp(-0.5 * x[n - 1] ** 2) + v / x[n - 1] - 1.0
    if abs(closure) > 1e-12:
        raise ValueError(f"ziggurat: r = {r} does not close {n} layers (off by {closure:.3g})")
    k = np.array([int(x[i + 1] / x[i] * _SCALE) for i in range(n)], np.int64)
    return k, x[:n] / _SCALE, np.exp(-0.5 * x * x), x


_K, _W, _F, _ = ziggurat_tables()


def chunk_state(seed: int, k: int) -> np.ndarray:
    """Starting state of chunk ``k``'s stream (module docstring).

    Parameters
    ----------
    seed : int
        The run's seed (``[mcs] seed``), >= 0.
    k : int
        The chunk's index, >= 0.

    Returns
    -------
    numpy.ndarray
        Shape (4,), uint64, the xoshiro256++ state.
    """
    return np.random.SeedSequence(seed, spawn_key=(k,)).generate_state(4, np.uint64)


def chunk_states(seed: int, first: int, count: int) -> np.ndarray:
    """:func:`chunk_state` of chunks ``first .. first + count - 1``.

    Parameters
    ----------
    seed : int
        The run's seed.
    first : int
        The first chunk's index.
    count : int
        Chunks.

    Returns
    -------
    numpy.ndarray
        Shape (count, 4), uint64, one stream state a row (advanced in place by the kernels).
    """
    out = np.empty((count, 4), np.uint64)
    for j in range(count):
        out[j] = chunk_state(seed, first + j)
    return out


@nb.njit(cache=True, inline="always")
def _rotl(x, k):
    return (x << np.uint64(k)) | (x >> np.uint64(64 - k))


@nb.njit(cache=True, inline="always")
def load(s):
    """The state ``s`` ((4,) uint64 array) as a tuple of four locals."""
    return (s[0], s[1], s[2], s[3])


@nb.njit(cache=True, inline="always")
def store(s, st):
    """Write the state tuple ``st`` back into the (4,) uint64 array ``s``."""
    s[0], s[1], s[2], s[3] = st[0], st[1], st[2], st[3]


@nb.njit(cache=True, inline="always")
def next_u64(st):
    """One xoshiro256++ output and the advanced state: ``(r, st)``, ``r`` uint64."""
    s0, s1, s2, s3 = st
    r = _rotl(s0 + s3, 23) + s0
    t = s1 << np.uint64(17)
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = _rotl(s3, 45)
    return r, (s0, s1, s2, s3)


@nb.njit(cache=True, inline="always")
def uniform(st):
    """A uniform double on ``[0, 1)`` (the top 53 bits) and the advanced state."""
    r, st = next_u64(st)
    return np.float64(np.int64(r >> np.uint64(11))) * (1.0 / 9007199254740992.0), st


@nb.njit(cache=True, inline="always")
def normal(st):
    """A standard normal by the ziggurat (module docstring) and the advanced state:
    ``(x, st)``. Only the accept-at-once test (98.8 % of draws) is inlined; the rest is
    :func:`_normal_rest`, a call, which keeps the kernels that draw normals in several places
    small to compile."""
    r, st = next_u64(st)
    i = np.intp(r & np.uint64(0xFF))
    j = np.int64(r) >> np.int64(8)
    if abs(j) < _K[i]:
        return np.float64(j) * _W[i], st
    return _normal_rest(r, st)


@nb.njit(cache=True)
def _normal_rest(r, st):
    """:func:`normal` from a draw ``r`` that failed the accept-at-once test: the tail (layer
    0), the wedge test, and on rejection fresh draws (the same draws in the same order as one
    loop over all three tests)."""
    while True:
        i = np.intp(r & np.uint64(0xFF))
        j = np.int64(r) >> np.int64(8)
        x = np.float64(j) * _W[i]
        if abs(j) < _K[i]:
            return x, st
        if i == 0:  # the tail beyond r
            while True:
                u1, st = uniform(st)
                u2, st = uniform(st)
                xx = -math.log(1.0 - u1) / R_TAIL
                yy = -math.log(1.0 - u2)
                if yy + yy > xx * xx:
                    return (-(R_TAIL + xx) if j < 0 else R_TAIL + xx), st
        u, st = uniform(st)
        if _F[i] + u * (_F[i + 1] - _F[i]) < math.exp(-0.5 * x * x):
            return x, st
        r, st = next_u64(st)


@nb.njit(cache=True)
def fill_normals(s, out):
    """Fill ``out`` (1-D float64) with standard normals from stream ``s`` ((4,) uint64,
    advanced in place)."""
    st = load(s)
    for i in range(out.shape[0]):
        out[i], st = normal(st)
    store(s, st)


@nb.njit(cache=True)
def fill_u64(s, out):
    """Fill ``out`` (1-D uint64) with the raw xoshiro256++ outputs of stream ``s`` (advanced in
    place)."""
    st = load(s)
    for i in range(out.shape[0]):
        out[i], st = next_u64(st)
    store(s, st)
