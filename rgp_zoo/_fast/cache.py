"""Compiled programs kept across fits: the SVI step and its initialisation.

A fit of the same architecture, config and data shapes (seeds, tests, benchmark
tasks) reuses the jitted step and the jitted ``SVI.init`` of an earlier fit instead
of tracing and compiling them again: a latent-RGP step takes 11-15 s to compile on
the 2-core machines, and ``SVI.init`` run eagerly compiles every operation on its
own (the skeleton GP-NARX at thesis sizes: 368 small XLA programs, 11.5 of its
15.9 s set-up). With the switch off (:func:`rgp_zoo._fast.enabled`) nothing is
kept: every fit traces and compiles its step and initialisation afresh.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

from rgp_zoo._fast.switch import enabled

__all__ = ["CompiledCache"]


class CompiledCache:
    """A bounded least-recently-used map from hashable keys to compiled programs.

    Args:
        size: entries kept (the oldest beyond it are dropped).
    """

    def __init__(self, size: int = 32) -> None:
        self.size = int(size)
        self._entries: OrderedDict[tuple, Any] = OrderedDict()
        self._stats = {"hits": 0, "misses": 0}

    def get(self, key: tuple | None) -> Any | None:
        """The entry of ``key`` (made the most recent; counts a hit), or ``None``.

        ``None`` also when ``key`` is ``None`` or the switch is off.
        """
        if key is None or not enabled():
            return None
        value = self._entries.get(key)
        if value is not None:
            self._entries.move_to_end(key)
            self._stats["hits"] += 1
        return value

    def put(self, key: tuple | None, value: Any) -> None:
        """Keep ``value`` as the most recent entry of ``key``; count a miss.

        Nothing when ``key`` is ``None`` or the switch is off.
        """
        if key is None or not enabled():
            return
        self._stats["misses"] += 1
        self.remember(key, value)

    def remember(self, key: tuple, value: Any) -> None:
        """Keep ``value`` as the most recent entry of ``key`` (no count)."""
        if not enabled():
            return
        self._entries[key] = value
        self._entries.move_to_end(key)
        while len(self._entries) > self.size:
            self._entries.popitem(last=False)

    def info(self) -> dict[str, int]:
        """``{"hits", "misses", "size"}``."""
        return dict(self._stats, size=len(self._entries))

    def clear(self) -> None:
        """Forget every entry and reset the counts."""
        self._entries.clear()
        self._stats.update(hits=0, misses=0)
