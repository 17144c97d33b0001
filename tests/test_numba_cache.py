"""Same inputs, same bits, whether a process compiled the numba kernels or loaded them from
numba's on-disk cache (``cache=True``).

For a ``parallel=True`` kernel numba builds the prange body as a separate library and links a
copy into the kernel's own module, where LLVM optimises it again. The process that compiles
the kernel runs one copy; a process that loads the kernel from the cache runs the other. With
value-changing fast-math flags (``reassoc``, ``contract``, ...) the two copies round
differently: a PI run in the process that compiled ``pullback`` (the first run after an edit,
or the test process of a fresh checkout) differed in the last bits from the same run in any
later process. Each subprocess here uses its own empty-then-warm ``NUMBA_CACHE_DIR``."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np

from conftest import PAPER_TOML

SCRIPT = r"""
import sys
import numpy as np
from gearpi.config import load_config
from gearpi.pi.pullback import MODES, _pullback_one, pullback, step_constants
from gearpi.pi.spline import PAD, clip_and_mass

gp = load_config(sys.argv[2]).gear().params()
rng = np.random.default_rng(5)
S, n1, n2, m1, m2 = 3, 41, 31, 37, 29
coef = rng.standard_normal((S, n1 + PAD, n2 + PAD))
src = np.array([-2.5, 6.0 / (n1 - 1), -2.5, 5.0 / (n2 - 1)])
dst = np.array([-2.9, 6.3 / (m1 - 1), -2.3, 4.6 / (m2 - 1)])
fs = np.array([-0.8, 0.1, 1.3])
t, dt = 0.4, 0.05
c = step_constants(t, dt, fs, gp)
out = {}
for mode in range(len(MODES)):
    for order in (3, 5):
        q = np.empty((S, m1, m2))
        pullback(coef, q, src, dst, t, dt, fs, *c, gp, 1.01, mode, order)
        out[f"q{mode}{order}"] = q
p = rng.standard_normal((S, m1, m2))
mx1 = np.empty(m1)
out["clip"] = np.array(clip_and_mass(p, rng.random(m1), rng.random(m2), rng.random(S), mx1))
out["p"], out["mx1"] = p, mx1
hits = _pullback_one.stats.cache_hits.total()  # the one-step kernel pullback dispatches to
np.savez(sys.argv[1], hits=hits, **out)
"""


def test_compiled_and_cache_loaded_kernels_give_the_same_bits(tmp_path):
    """pullback in every mode and order, and clip_and_mass (whose _clip_slice keeps
    ``reassoc`` inside a prange: covered here), compiled in one process and cache-loaded in
    the next."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "nbcache")}
    runs = []
    for k in range(2):  # the first compiles (and fills the cache), the second loads
        f = tmp_path / f"r{k}.npz"
        subprocess.run([sys.executable, "-c", SCRIPT, str(f), str(PAPER_TOML)], env=env,
                       check=True, timeout=300)
        runs.append(dict(np.load(f)))
    assert runs[0].pop("hits") == 0 and runs[1].pop("hits") == 1  # compiled, then loaded
    diff = [k for k in runs[0] if not np.array_equal(runs[0][k], runs[1][k])]
    assert not diff, f"compiled vs cache-loaded kernels differ in {diff}"
