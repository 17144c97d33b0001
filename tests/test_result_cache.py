"""Result caches reuse a file only when the code that made it is this code (source_digest)."""

from __future__ import annotations

import re

from conftest import linear_cfg
from gearpi.exact import solve_exact
from gearpi.io import read_cached, source_digest, write_result
from gearpi.problem import Problem


def test_source_digest_is_stable_and_names_the_package_source():
    """16 hex digits, the same on a second call (cached) and in every result's attributes."""
    d = source_digest()
    assert re.fullmatch(r"[0-9a-f]{16}", d) and source_digest() == d


def test_a_result_of_other_code_is_not_reused(tmp_path):
    """A cached result of this source is read back; the same file with another digest (a
    result of older numerics) or without one (written before digests existed) is not, so the
    caller computes it again instead of showing it as the current code's."""
    ds = solve_exact(Problem.from_config(linear_cfg("time.end=0.2")))
    assert ds.attrs["source_digest"] == source_digest()
    path = write_result(ds, tmp_path / "r.nc")
    assert read_cached(path, "exact") is not None
    assert read_cached(path, "pi") is None  # another method's
    ds.attrs["source_digest"] = "0" * 16
    assert read_cached(write_result(ds, tmp_path / "old.nc"), "exact") is None
    del ds.attrs["source_digest"]
    assert read_cached(write_result(ds, tmp_path / "none.nc"), "exact") is None
