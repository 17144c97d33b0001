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
