"""Docs examples run as the module ``__example__``: make that module importable.

``test_docs.py`` executes each example with ``__name__ = "__example__"`` and (through
``compile``) this package's ``from __future__ import annotations``, so annotations
are strings; a ``@dataclass`` in an example then looks its module up in
``sys.modules`` (to resolve ``ClassVar``), which fails for a module that is not
there. An empty stand-in module is registered for every docs test.
"""

from __future__ import annotations

import sys
import types

import pytest


@pytest.fixture(autouse=True)
def _example_module(monkeypatch):
    monkeypatch.setitem(sys.modules, "__example__", types.ModuleType("__example__"))
