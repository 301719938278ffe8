"""One module per measured part of ``perf_svi.py`` (the names of ``PARTS``).

A part's ``work_*`` functions run in a worker subprocess
(``perf_svi.py --worker KIND TASK``, :mod:`perf.workers`) and return JSON-able
results; its ``measure_<part>(report, opts)`` runs in the parent
(:data:`perf.run.MEASURE`): it starts the worker, stores the result in the report
and prints a summary.
"""
