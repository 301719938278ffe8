"""Errors shared by every layer above the core.

:class:`ConfigError` is raised by the training options (:mod:`rgp_zoo.core.config`),
the sparse-GP layer's configuration (:mod:`rgp_zoo.gp.layer`) and every
architecture's ``Config``; defining it here lets all of them raise it without
importing one another.
"""

from __future__ import annotations

__all__ = ["ConfigError"]


class ConfigError(ValueError):
    """A model or training configuration is invalid (says which field and why)."""
