"""Public entry points over the engines: one function per job, config in, Dataset out."""

from __future__ import annotations

import xarray as xr

from .config import Config

METHODS = ("pi", "mcs")


class NotAvailable(RuntimeError):
    """A method whose engine has not landed yet."""


def solve(cfg: Config, method: str = "pi", *, progress: bool = True, reliability: bool = True,
          **options) -> xr.Dataset:
    """Evolve the response PDF of a configuration from its initial PDF.

    Parameters
    ----------
    cfg : gearpi.config.Config
        The run (:func:`gearpi.config.load_config`). ``[time] end = "stationary"`` runs to
        the periodic steady state (:mod:`gearpi.stationary`).
    method : {"pi", "mcs"}
        Path integration or Monte Carlo simulation.
    progress : bool
        Show a progress bar (stderr).
    reliability : bool
        Add the measures of :func:`gearpi.reliability.add_reliability` (from the PDFs; an MCS
        result also holds the same measures counted from its paths, ``*_counted``).
    **options
        Passed to the engine: MCS ``workers`` (a local dask cluster of N workers) or
        ``scheduler`` (the address of one); ``checkpoint`` (:mod:`gearpi.checkpoint`).

    Returns
    -------
    xarray.Dataset
        The result contract of ``docs/results.md``, in model (dimensionless) units:
        ``pdf_x1 (time, x1)`` ... ``pdf_x1_x2 (time, x1, x2)``, ``mass (time)``, the
        reliability measures, and the attributes ``method``, ``config``, ``t_p``, ...
        :func:`gearpi.units.to_physical` converts it to SI-based units.

    Raises
    ------
    ValueError
        An unknown ``method``.
    NotAvailable
        The method's engine cannot be imported.
    """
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
