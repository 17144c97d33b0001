"""The vectorisable cosine of the loading (gearpi.model.trig) against math.cos."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pytest

from gearpi.model import trig
from gearpi.model.gear import GearModel, loading


@nb.njit
def _cos_array(x, out):
    for i in range(x.size):
        out[i] = trig.cos(x[i])


def _cos(x):
    x = np.ascontiguousarray(x, dtype=float)
    out = np.empty_like(x)
    _cos_array(x, out)
    return out


@pytest.mark.parametrize("span", [1.0, 10.0, 1e3, 1e6, trig.COS_EXACT_RANGE])
def test_cos_is_math_cos_within_one_unit_in_the_last_place(span):
    """Within 1.2e-16 of the C library's cosine (numpy's, correctly rounded but for rare
    cases) over the reduction's whole range: one unit in the last place of numbers in
    [0.5, 1), the most a faithfully rounded result may differ. A wrong quadrant, a lost digit
    of pi/2 in the reduction (the split's third part alone is 6e-14) or a truncated
    polynomial would each show by orders of magnitude."""
    x = np.random.default_rng(7).uniform(-span, span, 200_000)
    assert np.max(np.abs(_cos(x) - np.cos(x))) <= 1.2e-16


def test_cos_at_the_quadrant_boundaries_and_signs():
    """Every quadrant and both signs, at and beside the multiples of pi/4 where the
    reduction switches polynomial and sign."""
    k = np.arange(-40, 41)
    x = np.concatenate([k * math.pi / 4, k * math.pi / 4 + 1e-9, k * math.pi / 4 - 1e-9,
                        [0.0, -0.0, 1e-300, -1e-300]])
    assert np.max(np.abs(_cos(x) - np.cos(x))) <= 1.2e-16


def test_cos_is_nan_past_its_range_and_for_non_finite_angles():
    """No silently wrong number: past the range where the reduction keeps its digits, and
    for inf or NaN, the result is NaN."""
    x = np.array([trig.COS_EXACT_RANGE * 1.01, -1e12, np.inf, -np.inf, np.nan])
    assert np.all(np.isnan(_cos(x)))


@pytest.mark.parametrize("case", ["C", "D"])
def test_loading_of_cases_c_and_d_is_eqs_5_and_6(case):
    """The loading with the vectorisable cosine is eq. (5) / (6) evaluated with math.cos,
    to the cosine's one unit in the last place times the amplitude."""
    gm = GearModel(case=case, noise_intensity=0.3)
    p = gm.params()
    rng = np.random.default_rng(3)
    for t, fs in zip(rng.uniform(0, 200, 500), rng.normal(0, 3, 500), strict=True):
        phase = ((p.Omega_h + p.lam * fs) * t if case == "C" else p.Omega_h * t + p.lam * fs)
        exact = p.F_m + p.F_ah * p.c * math.cos(phase)
        assert abs(loading(t, fs, p) - exact) <= 4 * np.spacing(1.0) * (1 + abs(p.F_m))
