"""The one switch of :mod:`rgp_zoo._fast`: ``RGP_ZOO_FAST`` and :func:`fast_path`.

``RGP_ZOO_FAST=1`` (the default, also when unset) selects the CPU-tuned
implementations; ``RGP_ZOO_FAST=0`` the plain reference path beside each of them.
:func:`fast_path` overrides the environment inside a ``with`` block (tests).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

__all__ = ["ENV", "enabled", "fast_path"]

#: the environment variable of the switch: ``1`` (default) tuned, ``0`` plain
ENV = "RGP_ZOO_FAST"
_ON = ("", "1", "on", "true", "yes")
_OFF = ("0", "off", "false", "no")
_override: list[bool] = []


def enabled() -> bool:
    """Whether the CPU-tuned path is selected (read when a function is traced).

    Raises:
        ValueError: ``RGP_ZOO_FAST`` is set to something other than 0/1 (on/off,
            true/false, yes/no).
    """
    if _override:
        return _override[-1]
    value = os.environ.get(ENV, "1").strip().lower()
    if value in _ON:
        return True
    if value in _OFF:
        return False
    raise ValueError(f"{ENV}={value!r}: expected 1 (tuned, the default) or 0 (plain)")


@contextlib.contextmanager
def fast_path(on: bool) -> Iterator[None]:
    """Select the tuned (``on``) or the plain path inside the block.

    The choice is read when JAX traces a function, so JAX's caches of functions
    traced before are cleared on entry and exit (the next call traces again).
    """
    import jax

    _override.append(bool(on))
    jax.clear_caches()
    try:
        yield
    finally:
        _override.pop()
        jax.clear_caches()
