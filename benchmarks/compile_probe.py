"""The first PI run's cost in a fresh process: import, config, and one tiny case A run whose
time is mostly numba compiling the PI kernels. Run it with an empty cache, e.g.

    rm -rf /tmp/nbc && NUMBA_CACHE_DIR=/tmp/nbc PYTHONPATH=src .venv/bin/python \
        benchmarks/compile_probe.py examples/paper.toml

(``PYTHONPATH`` on another checkout's ``src`` times that version of the code.)
"""

import sys
import time

t0 = time.time()
from gearpi.config import load_config  # noqa: E402 - the import is part of what is timed
from gearpi.pi.solver import solve_pi  # noqa: E402

cfg = load_config(sys.argv[1], ["time.end=0.05", "grid.x1={min=-2.5,max=3.5,n=25}",
                                "grid.x2={min=-2.5,max=2.5,n=19}",
                                "grid.x3={min=-5,max=5,n=9}"])
t1 = time.time()
solve_pi(cfg, progress=False)
t2 = time.time()
print(f"import+config {t1 - t0:.1f}s  first PI run (compile) {t2 - t1:.1f}s")
