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


def commands(bodies=None) -> list[str]:
    """Every shell command of the README's ``sh`` blocks, or of ``bodies`` (continuations
    joined, comments dropped)."""
    out = []
    for body in blocks("sh") if bodies is None else bodies:
        for line in body.replace("\\\n", " ").splitlines():
            line = line.split(" #")[0].strip()
            if line and not line.startswith("#"):
                out.append(line)
    return out


def run_commands(cmds, cwd) -> None:
    """Run each command (``.venv/bin/gearpi`` as this interpreter's ``-m gearpi``)."""
    for cmd in cmds:
        argv = shlex.split(cmd)
        if argv[0] == ".venv/bin/gearpi":
            argv = [sys.executable, "-m", "gearpi", *argv[1:]]
        res = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, (cmd, res.stderr[-3000:])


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
    install = [c for c in cmds if c.startswith("python3 -m venv")]  # checked, not run
    assert len(install) == 1 and "-e '.[dev]'" in install[0]
    gearpi = [c for c in cmds if c not in install]
    assert len(gearpi) >= 6 and all(c.startswith(".venv/bin/gearpi ") for c in gearpi)
    run_commands(gearpi, scratch)
    assert (scratch / "out" / "pi.png").is_file()
    assert (scratch / "out" / "fig02b_basins.png").is_file()


def test_every_python_block_runs(scratch):
    for code in blocks("python"):
        res = subprocess.run([sys.executable, "-c", code], cwd=scratch, capture_output=True,
                             text=True, timeout=300)
        assert res.returncode == 0, res.stderr[-3000:]
        assert res.stdout.strip(), "a README example prints what it computed"


def test_every_command_of_getting_started_runs(scratch):
    """The docs' first page (indented blocks) is held to the same rule as the README."""
    text = (ROOT / "docs" / "getting-started.md").read_text()
    bodies = [re.sub(r"^    ", "", b, flags=re.M) for b in re.findall(r"(?:^    .*\n)+", text,
                                                                       re.M)]
    gearpi = [c for c in commands(bodies) if c.startswith(".venv/bin/gearpi ")]
    assert len(gearpi) >= 6
    run_commands(gearpi, scratch)
    for code in re.findall(r"```python\n(.*?)```", text, re.S):
        res = subprocess.run([sys.executable, "-c", "import matplotlib\nmatplotlib.use('Agg')\n"
                              + code], cwd=scratch, capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr[-3000:]
