"""The first run's cost in a fresh process: import, config, and one tiny run whose time is
mostly numba compiling the kernels: PI (case A), or with ``--mcs`` the reference MCS
(case C, 300 paths). Run it with an empty cache, e.g.

    rm -rf /tmp/nbc && NUMBA_CACHE_DIR=/tmp/nbc PYTHONPATH=src .venv/bin/python \
        benchmarks/compile_probe.py examples/paper.toml [--mcs]

(``PYTHONPATH`` on another checkout's ``src`` times that version of the code.)
"""

import sys
import time

t0 = time.time()
from gearpi.config import load_config  # noqa: E402 - the import is part of what is timed
from gearpi.mcs import solve_mcs  # noqa: E402
from gearpi.pi.solver import solve_pi  # noqa: E402

if "--mcs" in sys.argv[2:]:
    cfg = load_config(sys.argv[1], ["model.case='C'", "time.end=0.05", "mcs.n_samples=300",
                                    "mcs.scheme='reference'"])
    what, solve = "MCS", solve_mcs
else:
    cfg = load_config(sys.argv[1], ["time.end=0.05", "grid.x1={min=-2.5,max=3.5,n=25}",
                                    "grid.x2={min=-2.5,max=2.5,n=19}",
                                    "grid.x3={min=-5,max=5,n=9}"])
    what, solve = "PI", solve_pi
t1 = time.time()
solve(cfg, progress=False)
t2 = time.time()
print(f"import+config {t1 - t0:.1f}s  first {what} run (compile) {t2 - t1:.1f}s")
