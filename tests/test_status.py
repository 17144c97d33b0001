"""One status on every result (issue 16): gearpi.api.solve applies the guards for the CLI, the
Python API, sweeps and the paper runner alike; a result says "ok" or "warning" with one line
and the guard's figures, a run without one is "refused" by a guard or "failed"."""

from __future__ import annotations

import tomllib

import pytest
from typer.testing import CliRunner

from conftest import PAPER_TOML
from gearpi import api, sweep
from gearpi.api import STATUSES, solve, status_of
from gearpi.cli import app
from gearpi.config import load_config
from gearpi.guards import LOSS_HARD, GuardError
from gearpi.io import read_result
from gearpi.sweep import ApiSolver, Param, run_point, run_sweep

runner = CliRunner()

#: a short 3D PI job on the default (x1, x2) grid, resolved by every guard: status "ok"
SOUND = ["time.end=0.3", "pi.dt=0.05", "grid.x3={n=15}"]
#: a coarse job with x1's lower face cut into the initial PDF: > LOSS_HARD leaves through it
NARROW = ["time.end=0.5", "pi.dt=0.01", "grid.x1={min=-1.2, max=3.5, n=25}",
          "grid.x2={min=-2.5, max=2.5, n=21}", "grid.x3={min=-5.0, max=5.0, n=9}"]


def test_a_sound_result_is_ok_with_the_guards_figures():
    ds = solve(load_config(PAPER_TOML, SOUND), "pi", progress=False)
    assert ds.attrs["status"] == "ok" and ds.attrs["status_message"] == "ok"
    assert 0.0 <= ds.attrs["status_max_face_loss"] < 1e-3 and ds.attrs["status_face"]
    status, message, figures = status_of(ds)
    assert (status, message) == ("ok", "ok") and set(figures) == {"max_face_loss", "face"}


def test_a_loss_above_the_limit_is_refused_with_its_figures_or_a_warning_when_allowed():
    cfg = load_config(PAPER_TOML, NARROW)
    with pytest.raises(GuardError) as err:
        solve(cfg, "pi", progress=False)
    status, message, figures = status_of(err.value)
    assert status == "refused" and message.startswith("loss error:") and "\n" not in message
    assert figures["face"] == "x1_lo" and figures["loss"] > figures["limit"] == LOSS_HARD
    ds = solve(cfg, "pi", progress=False, allow_loss=True)
    assert ds.attrs["status"] == "warning" and ds.attrs["status_face"] == "x1_lo"
    assert ds.attrs["status_message"].startswith("warning:") and "x1_lo" in \
        ds.attrs["status_message"]
    # the refused run stopped at the step that crossed the limit; the allowed one went on
    assert ds.attrs["status_max_face_loss"] > figures["loss"]
    assert ds.attrs["status_message"].split(" (and ")[0] in ds.attrs["warnings"].splitlines()


def test_any_other_error_is_failed():
    status, message, figures = status_of(ZeroDivisionError("division by zero"))
    assert (status, message, figures) == ("failed", "ZeroDivisionError: division by zero", {})
    assert set(STATUSES) == {"ok", "warning", "refused", "failed"}


def test_a_sweep_reports_a_refused_point_with_its_message(tmp_path):
    """Two points, one of them cut by its grid: that one is refused (not "ok"), in the report,
    the file's point_status/point_message and the CLI's output; the other is stacked."""
    base = tomllib.loads(PAPER_TOML.read_text())
    base.update(time={"end": 0.5}, pi={"dt": 0.01},
                grid={"x2": {"min": -2.5, "max": 2.5, "n": 21},
                      "x3": {"min": -5.0, "max": 5.0, "n": 9}})
    base["grid"]["x1"] = {"max": 3.5, "n": 25}
    params = [Param("grid.x1.min", (-1.2, -2.5))]
    rep = run_sweep(base, params, tmp_path / "s.nc", workers=0, progress=False)
    # the other point is coarse (resolution warnings) but keeps its mass: a result
    assert rep.status == {"grid.x1.min=-1.2": "refused", "grid.x1.min=-2.5": "warning"}
    assert rep.failed["grid.x1.min=-1.2"].startswith("loss error:")
    assert list(rep.failed) == ["grid.x1.min=-1.2"] and list(rep.warned) == ["grid.x1.min=-2.5"]
    assert "1 failed (1 refused by a guard)" in rep.summary()
    ds = read_result(tmp_path / "s.nc")
    assert ds["point_status"].values.tolist() == ["refused", "warning"]
    assert ds["point_message"].values[0].startswith("loss error:")
    assert ds["point_message"].values[1] == rep.warned["grid.x1.min=-2.5"]
    assert ds["point_ok"].values.tolist() == [False, True]
    toml = tmp_path / "base.toml"
    toml.write_text(PAPER_TOML.read_text())
    res = runner.invoke(app, ["sweep", str(toml), "-o", str(tmp_path / "c.nc"), "-q",
                              "--workers", "1", "--param", "grid.x1.min=-1.2:-2.5:2",
                              *[a for s in NARROW if not s.startswith("grid.x1")
                                for a in ("--set", s)],
                              "--set", "grid.x1={max=3.5, n=25}"])
    assert res.exit_code == 1, res.output
    assert "refused: grid.x1.min=-1.2: loss error:" in res.stderr


def test_sweep_points_get_the_reliability_measures_once(monkeypatch):
    calls = []

    def counting(real):
        def wrapper(ds, *a, **k):
            calls.append(1)
            return real(ds, *a, **k)
        return wrapper

    monkeypatch.setattr(api, "add_reliability", counting(api.add_reliability))
    monkeypatch.setattr(sweep, "add_reliability", counting(sweep.add_reliability))
    status, ds = run_point(ApiSolver("pi"), load_config(PAPER_TOML, SOUND),
                           single_thread=False)
    assert status == "ok" and "p_regime" in ds and len(calls) == 1
