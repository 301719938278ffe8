"""GPJax peer for ``perf_svi.py`` (optional: ``pip install .[peer]``).

``perf_svi.py`` measures it as its ``peer`` part; the measurement is
:func:`perf.parts.peer.work_peer` (its docstring says what is compared) and the
table :func:`perf.tables.peer_table`. This module keeps both names importable.
"""

from __future__ import annotations

from perf.parts.peer import work_peer
from perf.tables import peer_table

__all__ = ["peer_table", "work_peer"]
