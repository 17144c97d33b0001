"""`gearpi paper` on a reduced set: every expected file, the cache reused on rerun, the report
loads in headless Chromium (every image decoded, a non-blank screenshot), the CLI's errors."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from conftest import CHROMIUM, NO_CHROMIUM, chromium
from gearpi.api import solve
from gearpi.paper import QUICK, run_paper, runs_for
from gearpi.paper.catalogue import CATALOGUE, NUMBERS, figure, with_level
from gearpi.paper.figures import PI4D_MISSING

#: tiny grids and few samples: the reduced set runs in seconds (its grids lose more than the
#: guard's limit in some runs: accepted here, test_a_refused_run_is_reported_as_refused)
TINY = with_level(QUICK, name="tiny", n3d=(20, 16, 6), n4d=(16, 12, 5, 5), pi_dt=0.1,
                  mcs_n=1000, mcs_dt=0.05, stationary_end=11, mcs_stationary=True,
                  basins=(11, 9), allow_loss=True, figures=None, note="")
#: one figure of every kind: basins, PSD, 3D marginals, stationary joint (sharing Fig. 4's
#: runs), 4D
ONLY = (2, 3, 4, 8, 13)
#: appended to a copy of the report: on load, write every image's naturalWidth into the DOM
IMG_PROBE = """<script>window.addEventListener("load", function () {
  var w = Array.from(document.images).map(function (i) {
    return i.complete ? i.naturalWidth : -1; });
  var el = document.createElement("pre"); el.id = "imgcheck"; el.textContent = JSON.stringify(w);
  document.body.appendChild(el); });</script>"""


class CountingSolver:
    """gearpi.api.solve, counting the calls per method."""

    def __init__(self):
        self.calls: list[str] = []

    def __call__(self, cfg, method, progress=False, **options):
        self.calls.append(method)
        return solve(cfg, method, progress=progress, **options)


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    """The reduced set, run twice into one folder (the second run must reuse everything)."""
    out = tmp_path_factory.mktemp("paper")
    first, second = CountingSolver(), CountingSolver()
    lines: list[str] = []
    s1 = run_paper(out, TINY, only=ONLY, solver=first, log=lines.append)
    s2 = run_paper(out, TINY, only=ONLY, solver=second, log=lines.append)
    return out, s1, s2, first, second, lines


def expected_runs():
    return {(r.method, r.cfg.to_toml()) for n in ONLY for r in runs_for(figure(n), TINY)}


def test_catalogue_covers_figures_2_to_19():
    assert NUMBERS == tuple(range(2, 20))
    assert len({f.stem for f in CATALOGUE}) == len(CATALOGUE)
    # Figs. 4 and 8 (same case) share their runs: one config per (method, filter)
    assert {(r.method, r.cfg.to_toml()) for r in runs_for(figure(4), TINY)} == \
        {(r.method, r.cfg.to_toml()) for r in runs_for(figure(8), TINY)}


def test_full_level_runs_at_gearpi_defaults():
    """The full set runs every case at gearpi's defaults (the accuracy BENCHMARKS.md measured
    them at): each PI run's [pi] section and grid are those of the paper's config written
    without [grid] and [pi], and each MCS run bins on its PI run's nodes (the distances need
    one grid). A level that forced its own step, box or active set (as TINY does) fails the
    first check; one that resolved the MCS grid at another end time, the last."""
    from gearpi.config import config_from_dict
    from gearpi.grid import resolve_grid
    from gearpi.model.presets import PAPER_INITIAL, PAPER_MODEL
    from gearpi.paper import FULL

    assert FULL.defaults and QUICK.defaults and not TINY.defaults

    def axes(cfg):
        return [(a.name, a.min, a.max, a.n) for a in resolve_grid(cfg).axes]

    for number in (4, 6, 7, 15):  # cases A, C, D in 3D; case A in 4D
        fig = figure(number)
        runs = runs_for(fig, FULL)
        for pi_run, mcs_run in zip(runs[::2], runs[1::2], strict=True):
            assert (pi_run.method, mcs_run.method) == ("pi", "mcs")
            plain = config_from_dict({
                "model": {**PAPER_MODEL, "excitation": "force", "case": fig.case},
                "noise": {"preset": pi_run.preset},
                "initial": {k: list(v) for k, v in PAPER_INITIAL.items()},
                "time": {"end": 10.0, "save": [10.0], "unit": "periods"}})
            assert pi_run.cfg.pi == plain.pi
            assert axes(pi_run.cfg) == axes(plain)
            assert mcs_run.cfg.grid == pi_run.cfg.grid
            assert mcs_run.cfg.mcs.n_samples == 1_000_000 and mcs_run.cfg.mcs.dt is None
    # the per-case rules show through: case D's adaptive box and active set, case C-F3's
    # graded step, case A 4D's active set
    d = runs_for(figure(7), FULL)[0].cfg.pi
    assert d.adapt_box and d.active_threshold > 0
    assert runs_for(figure(6), FULL)[4].cfg.pi.graded
    assert runs_for(figure(15), FULL)[0].cfg.pi.active_threshold > 0


def test_quick_level_is_the_full_sets_cases_a_and_b():
    """The quick set (``make run``) draws the figures of cases A and B and those without runs,
    each run the full set's (gearpi's defaults: the same [pi] and [grid]) with 4e5 MCS paths
    (sampling noise below 0.02 in x1 on PI's nodes, BENCHMARKS.md); no case C, D or 4D run,
    which take minutes each at their defaults."""
    from gearpi.paper import FULL
    from gearpi.paper.runner import select

    figs = select(QUICK.figures)
    assert [f.number for f in figs] == [2, 3, 4, 5, 8, 9, 12, 16]
    runs = 0
    for fig in figs:
        quick, full = runs_for(fig, QUICK), runs_for(fig, FULL)
        assert len(quick) == len(full) and (fig.case in ("A", "B") or not quick)
        for q, f in zip(quick, full, strict=True):
            assert q.method == f.method and q.dim == 3
            assert q.cfg.mcs.n_samples == 400_000
            assert q.cfg.model_copy(update={"mcs": f.cfg.mcs}) == f.cfg
            runs += 1
    assert runs == 24  # Figs. 8 and 9 share Figs. 4 and 5's 12 runs


def test_runtime_estimate_counts_each_runs_work():
    """The estimate's work per run: PI's nodes times its steps as its schedule has them (C-F3's
    graded steps at the full level: 1850 to 10 t_p, not 10 t_p / dt = 1000) and MCS's paths
    times its sub-steps as its schedule has them (the reference scheme's default there,
    graded as PI's steps: 16750 to 10 t_p, not 10 t_p / its longest t_p/500), each at RATES
    plus the per-run overhead."""
    import math

    from gearpi.paper import FULL
    from gearpi.paper.runner import OVERHEAD_S, RATES, run_cost_s, run_units
    from gearpi.problem import Problem

    pi_run, mcs_run = runs_for(figure(6), FULL)[4:6]
    assert pi_run.preset == mcs_run.preset == "F3"
    nodes = math.prod(Problem.from_config(pi_run.cfg).grid.shape)
    assert run_units(pi_run) == nodes * 1850
    assert run_units(mcs_run) == 1_000_000 * 16750
    assert run_cost_s(mcs_run) == pytest.approx(OVERHEAD_S["run"] + 1.675e10 / RATES[("mcs", 3)])


def test_every_expected_file(paper_run):
    out, s1, *_ = paper_run
    for n in ONLY:
        assert (out / f"{figure(n).stem}.png").stat().st_size > 10_000
    assert (out / "report.html").is_file() and (out / "distances.md").is_file()
    ok = {o.path for f in s1.figures for o in f.outcomes if o.error is None}
    assert set((out / "results").glob("*.nc")) == ok
    assert len(ok) >= len(expected_runs()) - 1  # all but, at most, the 4D PI run
    assert s1.failed == [], s1.failed


def test_first_run_computes_each_config_once_and_rerun_reuses_all(paper_run):
    _, s1, s2, first, second, lines = paper_run
    assert len(first.calls) == len(expected_runs())  # shared runs of Figs. 4/8 computed once
    assert second.calls == []  # nothing recomputed
    assert s2.computed == 0 and s2.reused == s1.computed
    assert any("expected runtime" in line for line in lines[:3])  # estimate printed first
    assert all(not o.cached for f in s1.figures for o in f.outcomes if o.error is None)
    assert "basins reused from cache" in s2.figures[0].notes


def test_report_content(paper_run):
    out, s1, *_ = paper_run
    page = (out / "report.html").read_text()
    for word in ("Excitation convention", "Eq. (11)", "Filter presets", "Initial filter state",
                 "Strang", "Hellinger", "L1 from MCS sampling noise", "load average"):
        assert word in page
    assert page.count("data:image/png;base64,") == len(ONLY)
    assert "src=\"http" not in page and "src='http" not in page  # self-contained
    fig13 = next(f for f in s1.figures if f.figure.number == 13)
    pi = next(o for o in fig13.outcomes if o.run.method == "pi")
    if pi.error:  # the 4D engine has not landed: marked, and the figure exists from MCS
        assert PI4D_MISSING in page
    # the distance table holds finite numbers for every 3D filter at 10 t_p
    rows = re.findall(r"\| A \| (F\d) \| 10 \| x1 \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \|",
                      (out / "distances.md").read_text())
    assert {r[0] for r in rows} == {"F1", "F2", "F3"}
    assert all(0 <= float(x) <= 2 for r in rows for x in r[1:])


@pytest.mark.skipif(CHROMIUM is None, reason=NO_CHROMIUM)
def test_report_in_headlesschromium(paper_run, tmp_path):
    out, *_ = paper_run
    probe = tmp_path / "probe.html"
    probe.write_text((out / "report.html").read_text() + IMG_PROBE)
    dom = chromium(["--virtual-time-budget=10000", "--dump-dom", probe.as_uri()], tmp_path)
    found = re.search(r'<pre id="imgcheck">([^<]*)</pre>', dom.stdout)
    assert found, dom.stderr[-2000:]
    widths = json.loads(found.group(1))
    assert len(widths) == len(ONLY) and all(w > 0 for w in widths), widths

    shot = tmp_path / "shot.png"
    res = chromium(["--window-size=1200,1600", f"--screenshot={shot}",
                     (out / "report.html").as_uri()], tmp_path)
    assert shot.is_file(), res.stderr[-2000:]
    from matplotlib.image import imread

    img = imread(shot)[..., :3]
    assert img.shape[:2] == (1600, 1200)
    not_white = (img < 0.9).any(axis=-1).mean()
    assert img.std() > 0.05 and not_white > 0.02, (img.std(), not_white)


def test_cli_errors_are_one_line_exit_2(tmp_path):
    for args in (["--only", "1"], ["--only", "4,x"]):
        res = subprocess.run([sys.executable, "-m", "gearpi", "paper", *args, "-o",
                              str(tmp_path)], capture_output=True, text=True, timeout=60)
        assert res.returncode == 2
        assert len(res.stderr.strip().splitlines()) == 1 and "--only" in res.stderr


def test_psd_figure_equal_energy():
    from gearpi.model.presets import filter_preset
    from gearpi.plot import filter_energy

    for name in ("F1", "F3", "F_alpha1", "F_beta3"):
        assert np.isclose(filter_energy(filter_preset(name)), 1.0, rtol=1e-6)


def test_missing_4d_pi_gives_mcs_only_figure_marked_in_report(tmp_path):
    """Until the 4D PI works (here: it raises), Figs. 13-19 come from MCS alone, marked."""

    def no_4d_pi(cfg, method, progress=False, **options):
        if method == "pi" and cfg.noise_filter().n_states == 2:
            raise NotImplementedError("second-order filter")
        return solve(cfg, method, progress=progress, **options)

    s = run_paper(tmp_path, TINY, only=(13,), solver=no_4d_pi, log=lambda _: None)
    assert s.failed == []  # a missing 4D PI is not a failure of the set
    assert (tmp_path / f"{figure(13).stem}.png").is_file()
    page = (tmp_path / "report.html").read_text()
    assert f"{PI4D_MISSING}: this figure shows MCS alone" in page
    assert len(list((tmp_path / "results").glob("*.nc"))) == 1  # the MCS run only


def test_a_refused_run_is_reported_as_refused(tmp_path):
    """Issue 16: the paper runner applies the guards of gearpi.api.solve. On the tiny grids
    without ``allow_loss`` Fig. 4's PI runs lose more than the limit through a face: each is
    reported refused with the guard's message (log, summary, report), not "ok"."""
    lines: list[str] = []
    s = run_paper(tmp_path, with_level(TINY, allow_loss=False), only=(4,), log=lines.append)
    pi = [o for f in s.figures for o in f.outcomes if o.run.method == "pi"]
    assert pi and all(o.status == "refused" and o.ds is None for o in pi)
    assert all(o.error.startswith("loss error:") and "through face" in o.error for o in pi)
    assert any("refused: loss error:" in line for line in lines)
    assert len(s.failed) == len(pi) and all(": refused: loss error:" in e for e in s.failed)
    assert "refused: loss error:" in (tmp_path / "report.html").read_text()
    mcs = [o for f in s.figures for o in f.outcomes if o.run.method == "mcs"]
    assert mcs and all(o.status in ("ok", "warning") and o.ds is not None for o in mcs)


def test_cli_paper_only_psd(tmp_path):
    res = subprocess.run([sys.executable, "-m", "gearpi", "paper", "--quick", "--only", "3,12",
                          "-o", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "expected runtime" in res.stderr.splitlines()[1]
    assert (tmp_path / "fig03_psd_first_order.png").is_file()
    assert (tmp_path / "fig12_psd_second_order_alpha.png").is_file()
    assert f"report: {tmp_path / 'report.html'}" in res.stdout
