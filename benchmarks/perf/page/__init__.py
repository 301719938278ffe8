"""``docs/performance.md``: its sections, rendered from the results.

:func:`perf.page.render.render` puts the sections in their order; each module
renders a group of them from the report (``benchmarks/results/perf_svi.json``)
as a list of Markdown lines. Nothing here measures.
"""
