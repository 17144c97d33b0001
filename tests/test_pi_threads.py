"""The PI engine's BLAS thread limit (gearpi.pi.solver.blas_threads)."""

from __future__ import annotations

import numpy as np
import pytest

from gearpi.pi.solver import _openblas_controls, blas_threads


def test_blas_threads_limits_and_restores_every_openblas():
    np.ones((64, 64)) @ np.ones((64, 64))  # numpy's BLAS is loaded
    ctl = _openblas_controls()
    if not ctl:
        pytest.skip("no OpenBLAS found in this process")
    before = [get() for get, _ in ctl]
    with blas_threads(1):
        assert [get() for get, _ in ctl] == [1] * len(ctl)
        a = np.arange(1e4).reshape(100, 100)
        assert np.array_equal(a @ np.eye(100), a)
    assert [get() for get, _ in ctl] == before


def test_a_run_is_bit_identical_on_any_thread_count():
    """Every kernel of a step splits its work by slice or row, never a sum, across threads
    (a parallel ``.sum()`` in clip_and_mass once made the mass differ in the last bit)."""
    import numba as nb

    from conftest import PAPER_TOML
    from gearpi.config import load_config
    from gearpi.pi import solve_pi

    counts = sorted({1, min(2, nb.config.NUMBA_NUM_THREADS)})
    if len(counts) < 2:
        pytest.skip("numba has one thread here")
    cfg = load_config(PAPER_TOML, ["time.end=0.1", "pi.dt=0.01",  # 10 steps
                                   "grid.x1={min=-2.5, max=3.0, n=61}",
                                   "grid.x2={min=-2.5, max=2.5, n=41}",
                                   "grid.x3={min=-5, max=5, n=15}"])
    threads = nb.get_num_threads()
    try:
        runs = []
        for k in counts:
            nb.set_num_threads(k)
            runs.append(solve_pi(cfg, progress=False))
    finally:
        nb.set_num_threads(threads)
    a, b = runs
    assert a.attrs["n_steps"] > 5
    for v in a.data_vars:
        assert np.array_equal(a[v].values, b[v].values), v
