"""The saves of a PI run and its result Dataset."""

from __future__ import annotations

import numpy as np
import xarray as xr

from ..io import make_result
from .box import bin_average_matrix


def snapshot(eng, mass: float | None = None) -> tuple:
    """A save of the engine ``eng``: ``(marginals, joint (x1, x2), mass, native)`` on the
    configured grid; with the adaptive box the PDFs are bin averages over its bins
    (:func:`~gearpi.pi.box.bin_average_matrix`) and ``native`` keeps the box and the
    marginals on its nodes.

    Parameters
    ----------
    eng : PIEngine
        The engine, its density ``p`` (S, n1, n2) on its box.
    mass : float, optional
        The mass on the grid, if known; else the quadrature's.

    Returns
    -------
    marginals : dict
        Axis name -> marginal PDF on the configured grid's nodes, shape (n,) per axis.
    joint : numpy.ndarray
        Shape (n1, n2), the joint (x1, x2) PDF on the configured grid.
    mass : float
        The mass on the grid.
    native : dict
        ``"box"`` (4,) ``(x1 min, x1 max, x2 min, x2 max)``, and ``"x1"``, ``"x2"``: the
        marginals at the box's nodes (point values).
    """
    # [first_passage]: the survivors, not the ghosts next to the level (pi.absorb)
    p = eng.p if eng.fp is None else eng.fp.surviving(eng.p, eng.box[0])
    marg, joint = eng.red.all(p)
    mass = eng.red.mass(p) if mass is None else mass
    native = {"box": np.array([eng.box[0].min, eng.box[0].max, eng.box[1].min,
                               eng.box[1].max]),
              "x1": marg["x1"], "x2": marg["x2"]}
    if eng.adapt:
        A1 = bin_average_matrix(eng.box[0], eng.domain[0])
        A2 = bin_average_matrix(eng.box[1], eng.domain[1])
        marg = {**marg, "x1": A1 @ marg["x1"], "x2": A2 @ marg["x2"]}
        joint = A1 @ joint @ A2.T
    return marg, joint, mass, native


def assemble(eng, saved_t, saved, n_steps: int, wall: float) -> xr.Dataset:
    """The result Dataset of the engine ``eng``'s run.

    Parameters
    ----------
    eng : PIEngine
        The engine after its run (grid, step history, timing, options).
    saved_t : list of float
        The save times (model time), one per entry of ``saved``.
    saved : list of tuple
        The saves, :func:`snapshot` each.
    n_steps : int
        Steps run (a resumed run counts those before the checkpoint).
    wall : float
        Wall time of the run (s).

    Returns
    -------
    xarray.Dataset
        :func:`gearpi.io.make_result` with the step history as ``step_*`` variables over
        ``step``, the (x1, x2) box per save (``box_*``, ``native_*``) and the run's
        statistics (steps, losses per face, timing) as attributes.
    """
    names = eng.grid.names
    marg = {n: np.array([s[0][n] for s in saved]) for n in names}
    joint = np.array([s[1] for s in saved])
    mass = np.array([s[2] for s in saved])
    h = eng.history
    data_vars = {f"step_{k}": (("step",), np.asarray(v)) for k, v in h.items()}
    box = np.array([s[3]["box"] for s in saved]).reshape(len(saved), 4)
    for j, name in enumerate(("box_x1_min", "box_x1_max", "box_x2_min", "box_x2_max")):
        data_vars[name] = (("time",), box[:, j], {"long_name": "PI's (x1, x2) box"})
    for j, ax in enumerate(("x1", "x2")):
        lo, hi, n = box[:, 2 * j], box[:, 2 * j + 1], eng.grid[ax].n
        data_vars[f"native_{ax}"] = (("time", f"native_{ax}_node"),
                                     lo[:, None] + (hi - lo)[:, None] * np.linspace(0, 1, n))
        data_vars[f"native_pdf_{ax}"] = (("time", f"native_{ax}_node"),
                                         np.array([s[3][ax] for s in saved]).reshape(-1, n),
                                         {"long_name": f"marginal PDF of {ax} at the nodes "
                                                       "of the box (point values)"})
    nodes = int(np.prod(eng.grid.shape))
    attrs = {
        "stepping": eng.opt.stepping,
        "pullback": eng.mode_name,
        "spline_order": eng.order,
        "n_steps": n_steps,
        "wall_time_s": wall,
        "node_updates_per_s": nodes * n_steps / max(eng.timing["x"] + eng.timing["z"],
                                                    1e-12),
        "time_x_step_s": eng.timing["x"],
        "time_z_step_s": eng.timing["z"],
        "grid_shape": list(eng.grid.shape),
        "adapt_box": int(eng.adapt),
        "saved_pdfs": "bin averages" if eng.adapt else "node values",
        "initial_truncation": eng.initial_truncation,
        "total_loss": float(np.sum(h["loss"])),
        "total_clipped_mass": float(np.sum(h["clipped_mass"])),
        "max_abs_defect": float(np.max(np.abs(h["defect"]))) if h["defect"] else 0.0,
    }
    for f in eng.faces:
        attrs[f"loss_{f}"] = float(np.sum(h[f"loss_{f}"]))
    if eng.active is not None:  # the active set (pi.active): its threshold and part timings
        attrs["active_threshold"] = eng.active.threshold
        for key, v in eng.active.timing.items():
            attrs[f"time_active_{key}_s"] = v
    return make_result(eng.problem, "pi", eng.grid, saved_t, marg, joint, mass,
                       data_vars=data_vars, attrs=attrs)
