"""``docs/performance.md`` is generated (``python benchmarks/perf_doc.py``): the
committed page is the render of the committed results, so neither drifts."""

from __future__ import annotations

import json

from perf.page.render import render
from perf.settings import DOC, RESULTS


def test_committed_page_is_the_render_of_the_committed_results():
    assert render(json.loads(RESULTS.read_text())) == DOC.read_text(), (
        "docs/performance.md differs from the render of "
        "benchmarks/results/perf_svi.json: run python benchmarks/perf_doc.py"
    )
