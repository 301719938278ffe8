"""Render ``docs/performance.md`` from ``benchmarks/results/perf_svi.json``.

``python benchmarks/perf_doc.py`` re-renders the page from the committed results
without running anything; ``perf_svi.py`` calls :func:`write_doc` after a run.
The sections live in :mod:`perf.page`.
"""

from __future__ import annotations

import json

from perf.page.render import render, write_doc
from perf.settings import DOC, RESULTS

__all__ = ["main", "render", "write_doc"]


def main() -> None:
    """Write the page from the committed results."""
    write_doc(json.loads(RESULTS.read_text()), DOC)


if __name__ == "__main__":
    main()
