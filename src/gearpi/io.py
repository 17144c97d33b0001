"""Result files: the NetCDF contract of ``docs/results.md``, written atomically.

Coordinates ``time`` (model time), ``x1``, ``x2`` (``x3``, ``x4``); variables ``pdf_x1(time,
x1)`` ... ``pdf_x1_x2(time, x1, x2)``, ``mass(time)``; attributes ``method``, ``config`` (the
full TOML), ``gearpi_version``, ``source_digest`` (:func:`source_digest`). Every PDF
integrates to 1 on its grid (trapezoid rule), up to the reported loss.
"""

from __future__ import annotations

import functools
import hashlib
import os
import platform
from pathlib import Path

import numpy as np
import xarray as xr

from . import __version__
from .checkpoint import write_atomic
from .errors import ResultError
from .grid import Grid
from .problem import Problem, as_problem

_LONG_NAMES = {
    "x1": ("q, dynamic minus static transmission error / half backlash", "1"),
    "x2": ("dq/dt", "1"),
    "x3": ("filter state x3", "1"),
    "x4": ("filter state x4", "1"),
    "time": ("model time", "1"),
}


@functools.cache
def source_digest() -> str:
    """SHA-256 of gearpi's own source (every ``.py`` file of the package, by relative path
    and bytes), as 16 hex digits: which code made a result, finer than ``gearpi_version``
    (which does not change with an edit between releases). A cached result is reused only
    under the same digest (:func:`read_cached`), so a result of older numerics is computed
    again, never shown as the current code's.

    Returns
    -------
    str
        16 hexadecimal digits; the same in every process running the same source.
    """
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def make_result(
    problem: Problem,
    method: str,
    grid: Grid,
    times,
    marginals: dict[str, np.ndarray],
    joint_x1_x2: np.ndarray,
    mass,
    data_vars: dict | None = None,
    attrs: dict | None = None,
) -> xr.Dataset:
    """Assemble a result Dataset.

    Parameters
    ----------
    problem : Problem
        The run's (a Config is turned into one); its full resolved config is stored as the
        ``config`` attribute, with its case, noise, ``t_p`` and ``[physical]`` numbers.
    method : str
        The ``method`` attribute ("pi", "mcs", "exact", ...).
    grid : Grid
        The axes of the PDFs (coordinates, model units).
    times : array_like
        Save times (n_time,), model time.
    marginals : dict of str to numpy.ndarray
        Axis name -> marginal PDF (n_time, n_axis).
    joint_x1_x2 : numpy.ndarray
        The joint PDF (n_time, n1, n2).
    mass : array_like
        Probability on the grid (n_time,).
    data_vars : dict, optional
        Extra variables, ``name -> (dims, values[, attrs])``.
    attrs : dict, optional
        Extra attributes (method statistics).

    Returns
    -------
    xarray.Dataset
        The result, following the contract of ``docs/results.md``.
    """
    problem = as_problem(problem)
    coords = {"time": np.asarray(times, dtype=float)}
    coords.update({a.name: a.nodes for a in grid.axes})
    ds = xr.Dataset(coords=coords)
    for name, (long_name, units) in _LONG_NAMES.items():
        if name in ds.coords:
            ds[name].attrs.update(long_name=long_name, units=units)
    for name, pdf in marginals.items():
        ds[f"pdf_{name}"] = (("time", name), np.asarray(pdf, dtype=float))
        ds[f"pdf_{name}"].attrs["long_name"] = f"marginal PDF of {name}"
    ds["pdf_x1_x2"] = (("time", "x1", "x2"), np.asarray(joint_x1_x2, dtype=float))
    ds["pdf_x1_x2"].attrs["long_name"] = "joint PDF of (x1, x2)"
    ds["mass"] = ("time", np.asarray(mass, dtype=float))
    ds["mass"].attrs["long_name"] = "probability mass on the grid"
    for name, (dims, values, *var_attrs) in (data_vars or {}).items():
        ds[name] = (dims, np.asarray(values), *var_attrs)
    ds.attrs.update(
        method=method,
        config=problem.config_toml,
        gearpi_version=__version__,
        source_digest=source_digest(),
        case=problem.case,
        noise=problem.noise_label,
        t_p=problem.t_p,
        t_p_units="1",  # the mesh period in the units of time (ms in physical units)
        threads=os.cpu_count() or 1,
        machine=platform.machine(),
        python=platform.python_version(),
    )
    ds.attrs.update(problem.derived)  # [physical]: the derived SI numbers
    for k, v in (attrs or {}).items():
        ds.attrs[k] = v
    return ds


def write_result(ds: xr.Dataset, path: str | Path) -> Path:
    """Write ``ds`` to ``path`` atomically: a temporary file in the same folder, fsync,
    rename, fsync of the folder. A failed write leaves no partial file behind.

    The NetCDF is serialised in memory first (results are small: marginals and one joint
    per save time), so a full disk is a plain ``OSError`` from ``os.write``. HDF5 writing
    into a full file system itself failed inside a destructor (no clean exception) in one try
    and crashed the process (segfault) in another (16 KiB tmpfs, issue 8).

    Parameters
    ----------
    ds : xarray.Dataset
        A result (:func:`make_result`).
    path : str or pathlib.Path
        The NetCDF file to write (replaced if present).

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    OSError
        The file or the folder could not be written (e.g. a full disk).
    """
    import dask

    path = Path(path)
    # with a dask.distributed client active xarray would guard the write with a distributed
    # lock keyed by the in-memory buffer, which the scheduler cannot know (RuntimeError): the
    # dataset is in memory, a local lock is all the write needs
    with dask.config.set(scheduler="synchronous"):
        data = bytes(ds.to_netcdf(engine="h5netcdf"))
    write_atomic(path, data)
    return path


def read_result(path: str | Path) -> xr.Dataset:
    """Open a gearpi result (loaded into memory); :class:`ResultError` if it is not one.

    Parameters
    ----------
    path : str or pathlib.Path
        A NetCDF file written by :func:`write_result`.

    Returns
    -------
    xarray.Dataset
        The result, loaded into memory.

    Raises
    ------
    gearpi.errors.ResultError
        The file is missing, is not a readable NetCDF file, or lacks ``pdf_x1``, ``mass``
        or the ``method`` and ``gearpi_version`` attributes.
    """
    path = Path(path)
    if not path.is_file():
        raise ResultError(f"result error: file {str(path)!r} not found")
    try:
        with xr.open_dataset(path, engine="h5netcdf") as ds:
            ds = ds.load()
    except Exception as err:  # h5py/h5netcdf raise many types for damaged files
        raise ResultError(f"result error: {path}: not a readable NetCDF file ({err})") from None
    missing = [v for v in ("pdf_x1", "mass") if v not in ds] + [
        a for a in ("method", "gearpi_version") if a not in ds.attrs
    ]
    if missing:
        raise ResultError(f"result error: {path}: not a gearpi result (missing {missing})")
    return ds


def read_cached(path: str | Path, method: str) -> xr.Dataset | None:
    """A cached result at ``path`` made by ``method`` with this source, or None when it is
    absent, unreadable, another method's or made by other code (its ``source_digest`` is not
    :func:`source_digest`'s): the caller then computes it again.

    Parameters
    ----------
    path : str or pathlib.Path
        The cached NetCDF file.
    method : str
        The method (``attrs["method"]``) the result must have been made by.

    Returns
    -------
    xarray.Dataset or None
        The result, or None.
    """
    path = Path(path)
    if not path.is_file():
        return None
    try:
        ds = read_result(path)
    except ResultError:
        return None
    if ds.attrs.get("method") != method or ds.attrs.get("source_digest") != source_digest():
        return None
    return ds
