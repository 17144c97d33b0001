"""Monte Carlo simulation of the gear SDE: chunked, streaming numba ensembles, reproducible
from one seed whatever the number of threads or dask workers (issue 3).

``solve_mcs(problem)`` returns the result Dataset of docs/results.md; the schemes ("rkm", the
chain PI approximates, and "reference", an independent fine scheme) are described in
:mod:`gearpi.mcs.kernels`; ``reference_step_bias(problem)`` measures the reference's own step
error by coupling (:mod:`gearpi.mcs.step_bias`).
"""

from .engine import make_plan, memory_estimate
from .kernels import SCHEMES
from .rng import chunk_states
from .solve import solve_mcs
from .step_bias import reference_step_bias

__all__ = ["SCHEMES", "chunk_states", "make_plan", "memory_estimate", "reference_step_bias",
           "solve_mcs"]
