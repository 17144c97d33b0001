"""Shared fixtures: configs of the paper and of the linear model."""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

from gearpi.config import Config, load_config

ROOT = Path(__file__).resolve().parents[1]
PAPER_TOML = ROOT / "examples" / "paper.toml"


@pytest.fixture
def paper_cfg() -> Config:
    return load_config(PAPER_TOML)


def linear_cfg(*overrides: str) -> Config:
    """The paper's config with backlash disabled (the linear, Gaussian model)."""
    return load_config(PAPER_TOML, ["model.backlash.enabled=false", *overrides])


#: headless Chromium for the tests that open HTML (the report, the docs site); None: skipped
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu",
                  "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--no-first-run"]
NO_CHROMIUM = "chromium is not installed (Debian: apt-get install chromium; .ci/run installs it)"


def chromium(args, cwd) -> subprocess.CompletedProcess:
    """Run headless Chromium with ``args`` (a fresh profile under ``cwd``)."""
    user = tempfile.mkdtemp(prefix="chromium-", dir=cwd)
    return subprocess.run([CHROMIUM, *CHROMIUM_FLAGS, f"--user-data-dir={user}", *args],
                          capture_output=True, text=True, timeout=90, cwd=cwd)
