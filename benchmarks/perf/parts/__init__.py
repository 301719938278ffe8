"""One module per measured part of ``perf_svi.py`` (the names of ``PARTS``).

A part's ``work_*`` functions run in a worker subprocess
(``perf_svi.py --worker KIND TASK``, :mod:`perf.workers`) and return JSON-able
results.
"""
