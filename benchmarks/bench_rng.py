"""What one standard normal costs inside a numba kernel, per bit generator: the reference
MCS draws 2 (first-order filter) or 3 (second-order) normals per path and sub-step through
numba's ``Generator.standard_normal`` (PCG64 by default, gearpi's), against numpy's own bulk
fill, and gearpi's own inlined xoshiro256++ and ziggurat (``gearpi.mcs.rng``, session 21),
which the engine now uses. One thread, best of 3:

    .venv/bin/python benchmarks/bench_rng.py

BENCHMARKS.md, "Where the reference MCS's time goes" (session 20) and "The reference MCS's
own random numbers" (session 21).
"""

import sys
import time
from pathlib import Path

import numba as nb
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from gearpi.mcs import rng as R  # noqa: E402


@nb.njit
def _draw(rng, n, w):
    s = 0.0
    for _ in range(n):
        for i in range(w.shape[0]):
            w[i] = rng.standard_normal()
        s += w[0]
    return s


@nb.njit
def _draw_inlined(s, n, w):
    """:func:`_draw` on gearpi's stream ``s``: ``n`` fills of ``w`` by ``fill_normals``."""
    t = 0.0
    for _ in range(n):
        R.fill_normals(s, w)
        t += w[0]
    return t


def main() -> None:
    w = np.empty(1024)
    reps = 20_000
    for name in ("PCG64", "PCG64DXSM", "SFC64", "Philox", "MT19937"):
        rng = np.random.Generator(getattr(np.random, name)(1))
        _draw(rng, 10, w)  # compile
        best = min(_timed(_draw, rng, reps, w) for _ in range(3))
        bulk = _timed(rng.standard_normal, 10**7)
        print(f"{name:10s} numba kernel {best / (reps * w.size) * 1e9:5.2f} ns a normal   "
              f"numpy bulk {bulk / 1e7 * 1e9:5.2f} ns")
    s = R.chunk_state(1, 0)
    _draw_inlined(s, 10, w)
    best = min(_timed(_draw_inlined, s, reps, w) for _ in range(3))
    print(f"{'gearpi':10s} numba kernel {best / (reps * w.size) * 1e9:5.2f} ns a normal   "
          "(xoshiro256++ and ziggurat, inlined)")


def _timed(f, *args) -> float:
    t0 = time.perf_counter()
    f(*args)
    return time.perf_counter() - t0


if __name__ == "__main__":
    main()
