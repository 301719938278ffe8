"""The built site works offline and reads at 1280 px (issue 26).

One Sphinx build per test worker (module fixture, ``-W``: a warning fails it) serves
every check here:

* the maths renderer is the vendored MathJax under ``_static/mathjax``: no page
  loads a script from the network;
* result cells ``mean ± s.e.`` are split for the compact-table CSS;
* every public module of the package has an API entry in ``docs/api.md``;
* with headless Chromium installed (``/usr/bin/chromium``, Debian's ``chromium``
  package), the landing, architectures, result and calibration pages are opened
  offline at 1280 px and must show typeset maths (no raw TeX), no table wider
  than its box, no page wider than the window and no broken image. Without
  Chromium that test skips; to run it: ``apt-get install chromium``, then
  ``python -m pytest tests/docs/test_docs_site.py -n 0``.
"""

from __future__ import annotations

import importlib
import json
import pkgutil
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import rgp_zoo

ROOT = Path(__file__).resolve().parents[2]
PROBE = Path(__file__).with_name("browser_probe.html")
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
# the pages a reader lands on, and the widest tables of the site
BROWSER_PAGES = [
    "index.html",
    "architectures.html",
    "results/ci.html",
    "results/sysid.html",
    "results/thesis.html",
    "calibration.html",
]


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    pytest.importorskip("sphinx")
    pytest.importorskip("myst_parser")
    out = tmp_path_factory.mktemp("site") / "html"
    result = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
         str(ROOT / "docs"), str(out)],
        capture_output=True, text=True, check=False,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    return out


@pytest.mark.slow  # builds the whole site
@pytest.mark.timeout(600)
def test_sphinx_build_has_no_warnings(site):
    """The site builds under ``-W``: the fixture's build fails on any warning."""
    assert (site / "index.html").is_file()


def _pages(site: Path) -> list[Path]:
    return sorted(p for p in site.rglob("*.html") if "_static" not in p.parts)


@pytest.mark.slow  # builds the whole site
@pytest.mark.timeout(600)
def test_maths_is_rendered_by_the_vendored_mathjax(site):
    with_math = 0
    for page in _pages(site):
        html = page.read_text(encoding="utf-8")
        remote = re.findall(r'<script[^>]+src="(https?:[^"]+)"', html)
        assert not remote, f"{page.relative_to(site)} loads {remote}"
        if 'class="math' not in html:
            continue
        with_math += 1
        srcs = re.findall(r'<script[^>]+src="([^"]*mathjax[^"]*)"', html)
        assert srcs, f"{page.relative_to(site)} has maths but no MathJax script"
        for src in srcs:
            local = (page.parent / src.split("?")[0]).resolve()
            assert local.is_file(), f"{page.relative_to(site)}: {src} not in the site"
            assert local.is_relative_to(site.resolve() / "_static" / "mathjax")
    assert with_math >= 3, "expected maths on the architectures, notation … pages"


@pytest.mark.slow  # needs the built site
def test_result_cells_put_the_standard_error_on_its_own_line(site):
    html = (site / "results" / "ci.html").read_text(encoding="utf-8")
    assert re.search(r'<td class="[^"]*\bnum\b[^"]*"><p>(<strong>)?0\.\d+<span '
                     r'class="pm">± ', html), "no split mean ± s.e. cell in results/ci"
    assert 'class="docutils align-default numbers"' in html or re.search(
        r'<table class="[^"]*\bnumbers\b', html)


def _public_modules() -> list[str]:
    """Every module without a ``_`` in its path; empty package files excepted."""
    names = []
    for info in pkgutil.walk_packages(rgp_zoo.__path__, "rgp_zoo."):
        parts = info.name.split(".")
        if any(p.startswith("_") for p in parts):
            continue
        if info.ispkg and not importlib.import_module(info.name).__doc__:
            continue  # an empty __init__.py: nothing to document
        names.append(info.name)
    return names


def test_every_public_module_has_an_api_entry():
    api = (ROOT / "docs" / "api.md").read_text(encoding="utf-8")
    documented = set(
        re.findall(r"^\.\. (?:automodule|py:module):: (\S+)", api, flags=re.M))
    missing = [m for m in _public_modules() if m not in documented]
    assert not missing, f"docs/api.md lacks an automodule entry for {missing}"


def _probe(page: Path) -> dict:
    """Open ``page`` (a copy with the probe script) in headless Chromium."""
    html = page.read_text(encoding="utf-8")
    copy = page.with_name(f"__probe_{page.name}")
    copy.write_text(html.replace("</body>", PROBE.read_text() + "</body>"),
                    encoding="utf-8")
    try:
        result = subprocess.run(
            [CHROMIUM, "--headless=new", "--no-sandbox", "--disable-gpu",
             "--hide-scrollbars", "--window-size=1280,900",
             "--virtual-time-budget=20000", "--dump-dom", copy.as_uri()],
            capture_output=True, text=True, timeout=120, check=False,
        )
    finally:
        copy.unlink()
    m = re.search(r'<pre id="rgp-probe">(.*?)</pre>', result.stdout, flags=re.S)
    assert m, f"the probe did not report on {page.name}: {result.stderr[-2000:]}"
    return json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))


@pytest.mark.slow  # needs the built site and a browser
@pytest.mark.timeout(900)
@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium is not installed")
@pytest.mark.parametrize("name", BROWSER_PAGES)
def test_pages_read_offline_at_1280_px(site, name):
    page = site / name
    got = _probe(page)
    where = name
    assert got["viewport"] == 1280, got
    assert got["pageScroll"] <= got["viewport"], f"{where}: the page scrolls sideways"
    assert got["rawTex"] == 0, f"{where}: {got['rawTex']} text node(s) of raw TeX"
    if 'class="math' in page.read_text(encoding="utf-8"):
        assert got["mjx"] > 0, f"{where}: maths present but nothing typeset"
    broken = [i["src"] for i in got["images"] if not i["ok"]]
    assert not broken, f"{where}: broken images {broken}"
    clipped = [t for t in got["tables"] if t["scroll"] > t["client"] + 2]
    assert not clipped, f"{where}: tables wider than their box: {clipped}"


def test_the_landing_pages_headline_numbers_are_the_committed_ones():
    """Every number of docs/index.md's headline table is printed on results/ci."""
    index = (ROOT / "docs" / "index.md").read_text(encoding="utf-8")
    ci = (ROOT / "docs" / "results" / "ci.md").read_text(encoding="utf-8")
    cells = re.findall(r"\| (\d[^|]*± [^|]*?) (?=\|)", index)
    assert len(cells) >= 10, cells
    for cell in cells:
        assert cell in ci, f"{cell!r} is not on docs/results/ci.md"


def test_the_readme_and_the_quick_start_show_the_same_example():
    def example(path: Path) -> list[str]:
        return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)

    assert example(ROOT / "README.md") == example(ROOT / "docs" / "quickstart.md")
