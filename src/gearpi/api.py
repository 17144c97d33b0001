"""Public entry points over the engines: one function per job, config in, Dataset out."""

from __future__ import annotations

import xarray as xr

from .config import Config

METHODS = ("pi", "mcs")


class NotAvailable(RuntimeError):
    """A method whose engine has not landed yet."""


def solve(cfg: Config, method: str = "pi", *, progress: bool = True, reliability: bool = True,
          **options) -> xr.Dataset:
    """Evolve the response PDF of ``cfg`` with ``method`` (``"pi"`` or ``"mcs"``) and return
    the result Dataset of the contract in docs/results.md. ``options`` go to the engine (MCS:
    ``workers``, ``scheduler``). ``reliability``: add the measures of
    :func:`gearpi.reliability.add_reliability` (from the PDFs; an MCS result also holds the
    same measures counted from its paths, ``*_counted``). ``[time] end = "stationary"`` runs
    to the periodic steady state (:mod:`gearpi.stationary`)."""
    if method == "pi":
        try:
            from .pi import solve_pi as engine
        except ImportError:
            raise NotAvailable("method 'pi' is not available yet") from None
    elif method == "mcs":
        try:
            from .mcs import solve_mcs as engine
        except ImportError:
            raise NotAvailable("method 'mcs' is not available yet") from None
    else:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    ds = engine(cfg, progress=progress, **options)
    if reliability:
        from .reliability import add_reliability

        ds = add_reliability(ds)
    return ds
