"""The documentation site renders its equations offline: the built page of the model holds the
equations as math for MathJax, and loads MathJax from the site itself, never from the network;
the landing page shows a figure. The site is built here (its tutorial not executed: that is
`bash docs/build`'s, in tests/run)."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parent.parent / "docs"


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    out = tmp_path_factory.mktemp("site")
    r = subprocess.run(
        [sys.executable, "-m", "sphinx", "-b", "html", "-q", "-E", "-D", "nb_execution_mode=off"]
        + [str(DOCS), str(out)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr
    return out


def scripts(html: str) -> list[str]:
    return re.findall(r"<script[^>]*\bsrc=\"([^\"]+)\"", html)


def test_the_models_equations_are_math_for_mathjax(site):
    html = (site / "model.html").read_text()
    blocks = re.findall(r'<div class="math notranslate nohighlight">(.*?)</div>', html, re.S)
    # eq. (1), and eqs. (8)-(10) of the work equation, as display math
    assert any(r"P_s = \exp" in b and "(1)" in b for b in blocks), blocks
    assert any("(8)" in b and "(9)" in b and "(10)" in b for b in blocks), blocks
    assert '<span class="math notranslate nohighlight">' in html  # inline math too


def test_mathjax_is_loaded_from_the_site_itself(site):
    for page in ("model.html", "index.html"):
        srcs = scripts((site / page).read_text())
        assert not [s for s in srcs if "//" in s], srcs  # no URL: nothing from the network
        mathjax = [s for s in srcs if "mathjax" in s.lower()]
        assert mathjax, srcs
        for src in mathjax:
            assert (site / src.split("?")[0]).is_file(), src


def test_the_landing_page_shows_a_figure_and_ends_with_its_contents(site):
    html = (site / "index.html").read_text()
    assert re.search(r'<img[^>]*src="_images/figure12\.png"', html)
    assert "How these pages are built" not in html
