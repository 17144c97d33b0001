"""The documentation site (issue 19): it builds with warnings as errors, every gallery script
runs and writes the figure its page shows, and every page and image of the built site loads
in headless Chromium (skipped where Chromium is missing, as in tests/test_paper.py)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from html.parser import HTMLParser

import pytest

from conftest import CHROMIUM, NO_CHROMIUM, ROOT, chromium

GALLERY = sorted((ROOT / "examples" / "gallery").glob("*.py"))
#: put first into a copy of a page: on load, write what loaded into the DOM (every image's
#: natural width, the MathJax-rendered formulas, the stylesheets, the script errors)
PROBE = """<script>
window.__errors = [];
window.addEventListener("error", function (e) {
  window.__errors.push(String(e.message || (e.target && (e.target.src || e.target.href))));
}, true);
window.addEventListener("load", function () { setTimeout(function () {
  var out = {
    images: Array.from(document.images).map(function (i) {
      return [i.getAttribute("src"), i.complete ? i.naturalWidth : -1]; }),
    math: document.querySelectorAll("mjx-container").length,
    arithmatex: document.querySelectorAll(".arithmatex").length,
    sheets: document.styleSheets.length,
    title: document.title,
    errors: window.__errors
  };
  var el = document.createElement("pre"); el.id = "probe"; el.textContent = JSON.stringify(out);
  document.body.appendChild(el); }, 500); });
</script>"""


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The site built with ``mkdocs build --strict`` (what ``make docs`` does)."""
    out = tmp_path_factory.mktemp("site") / "site"
    res = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(out)],
                         cwd=ROOT, capture_output=True, text=True, timeout=300,
                         env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert res.returncode == 0, res.stderr[-3000:]
    return out, res.stderr


def test_site_builds_without_warnings(site):
    out, log = site
    assert "WARNING" not in log, log
    for page in ("index", "getting-started", "model", "methods", "validation", "physical",
                 "reference/cli", "reference/config", "api/solve", "gallery/index"):
        assert (out / f"{page}.html").is_file(), page
    cli = (out / "reference" / "cli.html").read_text()
    for command in ("run", "compare", "basins", "sweep", "physical", "plot", "paper"):
        assert f"gearpi {command}" in cli, command
    assert "[physical]" in cli  # unescaped from the rich markup
    config = (out / "reference" / "config.html").read_text()
    assert "noise_intensity" in config and "kg m^2" in config and "stationary" in config
    api = (out / "api" / "solve.html").read_text()
    assert "gearpi.api.solve" in api and "Parameters" in (out / "api" / "plot.html").read_text()
    assert "Case C against an independent oracle" in (out / "validation.html").read_text()


@pytest.mark.parametrize("script", GALLERY, ids=[p.stem for p in GALLERY])
def test_gallery_script_writes_the_figure_its_page_shows(script, tmp_path):
    page = ROOT / "docs" / "gallery" / f"{script.stem}.md"
    assert page.is_file(), f"no gallery page for {script.name}"
    text = page.read_text()
    assert f"img/{script.stem}.png" in text and f'"examples/gallery/{script.name}"' in text
    assert (ROOT / "docs" / "gallery" / "img" / f"{script.stem}.png").is_file()
    res = subprocess.run([sys.executable, str(script), str(tmp_path)], cwd=tmp_path,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    png = tmp_path / f"{script.stem}.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_every_gallery_page_has_a_script():
    pages = {p.stem for p in (ROOT / "docs" / "gallery").glob("*.md")} - {"index"}
    assert pages == {p.stem for p in GALLERY}
    assert len(GALLERY) >= 5


class _Links(HTMLParser):
    def __init__(self):
        super().__init__()
        self.links: list[str] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        for key in ("href", "src"):
            if a.get(key) and tag in ("a", "img", "script", "link"):
                self.links.append(a[key])


def test_every_internal_link_of_the_site_resolves(site):
    out, _ = site
    broken = []
    for page in out.rglob("*.html"):
        if page.name == "404.html":  # served from the site's root, with absolute links
            continue
        parser = _Links()
        parser.feed(page.read_text())
        for link in parser.links:
            if re.match(r"^[a-z]+:", link) or link.startswith("#"):
                continue
            target = (page.parent / link.split("#")[0].split("?")[0]).resolve()
            if not target.exists():
                broken.append(f"{page.relative_to(out)} -> {link}")
    assert broken == []


@pytest.mark.skipif(CHROMIUM is None, reason=NO_CHROMIUM)
def test_every_page_and_image_loads_in_headlesschromium(site, tmp_path):
    out, _ = site
    from concurrent.futures import ThreadPoolExecutor

    def load(page):
        probe = page.with_name(f"_probe_{page.name}")
        probe.write_text(page.read_text().replace("<head>", "<head>" + PROBE, 1))
        dom = chromium(["--allow-file-access-from-files", "--virtual-time-budget=15000",
                        "--dump-dom", probe.as_uri()], tmp_path)
        probe.unlink()
        found = re.search(r'<pre id="probe">([^<]*)</pre>', dom.stdout)
        assert found, (page, dom.stderr[-2000:])
        return str(page.relative_to(out)), json.loads(found.group(1).replace("&amp;", "&")
                                                      .replace("&quot;", '"'))

    pages = sorted(p for p in out.rglob("*.html") if p.name != "404.html")
    with ThreadPoolExecutor(2) as pool:  # a browser per page, two at a time
        results = dict(pool.map(load, pages))
    bad = {k: v for k, v in results.items()
           if v["errors"] or not v["title"] or v["sheets"] < 1
           or any(w <= 0 for _, w in v["images"])}
    assert bad == {}, bad
    images = sum(len(v["images"]) for v in results.values())
    assert images >= 7  # the start page's figure, one per gallery page, the paper's
    for name in ("model.html", "methods.html"):  # the equations are typeset by MathJax
        v = results[name]
        assert v["arithmatex"] > 5 and v["math"] >= v["arithmatex"], (name, v)

    shot = tmp_path / "index.png"
    res = chromium(["--window-size=1280,1000", f"--screenshot={shot}",
                     (out / "index.html").as_uri()], tmp_path)
    assert shot.is_file(), res.stderr[-2000:]
    from matplotlib.image import imread

    img = imread(shot)[..., :3]
    not_white = (img < 0.9).any(axis=-1).mean()
    assert img.std() > 0.05 and not_white > 0.02, (img.std(), not_white)


def test_docs_name_only_pages_that_exist():
    """Code and docs point users to ``docs/<page>.md`` files: each must exist."""
    texts = [p.read_text() for p in [*ROOT.glob("src/**/*.py"), *ROOT.glob("docs/**/*.md"),
                                     ROOT / "README.md"]]
    named = {m for t in texts for m in re.findall(r"docs/([\w/-]+\.md)", t)}
    missing = sorted(n for n in named if not (ROOT / "docs" / n).is_file()
                     and n not in ("reference/cli.md", "reference/config.md"))
    assert named and missing == []
