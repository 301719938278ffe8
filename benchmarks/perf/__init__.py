"""The shared pieces of the performance scripts in ``benchmarks/``.

``perf_svi.py`` (measure and write), ``perf_doc.py`` (render the page) and
``perf_peer.py`` (the GPJax peer) are thin entry points over this package. Run as
``python benchmarks/<script>.py``, a script has ``benchmarks/`` as ``sys.path[0]``,
so ``import perf`` finds this package (the tests put ``benchmarks/`` on the path
through ``pythonpath`` in ``pyproject.toml``).

Modules, bottom to top (each imports only the ones above it):

* :mod:`perf.settings` - paths, problem sizes, the names of the parts.
* :mod:`perf.options` - what one run was asked to measure (``RunOptions``).
* :mod:`perf.problems` - the step configurations, the FLOP floor, synthetic windows.
* :mod:`perf.environment` - machine, threads, load, commit, precision switch.
* :mod:`perf.timing` - compile counter and interleaved timing.
* :mod:`perf.plain_step` - the hand-written plain-JAX SVGP step (the baseline).
* :mod:`perf.tables` - the Markdown tables the console and the page share.
* :mod:`perf.runner` - one worker in a subprocess of ``perf_svi.py``.
* :mod:`perf.store` - the results file: history of runs, ``--update`` merge.
* :mod:`perf.plots` - the scaling plots.
* :mod:`perf.parts` - one module per measured part: its ``work_*`` worker (run in
  a subprocess) and its ``measure_*`` step (run the worker, print a summary).
* :mod:`perf.workers` - worker name -> function, for ``perf_svi.py --worker``.
* :mod:`perf.page` - ``docs/performance.md`` from the results, a module per group
  of sections (:mod:`perf.page.render` puts them in order).
* :mod:`perf.run` - one run: the parts in order, then the results and the page.

The sibling scripts ``perf_latent.py``, ``perf_skeleton.py`` and
``profile_suite.py`` are imported as top-level modules; they import nothing here.
"""
