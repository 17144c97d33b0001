"""Issue 8 end to end: killed and interrupted runs resume to the identical result, full disks
fail cleanly, guards speak up (and stay quiet on a well-resolved case), and no input - config,
option or file - ends in a traceback."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numba
import numpy as np
import pytest
import xarray as xr
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from conftest import PAPER_TOML
from gearpi.checkpoint import load_npz
from gearpi.cli import app
from gearpi.config import ConfigError, load_config
from gearpi.grid import resolve_grid
from gearpi.guards import (
    CFL_MAX,
    LOSS_HARD,
    LOSS_WARN,
    GuardError,
    StepGuard,
    check_finite_step,
    loss_messages,
    resolution_warnings,
)
from gearpi.mcs.engine import BATCH_PER_THREAD

runner = CliRunner()

#: a small 3D MCS job: 200 chunks of 1000 samples, 100 steps; ~2 s of simulation on the
#: 2-core test machine, long enough to be killed mid-run after its first checkpoint
MCS_JOB = [
    "--set", "time.end=0.5", "--set", "time.save=[0.25, 0.5]",
    "--set", "grid.x1={min=-2.5, max=3.5, n=31}", "--set", "grid.x2={min=-2.5, max=2.5, n=21}",
    "--set", "grid.x3={min=-5.0, max=5.0, n=9}",
    "--set", "mcs.n_samples=200000", "--set", "mcs.chunk_size=1000",
    "--set", "mcs.scheme='rkm'", "--set", "mcs.dt=0.005", "--set", "mcs.seed=11",
]
N_CHUNKS = 200
#: seconds to wait for a subprocess's first checkpoint (interpreter start, imports and the
#: cached numba kernels take ~3 s here; generous for a loaded machine)
WAIT_S = 120


def _run_args(out: Path, *extra: str, method: str = "mcs") -> list[str]:
    return ["run", str(PAPER_TOML), "-o", str(out), "--method", method, "-q", *MCS_JOB, *extra]


def _same_data(a: Path, b: Path) -> None:
    """Every variable and coordinate of two result files bit-identical."""
    with xr.open_dataset(a) as da, xr.open_dataset(b) as db:
        assert set(da.variables) == set(db.variables)
        for name in da.variables:
            va, vb = da[name].values, db[name].values
            assert va.dtype == vb.dtype and va.tobytes() == vb.tobytes(), name
        assert da.attrs["config"] == db.attrs["config"]


@pytest.fixture(scope="module")
def mcs_reference(tmp_path_factory):
    """The uninterrupted run (in-process)."""
    out = tmp_path_factory.mktemp("ref") / "ref.nc"
    res = runner.invoke(app, _run_args(out))
    assert res.exit_code == 0, res.output
    return out


def _start_and_wait(tmp_path: Path, ckdir: Path) -> subprocess.Popen:
    """Start the MCS job in a subprocess; return once its first checkpoint exists."""
    cmd = [sys.executable, "-m", "gearpi", *_run_args(tmp_path / "killed.nc", "--checkpoint",
                                                     str(ckdir), "--checkpoint-every", "1")]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + WAIT_S
    while not (ckdir / "mcs.ckpt.npz").exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"no checkpoint appeared: rc={proc.returncode} {proc.communicate()}")
        time.sleep(0.005)
    return proc


def _next_chunk(ckdir: Path) -> int:
    return int(load_npz(ckdir / "mcs.ckpt.npz")[2]["next_chunk"])


def test_sigkill_mid_run_then_resume_is_bitwise_identical(tmp_path, mcs_reference):
    ckdir = tmp_path / "ck"
    proc = _start_and_wait(tmp_path, ckdir)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    done = _next_chunk(ckdir)
    assert 0 < done < N_CHUNKS  # really killed in the middle
    assert not (tmp_path / "killed.nc").exists()  # no half result file
    out = tmp_path / "resumed.nc"
    res = runner.invoke(app, _run_args(out, "--checkpoint", str(ckdir), "--resume"))
    assert res.exit_code == 0, res.output
    _same_data(out, mcs_reference)
    assert not (ckdir / "mcs.ckpt.npz").exists()  # removed once the result is written


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_writes_a_checkpoint_and_exits_128_plus_n(tmp_path, mcs_reference, sig, code):
    ckdir = tmp_path / "ck"
    proc = _start_and_wait(tmp_path, ckdir)
    os.kill(proc.pid, sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and f"interrupted by {sig.name}" in lines[0], err
    assert 0 < _next_chunk(ckdir) < N_CHUNKS
    if sig == signal.SIGINT:  # and it resumes to the same numbers
        out = tmp_path / "resumed.nc"
        res = runner.invoke(app, _run_args(out, "--checkpoint", str(ckdir), "--resume"))
        assert res.exit_code == 0, res.output
        _same_data(out, mcs_reference)


def test_checkpoint_of_another_config_is_refused_by_the_cli(tmp_path):
    from gearpi.checkpoint import Checkpointer

    ckdir = tmp_path / "ck"  # a checkpoint of this job, seed 11 (an interrupted run)
    cfg = load_config(PAPER_TOML, [x for x in MCS_JOB if x != "--set"])
    Checkpointer(ckdir, cfg.to_toml(), "mcs").save({"marg": np.zeros(1)}, {"next_chunk": 1})
    res = runner.invoke(app, _run_args(tmp_path / "b.nc", "--checkpoint", str(ckdir),
                                       "--resume", "--set", "mcs.seed=12"))
    assert res.exit_code == 2
    assert "another config" in res.stderr and res.stderr.strip().count("\n") == 0, res.stderr
    res = runner.invoke(app, _run_args(tmp_path / "b.nc", "--checkpoint", str(ckdir)))
    assert res.exit_code == 2 and "pass --resume" in res.stderr  # never overwritten unasked


@pytest.mark.parametrize(("extra", "needle"), [
    (["--resume"], "--resume: needs --checkpoint"),
    (["--checkpoint", "x", "--checkpoint-every", "0"], "--checkpoint-every"),
    (["--checkpoint", "x", "--checkpoint-every", "fast"], "--checkpoint-every"),
])
def test_bad_checkpoint_options_are_one_line(tmp_path, extra, needle):
    res = runner.invoke(app, _run_args(tmp_path / "a.nc", *extra))
    assert res.exit_code == 2 and needle in res.stderr
    assert res.stderr.strip().count("\n") == 0


# -- PI: the same, bitwise -------------------------------------------------------------------
#: a small 3D PI job: 41 x 31 x 15 nodes, 1000 steps of t_p/500 (~3 s here); the coarse grid
#: loses ~1 % through the faces at this dt, hence --allow-loss (not what is tested here)
PI_JOB = [
    "--set", "time.end=2", "--set", "time.save=[0.5, 1.0, 2.0]", "--set", "pi.dt=0.002",
    "--set", "grid.x1={min=-2.5, max=3.5, n=41}", "--set", "grid.x2={min=-2.5, max=2.5, n=31}",
    "--set", "grid.x3={min=-5.0, max=5.0, n=15}", "--allow-loss",
]
PI_STEPS = 1000


def _pi_args(out: Path, *extra: str) -> list[str]:
    return ["run", str(PAPER_TOML), "-o", str(out), "--method", "pi", "-q", *PI_JOB, *extra]


def test_pi_sigkill_mid_run_then_resume_is_bitwise_identical(tmp_path):
    """All three runs (reference, killed, resumed) are fresh processes: in the full suite an
    in-process run after earlier tests differed from a fresh one in the last bits (open, see
    the issue note), which is not what this test is about."""
    def fresh(args):
        return subprocess.run([sys.executable, "-m", "gearpi", *args], capture_output=True,
                              text=True, timeout=600)

    ref = tmp_path / "ref.nc"
    assert fresh(_pi_args(ref)).returncode == 0
    ckdir = tmp_path / "ck"
    cmd = [sys.executable, "-m", "gearpi", *_pi_args(tmp_path / "killed.nc", "--checkpoint",
                                                    str(ckdir), "--checkpoint-every", "20")]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + WAIT_S
    while not (ckdir / "pi.ckpt.npz").exists():
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.005)
    time.sleep(0.1)  # let it run on past a few more checkpoints
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=60)
    done = load_npz(ckdir / "pi.ckpt.npz")[2]["n_steps"]
    assert 0 < done < PI_STEPS and not (tmp_path / "killed.nc").exists()
    out = tmp_path / "resumed.nc"
    res = fresh(_pi_args(out, "--checkpoint", str(ckdir), "--resume"))
    assert res.returncode == 0, res.stderr
    _same_data(out, ref)  # PDFs, masses and the whole step history
    with xr.open_dataset(out) as ds:  # the run's record: steps, wall time, losses, threads
        assert ds.attrs["n_steps"] == PI_STEPS and ds.attrs["wall_time_s"] > 0
        assert ds.attrs["resumed"] == 1 and ds.attrs["numba_threads"] >= 1
        assert ds.attrs["threads"] >= 1 and ds.attrs["gearpi_version"]
        assert ds.attrs["total_loss"] > 0 and ds.attrs["total_clipped_mass"] >= 0


def test_pi_loss_error_checkpoints_then_resumes_with_allow_loss(tmp_path):
    """The hard loss guard stops a PI run mid-way (exit 3, naming the face's key) after a
    checkpoint; ``--resume --allow-loss`` finishes it with the numbers of a run that was
    allowed from the start."""
    job = ["--set", "time.end=0.5", "--set", "pi.dt=0.01",
           "--set", "grid.x1={min=-1.2, max=3.5, n=25}", "--set", "grid.x2={min=-2.5, max=2.5,"
           " n=21}", "--set", "grid.x3={min=-5.0, max=5.0, n=9}"]
    base = ["run", str(PAPER_TOML), "--method", "pi", "-q", *job]
    ref = tmp_path / "ref.nc"
    assert runner.invoke(app, [*base, "-o", str(ref), "--allow-loss"]).exit_code == 0
    ckdir = tmp_path / "ck"
    res = runner.invoke(app, [*base, "-o", str(tmp_path / "a.nc"), "--checkpoint", str(ckdir)])
    assert res.exit_code == 3, res.output
    assert "grid.x1.min (now -1.2)" in res.stderr and "checkpoint kept" in res.stderr
    steps = load_npz(ckdir / "pi.ckpt.npz")[2]["n_steps"]
    assert 0 < steps < 50
    res = runner.invoke(app, [*base, "-o", str(tmp_path / "a.nc"), "--checkpoint", str(ckdir),
                              "--resume", "--allow-loss"])
    assert res.exit_code == 0, res.output
    _same_data(tmp_path / "a.nc", ref)


def test_pi_nan_stops_with_the_step_and_time(tmp_path, monkeypatch):
    from gearpi.pi.solver import PIEngine

    real = PIEngine.x_step

    def poisoned(self, t, dt):  # a NaN appears in the PDF during the 7th step
        out = real(self, t, dt)
        if len(self.history["t"]) == 6:
            self.p[0, 3, 3] = np.nan
        return out

    monkeypatch.setattr(PIEngine, "x_step", poisoned)
    res = runner.invoke(app, ["run", str(PAPER_TOML), "-o", str(tmp_path / "a.nc"), "--method",
                              "pi", "-q", *PI_JOB, "--set", "time.end=0.05",
                              "--set", "time.save=[0.05]"])
    assert res.exit_code == 3, res.output
    errors = [ln for ln in res.stderr.splitlines() if ln and not ln.startswith("warning:")]
    assert len(errors) == 1 and errors[0].startswith("PDF error: NaN/Inf in the PDF at step 7,"
                                                     " t = ") and "t_p)" in errors[0], errors
    assert not (tmp_path / "a.nc").exists()


@pytest.mark.parametrize("noise", [["noise.preset='F2'"], ["noise.preset='F_alpha2'"],
                                   ["noise.preset='none'", "noise.kind='white'"],
                                   ["noise.preset='none'", "noise.kind='white'",
                                    "pi.adapt_box=true", "grid.x1={min=-8, max=8, n=65}"]],
                         ids=["3D", "4D", "2D", "2D-adaptive-box"])
def test_pi_engine_stop_flag_saves_and_resume_through_the_api_is_bitwise(tmp_path, noise):
    """The engine API without the CLI: a stop request (what SIGINT sets) at step 5 saves and
    raises Interrupted(130); a new engine resuming from it ends bit-identical (2D, 3D, 4D:
    each Z operator's kernel cache is restored)."""
    from gearpi.checkpoint import Checkpointer, Every, Interrupted
    from gearpi.pi import solve_pi

    cfg = load_config(PAPER_TOML, ["time.end=0.3", "pi.dt=0.01",
                                   "grid.x1={min=-2.5, max=3.5, n=21}",
                                   "grid.x2={min=-2.5, max=2.5, n=15}",
                                   "grid.x3={min=-5.0, max=5.0, n=7}",
                                   "grid.x4={min=-5.0, max=5.0, n=7}", *noise])
    ref = solve_pi(cfg, progress=False)
    if cfg.pi.adapt_box:  # the box moved before the stop (the restored box is what's tested)
        assert np.ptp(ref["step_box_x1_min"].values) > 0

    class StopAt5(Checkpointer):
        def after_step(self, state_fn, n=1, stats=None):
            if stats["step"] == 5:
                self.stop_signal = signal.SIGINT
            super().after_step(state_fn, n, stats)

    ck = StopAt5(tmp_path, cfg.to_toml(), "pi", Every(steps=1000))
    with pytest.raises(Interrupted) as err:
        solve_pi(cfg, progress=False, checkpoint=ck)
    assert err.value.exit_code == 130 and ck.saves == 1
    again = solve_pi(cfg, progress=False,
                     checkpoint=Checkpointer(tmp_path, cfg.to_toml(), "pi", resume=True))
    for name in ref.variables:
        assert ref[name].values.tobytes() == again[name].values.tobytes(), name
    assert again.attrs["n_steps"] == ref.attrs["n_steps"] == 30


# -- full disk --------------------------------------------------------------------------------
@pytest.fixture
def tiny_tmpfs(tmp_path):
    where = tmp_path / "tfs"
    where.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=16k", "tmpfs", str(where)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tmpfs here")
    try:
        yield where
    finally:
        subprocess.run(["umount", str(where)], check=False)


def test_full_disk_for_the_result_fails_cleanly(tiny_tmpfs):
    """A result that does not fit (16 KiB tmpfs; the file is ~36 kB): one line, exit 1, no
    partial file."""
    out = tiny_tmpfs / "out.nc"
    res = runner.invoke(app, _run_args(out, "--set", "mcs.n_samples=2000"))
    assert res.exit_code == 1, res.output
    assert res.stderr.startswith("write error:") and res.stderr.strip().count("\n") == 0
    assert list(tiny_tmpfs.iterdir()) == []


def test_full_disk_for_a_checkpoint_fails_cleanly(tmp_path, monkeypatch):
    """ENOSPC while checkpointing (patched writer): one line, exit 1, the previous checkpoint
    intact (a later save fails; the first went through)."""
    import gearpi.checkpoint as C

    real, calls = C.write_atomic, []

    def flaky(path, data):
        calls.append(path)
        if len(calls) > 1:
            raise OSError(28, "No space left on device")
        real(path, data)

    monkeypatch.setattr(C, "write_atomic", flaky)
    ckdir = tmp_path / "ck"
    res = runner.invoke(app, _run_args(tmp_path / "a.nc", "--checkpoint", str(ckdir),
                                       "--checkpoint-every", "1", "--set", "mcs.n_samples=20000"))
    assert res.exit_code == 1 and "No space left on device" in res.stderr, res.output
    assert res.stderr.strip().count("\n") == 0
    batch = BATCH_PER_THREAD * numba.get_num_threads()
    assert _next_chunk(ckdir) == batch  # the first save, after the first batch, is intact
    assert not (tmp_path / "a.nc").exists()


# -- guards ----------------------------------------------------------------------------------
def test_loss_guard_warns_then_stops_unless_allowed(tmp_path):
    """MCS on an x1 axis cut at 1.0 (the response reaches ~2.3): the samples above are lost
    to the histogram - an error naming grid.x1.max, or with --allow-loss a warning."""
    narrow = ["--set", "grid.x1={min=-2.5, max=1.0, n=31}", "--set", "mcs.n_samples=4000"]
    res = runner.invoke(app, _run_args(tmp_path / "a.nc", *narrow))
    assert res.exit_code == 3, res.output
    assert "grid.x1.max (now 1)" in res.stderr and "--allow-loss" in res.stderr
    assert res.stderr.strip().count("\n") == 0 and not (tmp_path / "a.nc").exists()
    res = runner.invoke(app, _run_args(tmp_path / "a.nc", *narrow, "--allow-loss"))
    assert res.exit_code == 0
    assert res.stderr.startswith("warning:") and "grid.x1.max" in res.stderr
    with xr.open_dataset(tmp_path / "a.nc") as ds:
        assert "grid.x1.max" in ds.attrs["warnings"]


def test_mcs_loss_error_keeps_a_complete_checkpoint(tmp_path):
    """Stopped by the loss guard after all chunks: ``--resume --allow-loss`` simulates
    nothing again (the checkpoint is complete) and gives the allowed run's numbers."""
    narrow = ["--set", "grid.x1={min=-2.5, max=1.0, n=31}", "--set", "mcs.n_samples=4000"]
    ref = tmp_path / "ref.nc"
    assert runner.invoke(app, _run_args(ref, *narrow, "--allow-loss")).exit_code == 0
    ck = ["--checkpoint", str(tmp_path / "ck")]
    res = runner.invoke(app, _run_args(tmp_path / "a.nc", *narrow, *ck))
    assert res.exit_code == 3 and "checkpoint kept" in res.stderr, res.output
    assert _next_chunk(tmp_path / "ck") == 4  # all 4 chunks of 1000
    res = runner.invoke(app, _run_args(tmp_path / "a.nc", *narrow, *ck, "--resume",
                                       "--allow-loss"))
    assert res.exit_code == 0, res.output
    _same_data(tmp_path / "a.nc", ref)


def test_loss_guard_is_quiet_on_a_wide_grid(tmp_path):
    res = runner.invoke(app, _run_args(tmp_path / "a.nc", "--set", "mcs.n_samples=4000"))
    assert res.exit_code == 0 and res.stderr == ""
    with xr.open_dataset(tmp_path / "a.nc") as ds:
        assert "warnings" not in ds.attrs
        assert ds.attrs["wall_time_s"] > 0 and ds.attrs["numba_threads"] >= 1
        assert ds.attrs["resumed"] == 0
        assert ds.attrs["n_steps"] == 100


def test_loss_thresholds():
    grid = resolve_grid(load_config(PAPER_TOML))
    assert loss_messages({"x1_hi": LOSS_WARN / 2}, grid) == []
    (msg,) = loss_messages({"x1_hi": 2 * LOSS_WARN, "x2_lo": 0.0}, grid)
    assert "x1_hi" in msg and f"grid.x1.max (now {grid['x1'].max:.4g})" in msg
    with pytest.raises(GuardError, match=r"grid\.x3\.min"):
        loss_messages({"x3_lo": 2 * LOSS_HARD}, grid)
    assert len(loss_messages({"x3_lo": 2 * LOSS_HARD}, grid, allow=True)) == 1
    grid4 = resolve_grid(load_config(PAPER_TOML, ["noise.preset='F_alpha2'"]))
    (msg,) = loss_messages({"x3x4": 2 * LOSS_WARN}, grid4)  # 4D: one face for the filter box
    assert "grid.x3.min/max" in msg and "grid.x4.min/max" in msg


def test_nan_stops_with_step_and_time():
    with pytest.raises(GuardError, match=r"step 17, t = 3\.5 \(0\.5 t_p\)"):
        check_finite_step(float("nan"), 0.0, 17, 3.5, 7.0)
    with pytest.raises(GuardError):
        check_finite_step(1.0, float("inf"), 1, 0.0, 1.0)
    check_finite_step(1.0, 1e-3, 1, 0.0, 1.0)


def test_step_guard_accumulates_losses_incrementally():
    grid = resolve_grid(load_config(PAPER_TOML))
    g = StepGuard(grid, t_p=1.0)
    h = {"mass": [], "defect": [], "loss_x1_hi": []}
    for k in range(3):  # 3 steps of 0.004: 0.012 > LOSS_HARD after the third
        h["mass"].append(1.0)
        h["defect"].append(0.0)
        h["loss_x1_hi"].append(0.004)
        if k < 2:
            g({"history": h, "step": k + 1, "t": 0.1 * k})
    with pytest.raises(GuardError, match="x1_hi") as err:
        g({"history": h, "step": 3, "t": 0.2})
    assert err.value.resumable  # the cli checkpoints before stopping
    assert math.isclose(g.cum["x1_hi"], 0.012)


def test_defaults_of_the_paper_cases_raise_no_resolution_warning():
    """gearpi's defaults (grid, step, chain, box) for the paper's 12 first-order pairs, its six
    second-order presets in case A and F_alpha2 in cases B and C are inside what was measured
    accurate: no resolution warning. With the sub-grid kernel limit at 1 (before session 14)
    F1 and every second-order default warned, though measured accurate (defaults.py,
    KERNEL_RATIO_MIN)."""
    runs = [(c, p) for c in "ABCD" for p in ("F1", "F2", "F3")]
    runs += [("A", p) for p in ("F_alpha1", "F_alpha2", "F_alpha3", "F_beta1", "F_beta2",
                                "F_beta3")] + [("B", "F_alpha2"), ("C", "F_alpha2")]
    for case, preset in runs:
        cfg = load_config(PAPER_TOML, [f"model.case={case!r}", f"noise.preset={preset!r}"])
        assert resolution_warnings(cfg) == [], (case, preset)


def test_resolution_warnings_fire_with_suggested_values():
    ok = load_config(PAPER_TOML)  # F2, the default grid, dt = t_p/100: measured accurate
    assert resolution_warnings(ok) == []
    # white noise on 81 x2 nodes: spread / spacing 0.31, the ratio measured 6x less accurate
    white = load_config(PAPER_TOML, ["noise.preset='none'", "noise.kind='white'",
                                     "grid.x2={min=-2.0, max=2.0, n=81}"])
    (msg,) = [m for m in resolution_warnings(white) if "noise spread" in m]
    assert "of x2" in msg and "suggested grid.x2.n >= " in msg
    n = int(msg.rsplit(">= ", 1)[1])
    wider = load_config(PAPER_TOML, ["noise.preset='none'", "noise.kind='white'",
                                     f"grid.x2={{min=-2.0, max=2.0, n={n}}}"])
    # the suggestion silences it (the finer x2 then crosses more cells per step: the CFL
    # warning may take over - the two ask opposite things of h, a trade-off reported as such)
    assert not any("noise spread" in m for m in resolution_warnings(wider))
    coarse = load_config(PAPER_TOML, ["pi.dt=0.2"])
    msgs = resolution_warnings(coarse)
    assert any("cells of x1" in m for m in msgs) and all("suggested pi.dt <= " in m
                                                         for m in msgs)
    dt = min(float(m.rsplit("<= ", 1)[1]) for m in msgs)
    assert resolution_warnings(load_config(PAPER_TOML, [f"pi.dt={dt * 0.99}"])) == []
    assert CFL_MAX > 72.23  # the largest ratio measured accurate (D-F3, BENCHMARKS) passes
    # case C: the chain's phase error per step against its chain's bound; F2, frozen chain:
    # t_p/100 measured inaccurate, t_p/400 not; matched chain (the default): t_p/100 accurate,
    # t_p/50 (3.9 rad) beyond what was measured
    c_coarse = load_config(PAPER_TOML, ["model.case='C'", "pi.dt=0.01", "pi.chain='frozen'"])
    (msg,) = [m for m in resolution_warnings(c_coarse) if "case C" in m]
    assert "suggested pi.dt = 0.0025 (case C's default step for that chain)" in msg
    m_coarse = load_config(PAPER_TOML, ["model.case='C'", "pi.dt=0.02"])
    (msg,) = [m for m in resolution_warnings(m_coarse) if "case C" in m]
    assert "pi.chain = 'matched'" in msg and "suggested pi.dt = 0.01 " in msg
    quiet = load_config(PAPER_TOML, ["model.case='C'"])
    assert quiet.pi.dt == 0.01 and quiet.pi.chain == "matched"
    assert not any("case C" in m for m in resolution_warnings(quiet))
    # (x1, x2) too coarse for the noise-driven std: F3 (std 0.069 in x1) on 241 nodes (2.8
    # spacings per std, measured inaccurate in case B); its default grid has >= 4 and is quiet
    f3 = ["noise.preset='F3'", "model.case='B'"]
    (msg,) = resolution_warnings(load_config(PAPER_TOML, [*f3, "grid.x1.n=241"]))
    assert msg.startswith("warning: x1 spacing") and "suggested grid.x1.n >= " in msg
    n = int(msg.rsplit(">= ", 1)[1])
    assert resolution_warnings(load_config(PAPER_TOML, [*f3, f"grid.x1.n={n}"])) == []
    assert resolution_warnings(load_config(PAPER_TOML, f3)) == []
    # case D (adaptive box by default): fewer nodes than its box rule asks (D-F2 on 721 x 481,
    # measured inaccurate) warns with the rule's counts; its default grid is quiet
    d = ["model.case='D'"]
    coarse_d = load_config(PAPER_TOML, [*d, "grid.x1.n=721", "grid.x2.n=481"])
    msgs = [m for m in resolution_warnings(coarse_d) if "adaptive box" in m]
    assert len(msgs) == 2 and msgs[0].endswith("suggested grid.x1.n >= 1169")
    assert msgs[1].endswith("suggested grid.x2.n >= 737")
    for preset in ("F1", "F2", "F3"):  # each measured to meet the target at its defaults
        quiet_d = resolution_warnings(load_config(PAPER_TOML, [*d, f"noise.preset='{preset}'"]))
        assert quiet_d == [], quiet_d
    # in 4D the node budget cuts case D's default to 361 x 241 (measured L1 0.17 / 0.19 with
    # F_alpha2): it warns with the rule's counts; C-F_alpha2's default (measured 0.0102 /
    # 0.0072) and a D-F_alpha2 grid at the counts it suggests are quiet
    d4 = [*d, "noise.preset='F_alpha2'"]
    (msg,) = resolution_warnings(load_config(PAPER_TOML, d4))
    assert "node budget" in msg and "361 x 241 of the 663 x 407" in msg
    assert msg.endswith("suggested grid.x1.n >= 663, grid.x2.n >= 407 (0.9 GiB a PDF array)")
    fine = [*d4, "grid.x1={min=-2.5, max=2.890758052068899, n=663}",
            "grid.x2={min=-1.7382138655261041, max=1.5628696748214856, n=407}"]
    assert not any("node budget" in m for m in resolution_warnings(load_config(PAPER_TOML, fine)))
    c4 = ["model.case='C'", "noise.preset='F_alpha2'"]
    assert not any("node budget" in m for m in resolution_warnings(load_config(PAPER_TOML, c4)))
    # the CFL ratio is per RK4 sub-step: D-F2's default t_p/50 with two is quiet (measured
    # accurate: 53 cells of x2 per sub-step), with one it is 105 cells a step (measured: the
    # filaments move, L1 0.023 in x2)
    (msg,) = resolution_warnings(load_config(PAPER_TOML, [*d, "pi.dt=0.02", "pi.substeps=1"]))
    assert "cells of x2 per step" in msg and "suggested pi.dt <= " in msg
    (msg,) = resolution_warnings(load_config(PAPER_TOML, [*d, "pi.dt=0.04", "pi.substeps=2"]))
    assert "per RK4 sub-step (pi.substeps = 2)" in msg
    # case C to the steady state: x3's loading phases realign every 2 pi / (lambda dx3 t_p)
    # = 39 periods on 31 nodes (measured: never settled); quiet once that exceeds the cap
    c = ["model.case='C'", "time.end='stationary'", "time.max_periods=150"]
    assert not any("realign" in m for m in resolution_warnings(load_config(PAPER_TOML, c)))
    # (its default x3 has 121 nodes: realigning after 156 periods); on 31 nodes:
    coarse_x3 = load_config(PAPER_TOML, [*c, "grid.x3.n=31"])
    (msg,) = [m for m in resolution_warnings(coarse_x3) if "realign" in m]
    assert "every 39 mesh periods" in msg and "suggested grid.x3.n >= " in msg
    n = int(msg.split(">= ")[1].split(",")[0])
    fine = load_config(PAPER_TOML, [*c, f"grid.x3.n={n}"])
    assert not any("realign" in m for m in resolution_warnings(fine))


# -- compare on files that are not gearpi results ---------------------------------------------
def test_compare_truncated_and_foreign_files_one_line(tmp_path, mcs_reference):
    data = mcs_reference.read_bytes()
    cut = tmp_path / "cut.nc"
    cut.write_bytes(data[: len(data) // 2])
    plain = tmp_path / "plain.nc"
    xr.Dataset({"pdf_x1": (("time", "x1"), np.ones((1, 3)))}).to_netcdf(plain,
                                                                      engine="h5netcdf")
    text = tmp_path / "notes.nc"
    text.write_text("hello\n")
    for bad, needle in ((cut, "not a readable NetCDF"), (plain, "not a gearpi result"),
                        (text, "not a readable NetCDF"), (tmp_path, "not found")):
        res = runner.invoke(app, ["compare", str(bad), str(mcs_reference)])
        assert res.exit_code == 2, (bad, res.output)
        assert needle in res.stderr and res.stderr.strip().count("\n") == 0, res.stderr


# -- hypothesis: valid configs run, invalid ones end in one line ------------------------------
axes = st.tuples(st.floats(-4.0, -0.5), st.floats(0.5, 4.0), st.integers(4, 12))


@st.composite
def small_valid(draw):
    case = draw(st.sampled_from("ABCD"))
    kinds = ["first_order", "second_order"] + (["white"] if case in "AB" else [])
    kind = draw(st.sampled_from(kinds))
    sets = [f"model.case='{case}'", "noise.preset='none'", f"noise.kind='{kind}'",
            f"noise.alpha={draw(st.floats(0.1, 5.0))}", f"noise.beta={draw(st.floats(0.1, 2.0))}",
            f"model.zeta={draw(st.floats(0.0, 0.5))}",
            f"model.backlash.enabled={draw(st.sampled_from(['true', 'false']))}",
            f"model.stiffness.kind='{draw(st.sampled_from(['square', 'constant', 'harmonic']))}'",
            f"time.unit='{draw(st.sampled_from(['periods', 'time']))}'",
            f"mcs.n_samples={draw(st.integers(1, 2000))}",
            f"mcs.scheme='{draw(st.sampled_from(['rkm', 'reference']))}'",
            f"mcs.chunk_size={draw(st.integers(1, 1000))}", f"mcs.seed={draw(st.integers(0, 99))}"]
    # save times (and 0) at least 1e-3 apart (closer ones: see the xfail test below); a first
    # save of end * 3.6e-156 made the base config itself invalid, and the invalid-key test
    # then saw the time.save error instead of its key's
    end = draw(st.one_of(st.just(0.0), st.floats(0.01, 0.2)))
    first = draw(st.one_of(st.just(0.0), st.floats(0.01, 0.9)))
    sets += [f"time.end={end}", f"time.save=[{end * first}, {end}]"
             if end > 0 else "time.save=[0.0]"]
    sets += ["pi.dt=0.05", "pi.dt_max=0.05"]  # the step cap (and so the reference sub-step)
    for name in ("x1", "x2", "x3", "x4"):
        lo, hi, n = draw(axes)
        sets.append(f"grid.{name}={{min={lo}, max={hi}, n={n}}}")
    return [x for s in sets for x in ("--set", s)]


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(small_valid())
def test_valid_configs_run_through_the_cli(tmp_path, sets):
    try:  # the rare draw the config rejects (two equal save times) is not a valid config
        load_config(PAPER_TOML, [x for x in sets if x != "--set"])
    except ConfigError:
        assume(False)
    out = tmp_path / "h.nc"
    out.unlink(missing_ok=True)
    res = runner.invoke(app, ["run", str(PAPER_TOML), "-o", str(out), "--method", "mcs", "-q",
                              "--allow-loss", *sets])
    assert res.exit_code == 0, (sets, res.output, res.exception)
    assert all(ln.startswith("warning:") for ln in res.stderr.splitlines() if ln.strip())
    with xr.open_dataset(out) as ds:
        assert np.all(np.isfinite(ds["pdf_x1"].values))
        assert np.all(ds["mass"].values <= 1.0 + 1e-12)


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(small_valid(), st.sampled_from(["fixed", "adaptive", "event"]))
def test_valid_configs_run_through_the_cli_with_pi(tmp_path, sets, stepping):
    """The same random valid configs through PI (2D, 3D, 4D; every stepping), <= 0.2 t_p."""
    sets = [*sets, "--set", f"pi.stepping='{stepping}'", "--set", "pi.dt_min=0.01"]
    try:
        load_config(PAPER_TOML, [x for x in sets if x != "--set"])
    except ConfigError:
        assume(False)
    out = tmp_path / "h.nc"
    out.unlink(missing_ok=True)
    res = runner.invoke(app, ["run", str(PAPER_TOML), "-o", str(out), "--method", "pi", "-q",
                              "--allow-loss", *sets])
    assert res.exit_code in (0, 3), (sets, res.output, res.exception)
    errors = [ln for ln in res.stderr.splitlines() if ln and not ln.startswith("warning:")]
    if res.exit_code == 3:  # only a NaN/Inf may stop an allowed run: one line, step and time
        assert len(errors) == 1 and errors[0].startswith("PDF error:"), res.stderr
        return
    assert errors == []
    with xr.open_dataset(out) as ds:
        assert np.all(np.isfinite(ds["pdf_x1"].values))


def test_pi_with_end_zero_runs(tmp_path):
    """Found by the PI test above: time.end = 0 is valid; the result is the initial PDF."""
    res = runner.invoke(app, ["run", str(PAPER_TOML), "-o", str(tmp_path / "x.nc"), "--method",
                              "pi", "-q", "--set", "time.end=0.0", "--set", "time.save=[0.0]"])
    assert res.exit_code == 0, res.stderr


def test_save_times_closer_than_rounding_are_refused_or_run(tmp_path):
    """Found by the test above: save times closer than the schedule's resolution
    (gearpi.config.MERGE_RTOL) are refused in one line naming time.save."""
    res = runner.invoke(app, ["run", str(PAPER_TOML), "-o", str(tmp_path / "x.nc"), "--method",
                              "mcs", "-q", "--set", "mcs.n_samples=10", "--set", "time.end=1e-20",
                              "--set", "time.save=[0.0, 1e-20]"])
    assert res.exit_code == 0 or (res.exit_code == 2 and "time.save" in res.stderr), res.stderr


# grid.x1's min lies above any default box: the box follows the noise-free envelope, which for a
# near-undamped model is not bounded (zeta = 1e-13, square stiffness: max x1 = 395226, so a min
# of 999 was a valid axis there and the run ended in the loss guard, exit 3)
BAD = st.sampled_from([
    ("mcs.n_samples", "0"), ("mcs.n_samples", "-5"), ("mcs.n_samples", "'many'"),
    ("time.end", "-1"), ("time.end", "nan"), ("time.end", "inf"),
    ("grid.x1", "{min=1, max=0, n=5}"),
    ("grid.x1", "{min=0, max=1, n=2}"), ("grid.x1", "{min=1e300}"), ("model.case", "'E'"),
    ("noise.kind", "'pink'"), ("model.bogus", "1"), ("mcs.seed", "-1"), ("pi.dt", "0"),
    ("time.save", "[0.5, 0.1]"), ("model.Omega_h", "0"), ("mcs.chunk_size", "1.5"),
])


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(small_valid(), BAD)
def test_invalid_configs_end_in_one_line_exit_2(tmp_path, sets, bad):
    key, value = bad
    res = runner.invoke(app, ["run", str(PAPER_TOML), "-o", str(tmp_path / "x.nc"), "--method",
                              "mcs", "-q", *sets, "--set", f"{key}={value}"])
    assert res.exit_code == 2, (bad, res.output)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("config error:"), res.stderr
    assert key.split(".")[-1] in lines[0] or key.split(".")[0] in lines[0], lines[0]


def test_x1_min_above_the_box_is_refused_for_a_near_undamped_model(tmp_path):
    """Found by the test above: a near-undamped model's default x1 box reaches x1 = 395226
    (zeta = 1e-13, square stiffness), so the BAD list's min must lie above any box."""
    res = runner.invoke(app, ["run", str(PAPER_TOML), "-o", str(tmp_path / "x.nc"), "--method",
                              "mcs", "-q", "--set", "model.zeta=1e-13", "--set",
                              "model.stiffness.kind='square'", "--set", "time.end=0.0",
                              "--set", "time.save=[0.0]", "--set", "grid.x1={min=1e300}"])
    assert res.exit_code == 2 and "grid.x1" in res.stderr, res.stderr
