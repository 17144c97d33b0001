"""Golden results: small, fast runs through the command line, recorded before a refactor and
compared bitwise after it (issue 16).

    python benchmarks/golden.py record DIR [--only NAME ...]   # write DIR/NAME.nc per job
    python benchmarks/golden.py compare OLD NEW                 # every difference; exit 1 if
                                                                # any but additions

Every job is a fresh ``python -m gearpi`` process (an in-process run after others may differ
in the last bits, tests/test_robustness.py), run on 2 numba threads. The jobs cover PI and MCS
in 2D, 3D and 4D, cases A-D, a run to the steady state of each method, a sweep, a run with a
checkpoint folder and a run stopped by the loss guard then resumed from its checkpoint. The
comparison checks every variable and coordinate (dtype, shape, bytes) and every attribute
except those that record the run's machine, version or time (:data:`VOLATILE_ATTRS`).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import xarray as xr

ROOT = Path(__file__).resolve().parents[1]
PAPER = str(ROOT / "examples" / "paper.toml")

#: attributes that differ from run to run or machine to machine, not with the numbers
VOLATILE_ATTRS = {
    "gearpi_version", "source_digest", "wall_time_s", "cpu_time_s", "threads",
    "numba_threads", "machine", "python", "created", "resumed", "elapsed_s",
    "node_updates_per_s", "time_x_step_s", "time_z_step_s", "time_active_masks_s",
    "time_active_prefilter_s",
    "time_active_pullback_s",
}

GRID3 = ["--set", "grid.x1={min=-2.5, max=3.5, n=25}", "--set",
         "grid.x2={min=-2.5, max=2.5, n=19}", "--set", "grid.x3={min=-5.0, max=5.0, n=9}"]
GRID4 = [*GRID3, "--set", "grid.x4={min=-5.0, max=5.0, n=7}"]
SHORT = ["--set", "time.end=0.3", "--set", "time.save=[0.1, 0.3]"]
MCS = ["--set", "mcs.n_samples=20000", "--set", "mcs.chunk_size=5000", "--set", "mcs.seed=3"]


def _run(name, *args, method="pi"):
    return ("run", name, [PAPER, "--method", method, "-q", *args])


#: name -> (command, job arguments); ``run`` jobs write DIR/NAME.nc
JOBS = [
    _run("pi_A_3d", *SHORT, *GRID3),
    _run("pi_A_2d_white", *SHORT, "--set", "noise.preset='none'", "--set", "noise.kind='white'",
         "--set", "grid.x1={min=-2.5, max=3.5, n=25}", "--set",
         "grid.x2={min=-2.5, max=2.5, n=19}"),
    _run("pi_A_4d", *SHORT, *GRID4, "--set", "noise.preset='F_alpha2'"),
    _run("pi_A_adaptive", *SHORT, *GRID3, "--set", "pi.stepping='adaptive'"),
    _run("pi_A_event_newton", *SHORT, *GRID3, "--set", "pi.stepping='event'",
         "--set", "pi.pullback='newton'", "--set", "pi.spline_order=3"),
    _run("pi_B_3d", *SHORT, *GRID3, "--set", "model.case='B'"),
    _run("pi_C_3d", "--set", "time.end=0.2", *GRID3, "--set", "model.case='C'"),
    _run("pi_D_3d", *SHORT, *GRID3, "--set", "model.case='D'"),
    _run("pi_A_default_grid", "--set", "time.end=0.05", "--set", "noise.preset='F1'",
         "--set", "grid.x1={n=31}", "--set", "grid.x2={n=21}", "--set", "grid.x3={n=9}"),
    _run("pi_stationary", "--set", "time.end='stationary'", "--set", "time.max_periods=2",
         "--set", "time.save_phases=2", "--set", "pi.dt=0.05", *GRID3, "--allow-loss"),
    _run("mcs_A_3d_reference", *SHORT, *GRID3, *MCS, method="mcs"),
    _run("mcs_A_3d_rkm", *SHORT, *GRID3, *MCS, "--set", "mcs.scheme='rkm'", method="mcs"),
    _run("mcs_A_4d", *SHORT, *GRID4, *MCS, "--set", "noise.preset='F_alpha2'", method="mcs"),
    _run("mcs_A_2d_white", *SHORT, *MCS, "--set", "noise.preset='none'", "--set",
         "noise.kind='white'", "--set", "grid.x1={min=-2.5, max=3.5, n=25}", "--set",
         "grid.x2={min=-2.5, max=2.5, n=19}", method="mcs"),
    _run("mcs_B_3d", *SHORT, *GRID3, *MCS, "--set", "model.case='B'", method="mcs"),
    _run("mcs_C_3d", "--set", "time.end=0.2", *GRID3, *MCS, "--set", "model.case='C'",
         method="mcs"),
    _run("mcs_D_3d", *SHORT, *GRID3, *MCS, "--set", "model.case='D'", method="mcs"),
    _run("mcs_stationary", "--set", "time.end='stationary'", "--set", "time.max_periods=3",
         "--set", "time.tol=0.5", *GRID3, *MCS, "--set", "mcs.scheme='rkm'",
         "--set", "mcs.dt=0.05", method="mcs"),
    _run("pi_checkpointed", *SHORT, *GRID3, "--checkpoint", "{tmp}/ck_plain",
         "--checkpoint-every", "3"),
    ("resume", "pi_loss_resumed", [PAPER, "--method", "pi", "-q", "--set", "time.end=0.5",
                                   "--set", "pi.dt=0.01", "--set",
                                   "grid.x1={min=-1.2, max=3.5, n=25}", "--set",
                                   "grid.x2={min=-2.5, max=2.5, n=21}", "--set",
                                   "grid.x3={min=-5.0, max=5.0, n=9}"]),
    ("resume", "mcs_loss_resumed", [PAPER, "--method", "mcs", "-q", *SHORT, *MCS,
                                    "--set", "grid.x1={min=-1.0, max=3.5, n=25}", "--set",
                                    "grid.x2={min=-2.5, max=2.5, n=21}", "--set",
                                    "grid.x3={min=-5.0, max=5.0, n=9}"]),
    ("sweep", "sweep_pi", [PAPER, "-q", "--workers", "1", "--param",
                           "model.Omega_h=0.6:0.7:2", *SHORT, *GRID3]),
    ("sweep", "sweep_mcs_default_grid", [PAPER, "-q", "--method", "mcs", "--workers", "1",
                                         "--param", "model.F_m=0.25:0.3:2", *SHORT, *MCS,
                                         "--set", "grid.x3={min=-5.0, max=5.0, n=9}"]),
]


def _gearpi(args, tmp):
    env = dict(os.environ, NUMBA_NUM_THREADS="2", GEARPI_TRACEBACK="1")
    args = [a.replace("{tmp}", str(tmp)) for a in args]
    return subprocess.run([sys.executable, "-m", "gearpi", *args], capture_output=True,
                          text=True, env=env, cwd=ROOT)


def record(folder: Path, only=None) -> int:
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / "_tmp"
    failed = 0
    for kind, name, args in JOBS:
        if only and name not in only:
            continue
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        out = folder / f"{name}.nc"
        out.unlink(missing_ok=True)
        t0 = time.perf_counter()
        log = []
        if kind == "run":
            res = _gearpi(["run", *args, "-o", str(out)], tmp)
            log.append(res)
        elif kind == "resume":  # stopped by the loss guard (exit 3), resumed with --allow-loss
            ck = ["--checkpoint", str(tmp / "ck")]
            first = _gearpi(["run", *args, "-o", str(out), *ck], tmp)
            log.append(first)
            res = _gearpi(["run", *args, "-o", str(out), *ck, "--resume", "--allow-loss"], tmp)
            log.append(res)
            if first.returncode != 3:
                res = first
        else:  # sweep: the stacked file
            res = _gearpi(["sweep", *args, "-o", str(tmp / "sweep.nc")], tmp)
            log.append(res)
            if (tmp / "sweep.nc").exists():
                shutil.copy(tmp / "sweep.nc", out)
        (folder / f"{name}.log").write_text(
            "\n".join(f"rc={r.returncode}\n{r.stdout}\n{r.stderr}" for r in log))
        ok = res.returncode == 0 and out.exists()
        failed += not ok
        state = "ok" if ok else f"FAILED rc={res.returncode}"
        print(f"{name:28s} {state:12s} "
              f"{time.perf_counter() - t0:6.1f} s", flush=True)
    shutil.rmtree(tmp, ignore_errors=True)
    return failed


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    if isinstance(a, float) and isinstance(b, float):
        return np.float64(a).tobytes() == np.float64(b).tobytes()
    return type(a) is type(b) and a == b


def compare_files(pa: Path, pb: Path) -> list[str]:
    diffs = []
    with xr.open_dataset(pa, engine="h5netcdf") as da, xr.open_dataset(pb, engine="h5netcdf") \
            as db:
        for name in sorted(set(da.variables) | set(db.variables)):
            if name not in da.variables or name not in db.variables:
                diffs.append(f"variable {name}: only in {'old' if name in da else 'new'}")
                continue
            va, vb = da[name].values, db[name].values
            if not _same(va, vb):
                detail = ""
                if va.shape == vb.shape and va.dtype.kind == "f" == vb.dtype.kind:
                    detail = f" (max |diff| {np.nanmax(np.abs(va - vb)):.3g})"
                diffs.append(f"variable {name}: differs {va.dtype}{va.shape} vs "
                             f"{vb.dtype}{vb.shape}{detail}")
            if da[name].attrs != db[name].attrs:
                diffs.append(f"variable {name}: attrs differ")
        keys = (set(da.attrs) | set(db.attrs)) - VOLATILE_ATTRS
        for key in sorted(keys):
            if key not in da.attrs or key not in db.attrs:
                where, value = ("old", da.attrs[key]) if key in da.attrs else ("new", db.attrs[key])
                diffs.append(f"attr {key}: only in {where}: {value!r:.200}")
            elif not _same(da.attrs[key], db.attrs[key]):
                diffs.append(f"attr {key}: {da.attrs[key]!r:.200} -> {db.attrs[key]!r:.200}")
    return diffs


def compare(old: Path, new: Path) -> int:
    names = sorted({p.name for p in old.glob("*.nc")} | {p.name for p in new.glob("*.nc")})
    bad = grown = 0
    for name in names:
        pa, pb = old / name, new / name
        if not (pa.exists() and pb.exists()):
            print(f"{name}: missing in {'new' if pa.exists() else 'old'}")
            bad += 1
            continue
        diffs = compare_files(pa, pb)
        changed = [d for d in diffs if ": only in new" not in d]
        added = len(diffs) - len(changed)
        state = "identical" if not diffs else (
            f"{len(changed)} differences" + (f", {added} added" if added else "") if changed
            else f"identical in all it had; {added} added")
        print(f"{name}: {state}")
        for d in diffs:
            print(f"    {d}")
        bad += bool(changed)
        grown += bool(added) and not changed
    print(f"{len(names) - bad} of {len(names)} identical in every variable and attribute "
          f"they had ({grown} of them with added ones)")
    return bad


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record")
    r.add_argument("folder", type=Path)
    r.add_argument("--only", nargs="*")
    c = sub.add_parser("compare")
    c.add_argument("old", type=Path)
    c.add_argument("new", type=Path)
    a = ap.parse_args(argv)
    if a.cmd == "record":
        return int(record(a.folder, a.only) > 0)
    return int(compare(a.old, a.new) > 0)


if __name__ == "__main__":
    sys.exit(main())
