"""Public entry points over the engines: one function per job, config in, Dataset out."""

from __future__ import annotations

import xarray as xr

from .config import Config
from .mcs import solve_mcs
from .mcs.stationary import solve_mcs_stationary
from .pi import solve_pi
from .pi.stationary import solve_pi_stationary
from .reliability import add_reliability

METHODS = ("pi", "mcs")
#: (method, to the steady state) -> the function that runs it
ENGINES = {("pi", False): solve_pi, ("pi", True): solve_pi_stationary,
           ("mcs", False): solve_mcs, ("mcs", True): solve_mcs_stationary}


def solve(cfg: Config, method: str = "pi", *, progress: bool = True, reliability: bool = True,
          **options) -> xr.Dataset:
    """Evolve the response PDF of ``cfg`` with ``method`` (``"pi"`` or ``"mcs"``) and return
    the result Dataset of the DESIGN.md contract. ``options`` go to the engine (MCS:
    ``workers``, ``scheduler``). ``reliability``: add the measures of
    :func:`gearpi.reliability.add_reliability` (from the PDFs; an MCS result also holds the
    same measures counted from its paths, ``*_counted``). ``[time] end = "stationary"`` runs
    to the periodic steady state (:mod:`gearpi.stationary`)."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    engine = ENGINES[method, cfg.time.stationary]
    ds = engine(cfg, progress=progress, **options)
    if reliability:
        ds = add_reliability(ds)
    return ds
