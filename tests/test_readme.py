"""The README (issue 19): under 10 KB, and every command of its code blocks runs.

The quick start is small by design (coarse grid, 3 mesh periods, --set options written out),
so its commands run here as they stand, in a scratch folder holding ``examples/``. ``make``
targets are checked with ``make -n`` (``make test`` is what runs this test); ``make run``'s
command is run on its fastest figures (``--only 2,3``: basins and PSDs, no PI or MCS)."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys

import pytest

from conftest import ROOT

README = ROOT / "README.md"
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.M | re.S)


def blocks(kind: str) -> list[str]:
    return [body for lang, body in FENCE.findall(README.read_text()) if lang == kind]


def commands() -> list[str]:
    """Every shell command of the README's ``sh`` blocks (continuations joined, comments
    dropped)."""
    out = []
    for body in blocks("sh"):
        for line in body.replace("\\\n", " ").splitlines():
            line = line.split(" #")[0].strip()
            if line and not line.startswith("#"):
                out.append(line)
    return out


def test_readme_is_short_and_starts_with_the_two_commands():
    text = README.read_text()
    assert len(text.encode()) < 10_000
    first = text.splitlines()[:6]
    assert any(ln.startswith("make run") for ln in first)
    assert any(ln.startswith("make test") for ln in first)
    for link in re.findall(r"\]\(([^)#]+)\)", text):  # every link and image exists
        assert (ROOT / link).exists(), link


def test_make_targets_of_the_readme_exist():
    targets = [c.split()[1] for c in commands() if c.startswith("make ")]
    assert targets[:2] == ["run", "test"]
    for target in targets:
        res = subprocess.run(["make", "-n", target], cwd=ROOT, capture_output=True, text=True,
                             timeout=60)
        assert res.returncode == 0, res.stderr


def test_make_run_command_runs(tmp_path):
    """``make run``'s own command (from the Makefile), on its fastest figures."""
    rule = re.search(r"^run:.*\n\t(.*)$", (ROOT / "Makefile").read_text(), re.M).group(1)
    argv = shlex.split(rule.replace("$(BIN)/gearpi", "gearpi"))
    assert argv[:3] == ["gearpi", "paper", "--quick"]
    argv = [sys.executable, "-m", "gearpi", *argv[1:]]
    argv[argv.index("-o") + 1] = str(tmp_path / "out")
    res = subprocess.run([*argv, "--only", "2,3"], cwd=tmp_path, capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    assert (tmp_path / "out" / "report.html").is_file()


@pytest.fixture
def scratch(tmp_path):
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    return tmp_path


def test_every_quick_start_command_runs(scratch):
    cmds = [c for c in commands() if not c.startswith("make ")]
    gearpi = [c for c in cmds if c.startswith(".venv/bin/gearpi ")]
    assert len(gearpi) >= 6
    for cmd in cmds:
        argv = shlex.split(cmd)
        if argv[0] == ".venv/bin/gearpi":
            argv = [sys.executable, "-m", "gearpi", *argv[1:]]
        elif argv[:3] == ["python3", "-m", "venv"]:  # the install line: checked, not run
            assert "-e '.[dev]'" in cmd
            continue
        res = subprocess.run(argv, cwd=scratch, capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, (cmd, res.stderr[-3000:])
    assert (scratch / "out" / "pi.png").is_file()
    assert (scratch / "out" / "fig02b_basins.png").is_file()


def test_every_python_block_runs(scratch):
    for code in blocks("python"):
        res = subprocess.run([sys.executable, "-c", code], cwd=scratch, capture_output=True,
                             text=True, timeout=300)
        assert res.returncode == 0, res.stderr[-3000:]
        assert res.stdout.strip(), "a README example prints what it computed"
