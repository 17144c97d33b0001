"""Issue 5: the 4D system (second-order filter, eqs. 10-12) and the 2D system (white noise):
the filter-plane kernel's banded form against its dense form, the linear model against its
exact Gaussian response at 1, 5 and 10 mesh periods, and PI against Monte Carlo where no exact
answer exists. (The 0.5 t_p 4D check of the linear model is in ``tests/test_pi.py``.)
"""

from __future__ import annotations

import math

import numpy as np
import pytest

TP = 2 * math.pi / 0.65


@pytest.mark.parametrize("h_periods", [0.01, 0.05])
def test_banded_filter_kernel_is_the_dense_kernel(h_periods):
    """Eq. (2) of :mod:`gearpi.pi.kernel2d` is the dense ``K = G (M3^-1 (x) M4^-1)`` up to
    rounding (measured 2e-15 relative; each entry sums <= 175 products of O(1) terms, so
    1e-13 is rounding), on a non-square 15 x 17 filter grid and 300 columns (two full
    column tiles and a partial one); and it is banded at the default dt (W < n3: the cost
    claim), widening with the step."""
    from gearpi.model.presets import filter_preset
    from gearpi.pi.kernel2d import BandedKernel2D, gaussian_kernel_2d

    flt = filter_preset("F_alpha2")
    z3, z4 = np.linspace(-5, 5, 15), np.linspace(-5, 5, 17)
    Phi, Q = flt.transition(h_periods * TP)
    K = gaussian_kernel_2d(z3, z4, Phi, Q)
    k = BandedKernel2D.build(z3, z4, Phi, Q)
    src = np.random.default_rng(1).random((z3.size * z4.size, 300))
    dst = np.empty_like(src)
    k.apply(src, dst)
    ref = K @ src
    assert np.abs(dst - ref).max() <= 1e-13 * np.abs(ref).max()
    assert np.abs(k.matvec(src[:, 0]) - ref[:, 0]).max() <= 1e-13 * np.abs(ref[:, 0]).max()
    assert k.W <= (5 if h_periods == 0.01 else 13) < z3.size  # measured 5 and 13
