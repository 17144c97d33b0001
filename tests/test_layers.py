"""The layering of gearpi (issue 16): the import-linter contracts of pyproject.toml hold on the
package, and an upward import - here one inside a function, the kind that hid the import
circles - breaks them."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

from conftest import ROOT

LINT = Path(sys.executable).with_name("lint-imports")


def _lint(src: Path, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(src))
    return subprocess.run([str(LINT), "--config", str(ROOT / "pyproject.toml"), "--no-cache"],
                          capture_output=True, text=True, cwd=cwd, env=env, timeout=300)


def test_the_package_keeps_its_contracts(tmp_path):
    res = _lint(ROOT / "src", tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "broken" in res.stdout and " 0 broken" in res.stdout


def test_an_upward_import_breaks_the_layers(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(ROOT / "src" / "gearpi", src / "gearpi",
                    ignore=shutil.ignore_patterns("__pycache__"))
    grid = src / "gearpi" / "grid.py"  # the problem layer reaching up to the engines
    grid.write_text(grid.read_text(encoding="utf-8")
                    + "\n\ndef _back():\n    from .pi import solver\n\n    return solver\n",
                    encoding="utf-8")
    res = _lint(src, tmp_path)
    assert res.returncode == 1, res.stdout + res.stderr
    assert "gearpi imports downward only BROKEN" in res.stdout
    assert "gearpi.grid -> gearpi.pi.solver" in res.stdout
