"""Checkpoint serialisation of a PI run: the engine's loop state between two steps as
``(arrays, meta)`` for :class:`gearpi.checkpoint.Checkpointer`, and back (a resumed run is
bit-identical to an uninterrupted one)."""

from __future__ import annotations

import time

import numpy as np

from ..grid import Axis
from .kernel import Kernel1D


def checkpoint_state(eng, t, t1, mass, losses, n_steps, saved_t, saved, wall0):
    """The engine ``eng``'s loop state between two steps, for a checkpoint.

    Parameters
    ----------
    eng : PIEngine
        Its density ``p`` (S, n1, n2) already carries the next step's first half Z step.
    t, t1 : float
        The time reached and the end of the next step (model time).
    mass : float
        The mass on the grid at ``t``.
    losses : dict
        Face -> probability lost in that half Z step.
    n_steps : int
        Steps run.
    saved_t, saved : list
        The saves so far (:func:`gearpi.pi.result.snapshot`).
    wall0 : float
        ``time.perf_counter()`` at the run's start.

    Returns
    -------
    tuple of (dict, dict)
        ``arrays`` (name -> numpy array: the density, the saves, the step history, the Z
        operator's kernels) and ``meta`` (JSON-able loop variables, the box, kernel keys).
    """
    names, k = eng.grid.names, len(saved)
    arrays = {"p": eng.p, "saved_t": np.asarray(saved_t, dtype=float),
              "saved_joint": np.array([s[1] for s in saved]).reshape(
                  k, eng.grid["x1"].n, eng.grid["x2"].n),
              "saved_mass": np.array([s[2] for s in saved], dtype=float)}
    for key, n in (("box", 4), ("x1", eng.grid["x1"].n), ("x2", eng.grid["x2"].n)):
        arrays[f"saved_native_{key}"] = np.array([s[3][key] for s in saved]).reshape(k, n)
    for n in names:
        arrays[f"saved_{n}"] = np.array([s[0][n] for s in saved]).reshape(k, eng.grid[n].n)
    for key, values in eng.history.items():
        arrays[f"history_{key}"] = np.asarray(values)
    if eng.active is not None:  # the tiles where p may be nonzero (pi.active)
        arrays["active_mask"] = eng.active.pm
    cache = kernel_cache(eng.zop)
    for j, value in enumerate(cache.values()):
        for f, a in enumerate(value if isinstance(value, tuple) else (value,)):
            arrays[f"kernel_{j}_{f}"] = a
    meta = {"t": t, "t1": t1, "mass": mass, "losses": losses, "n_steps": n_steps,
            "wall_time_s": time.perf_counter() - wall0, "kernel_keys": list(cache),
            "box": [[a.min, a.max] for a in eng.box]}
    return arrays, meta


def kernel_cache(z) -> dict:
    """The Z operator's kernel cache (key -> Kernel1D or 2D array), part of the state: a
    kernel is built from the first step length rounding to its key, so a rebuilt one
    can differ in the last bits (measured: a resumed run differed without this).

    Parameters
    ----------
    z : object
        The engine's Z operator (``eng.zop``): one with a ``kernels`` cache, or one with its
        own ``_cache``.

    Returns
    -------
    dict
        The cache itself (not a copy): key -> Kernel1D or 2D array.
    """
    return z.kernels._cache if hasattr(z, "kernels") else z._cache


def restore(eng, state, saved_t, saved):
    """Put a checkpoint's state back into the engine ``eng`` and the lists of saves; returns
    the loop variables.

    Parameters
    ----------
    eng : PIEngine
        The engine, built for the same problem; its density, box, step history, active set
        and Z kernels are overwritten.
    state : tuple of (dict, dict)
        ``(arrays, meta)`` of :func:`checkpoint_state`.
    saved_t : list of float
        The save times; replaced in place.
    saved : list of tuple
        The saves; replaced in place.

    Returns
    -------
    tuple
        ``(t, t1, mass, losses, n_steps, wall0)``: the time reached and the end of the next
        step (model time), the mass, the face losses of the pending half Z step, the steps
        run, and a ``time.perf_counter()`` origin that counts the wall time already spent.
    """
    arrays, meta = state
    eng.p[...] = arrays["p"]
    saved_t[:] = arrays["saved_t"].tolist()
    saved[:] = [({n: arrays[f"saved_{n}"][j] for n in eng.grid.names},
                 arrays["saved_joint"][j], float(arrays["saved_mass"][j]),
                 {key: arrays[f"saved_native_{key}"][j] for key in ("box", "x1", "x2")})
                for j in range(len(saved_t))]
    eng.set_box(tuple(Axis(a.name, lo, hi, a.n)
                        for a, (lo, hi) in zip(eng.domain, meta["box"], strict=True)))
    for key in eng.history:
        eng.history[key] = arrays[f"history_{key}"].tolist()
    if eng.active is not None:
        eng.active.restored(arrays["active_mask"])
    cache = kernel_cache(eng.zop)
    cache.clear()
    for j, key in enumerate(meta["kernel_keys"]):
        parts = [arrays[f"kernel_{j}_{f}"] for f in range(3) if f"kernel_{j}_{f}" in arrays]
        key = tuple(key) if isinstance(key, list) else key  # JSON turned tuples to lists
        cache[key] = parts[0] if len(parts) == 1 else Kernel1D(*parts)
    return (meta["t"], meta["t1"], meta["mass"], dict(meta["losses"]), meta["n_steps"],
            time.perf_counter() - meta["wall_time_s"])
