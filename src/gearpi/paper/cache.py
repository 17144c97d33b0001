"""Results cached by config hash: ``DIR/results/<hash>.nc``, one file per (method, config).

The hash is :func:`gearpi.sweep.point_hash` (SHA-256 of the method and the full TOML config), so
a rerun with the same settings reads the file instead of recomputing, and any changed setting
(grid, dt, samples, seed, time) gives a new file. A cached file is used only when its stored
method and config match the run exactly.
"""

from __future__ import annotations

import hashlib
import pickle
from dataclasses import dataclass
from pathlib import Path

import xarray as xr

from ..io import read_cached, write_result
from ..sweep import point_hash
from .catalogue import Run

#: attribute holding the wall time (s) the paper runner measured around the solver call
WALL_ATTR = "paper_wall_s"
#: ... and the CPU time (s) of the process over that call (all threads)
CPU_ATTR = "paper_cpu_s"


@dataclass(frozen=True)
class ResultCache:
    """The folder ``DIR/results``."""

    folder: Path

    def path(self, run: Run) -> Path:
        """The run's file: :func:`gearpi.sweep.point_hash` of its config and method.

        Parameters
        ----------
        run : gearpi.paper.catalogue.Run
            The run.

        Returns
        -------
        pathlib.Path
            ``folder / HASH.nc``.
        """
        return self.folder / f"{point_hash(run.cfg, run.method)}.nc"

    def load(self, run: Run) -> xr.Dataset | None:
        """The cached result of ``run``, or None (absent, unreadable or another config).

        Parameters
        ----------
        run : gearpi.paper.catalogue.Run
            The run.

        Returns
        -------
        xarray.Dataset or None
            The result.
        """
        ds = read_cached(self.path(run), run.method)
        return ds if ds is not None and ds.attrs.get("config") == run.cfg.to_toml() else None

    def store(self, run: Run, ds: xr.Dataset, wall_s: float, cpu_s: float) -> Path:
        """Write ``ds`` (with the measured wall and CPU times) atomically to the run's file.

        Parameters
        ----------
        run : gearpi.paper.catalogue.Run
            The run.
        ds : xarray.Dataset
            Its result (the times are added to its attributes).
        wall_s, cpu_s : float
            Measured wall-clock and CPU time of the run, s.

        Returns
        -------
        pathlib.Path
            The file written.
        """
        ds.attrs[WALL_ATTR] = float(wall_s)
        ds.attrs[CPU_ATTR] = float(cpu_s)
        return write_result(ds, self.path(run))

    # -- non-NetCDF objects (the deterministic basins of Fig. 2) ---------------------------------
    def object_path(self, kind: str, key: str) -> Path:
        """The pickle file of ``(kind, key)``.

        Parameters
        ----------
        kind : str
            The object's kind (file name prefix, e.g. ``"basins"``).
        key : str
            Its identity (hashed into the file name, and stored to be checked on loading).

        Returns
        -------
        pathlib.Path
            ``folder / KIND_HASH.pkl``.
        """
        digest = hashlib.sha256(f"{kind}\n{key}".encode()).hexdigest()[:16]
        return self.folder / f"{kind}_{digest}.pkl"

    def load_object(self, kind: str, key: str):
        """A pickled object this runner stored under ``(kind, key)``, or None.

        Parameters
        ----------
        kind : str
            The object's kind (file name prefix, e.g. ``"basins"``).
        key : str
            Its identity (hashed into the file name, and stored to be checked on loading).

        Returns
        -------
        object or None
            The object, or None (absent, unreadable, or stored under another key).
        """
        path = self.object_path(kind, key)
        if not path.is_file():
            return None
        try:
            with open(path, "rb") as f:
                stored_key, obj = pickle.load(f)
        except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ValueError):
            return None
        return obj if stored_key == key else None

    def store_object(self, kind: str, key: str, obj) -> Path:
        """Pickle ``obj`` under ``(kind, key)`` (a temporary file, then a rename).

        Parameters
        ----------
        kind : str
            The object's kind (file name prefix, e.g. ``"basins"``).
        key : str
            Its identity (hashed into the file name, and stored to be checked on loading).
        obj : object
            A picklable object.

        Returns
        -------
        pathlib.Path
            The file written.
        """
        path = self.object_path(kind, key)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        with open(tmp, "wb") as f:
            pickle.dump((key, obj), f)
        tmp.replace(path)
        return path
