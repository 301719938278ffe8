"""The benchmark harness: suite spec → runs → store → tables → docs (STYLE §5).

``python -m rgp_zoo.bench`` runs the ``quick`` suite and prints its table; see
:mod:`rgp_zoo.bench.cli` for the commands. The pieces:

* :mod:`~rgp_zoo.bench.presets` — named variants of the zoo (top-level ``models/``);
* :mod:`~rgp_zoo.bench.spec` — suites (``benchmarks/suites/``), strictly validated
  (:mod:`~rgp_zoo.bench.suites` the file, :mod:`~rgp_zoo.bench.columns` the
  metrics' columns, :mod:`~rgp_zoo.bench.registries` where names are looked up);
* :mod:`~rgp_zoo.bench.protocol` — normalise → fit → free-simulate → score
  (:mod:`~rgp_zoo.bench.units` the units, controls and input delay,
  :mod:`~rgp_zoo.bench.forecasting` fitting and simulating);
* :mod:`~rgp_zoo.bench.tasks` — one task (preset, dataset, seed) and its record;
  :mod:`~rgp_zoo.bench.runner` / :mod:`~rgp_zoo.bench.executors` — a sweep,
  local / process / Dask execution;
* :mod:`~rgp_zoo.bench.store` — one atomic record per finished task
  (:mod:`~rgp_zoo.bench.layout`, :mod:`~rgp_zoo.bench.integrity`,
  :mod:`~rgp_zoo.bench.lock`), ``results.nc`` (:mod:`~rgp_zoo.bench.results_file`,
  :mod:`~rgp_zoo.bench.results_attrs`);
* :mod:`~rgp_zoo.bench.report` — the docs' results pages: tables
  (:mod:`~rgp_zoo.bench.cells`, :mod:`~rgp_zoo.bench.tables`,
  :mod:`~rgp_zoo.bench.thesis_tables`), Markdown (:mod:`~rgp_zoo.bench.markdown`)
  and PNGs (:mod:`~rgp_zoo.bench.forecasts`, :mod:`~rgp_zoo.bench.plots`, drawn by
  :mod:`rgp_zoo.viz`).

Inside the package the modules import one another without circles (the report's
parts, the task and the sweep, the protocol and its calibration each point one
way).

Nothing here is imported eagerly and nothing switches float64 on at import.
"""
