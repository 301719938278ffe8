"""The architectures page shows a graphical model per architecture, and the script that
draws them (``benchmarks/make_graphical_models.py``) has a function per figure.

Cheap: the page is parsed and the script imported, nothing is drawn.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "architectures.md"
SCRIPT = ROOT / "benchmarks" / "make_graphical_models.py"

#: architecture section heading (its registry name in backticks) → figure stem
FIGURES = {
    "gp_narx": "gp_narx",
    "gp_narx_skeleton": "gp_narx_skeleton",
    "latent_rgp": "latent_rgp",
    "mixed": "mixed",
    "gp_ssm": "gp_ssm",
}


def _sections(text: str) -> dict[str, str]:
    """``## Title — `name` `` sections by registry name, each with its body."""
    parts = re.split(r"^## ", text, flags=re.M)
    out = {}
    for part in parts[1:]:
        heading, _, body = part.partition("\n")
        m = re.search(r"`(\w+)`\s*$", heading)
        if m:
            out[m.group(1)] = body
    return out


@pytest.mark.parametrize("name", sorted(FIGURES))
def test_section_shows_its_graphical_model(name):
    sections = _sections(PAGE.read_text())
    assert name in sections, f"no '## … — `{name}`' section in {PAGE.name}"
    images = re.findall(r"!\[([^\]]*)\]\((assets/graph_\w+\.png)\)", sections[name])
    expected = f"assets/graph_{FIGURES[name]}.png"
    assert [p for _, p in images] == [expected], (
        f"section `{name}` should show {expected}, found {images}"
    )
    alt = images[0][0]
    assert len(alt.split()) >= 5, f"alt text of {expected} is too short: {alt!r}"
    assert (ROOT / "docs" / expected).is_file(), f"docs/{expected} is missing"


def test_script_has_a_function_per_figure():
    spec = importlib.util.spec_from_file_location("make_graphical_models", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert set(module.FIGURES) == set(FIGURES.values())
    for stem, draw in module.FIGURES.items():
        assert callable(draw) and draw.__name__ == stem
        assert draw.__doc__, f"{stem} has no docstring"
