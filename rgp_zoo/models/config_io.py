"""Architecture configs as JSON-ready dicts, back, and what identifies them.

A config is a frozen dataclass, possibly nested (:func:`config_to_dict`,
:func:`config_from_dict`); :func:`config_identity` is the part of it that
identifies a model and its fit (result hashes), without the fields marked
:data:`EXECUTION_ONLY` and without the fields marked
:data:`~rgp_zoo.core.config.IDENTITY_WHEN_SET` while they hold their default.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

from rgp_zoo.core.config import IDENTITY_WHEN_SET, ConfigError

__all__ = [
    "EXECUTION_ONLY",
    "config_from_dict",
    "config_identity",
    "config_to_dict",
]


#: dataclass field metadata of a config field that changes how a fit is computed
#: but not what it computes (the same ELBO, up to floating-point rounding): such
#: fields are left out of :func:`config_identity`
EXECUTION_ONLY = "execution_only"


def config_to_dict(config: Any) -> dict[str, Any]:
    """A JSON-ready dict of a (possibly nested) config dataclass."""
    return json.loads(json.dumps(dataclasses.asdict(config), default=list))


# IDENTITY_WHEN_SET (field metadata, defined beside TrainConfig at the bottom of
# the import graph): a field added after results were committed enters a config's
# identity only when it differs from its default


def config_identity(config: Any) -> dict[str, Any]:
    """What identifies a model and its fit, e.g. for result hashes.

    :func:`config_to_dict` without the :data:`EXECUTION_ONLY` fields (at any
    depth) and without :data:`IDENTITY_WHEN_SET` fields at their default.
    """
    out = config_to_dict(config)

    def drop(obj: Any, d: dict[str, Any]) -> None:
        for f in dataclasses.fields(obj):
            if f.metadata.get(EXECUTION_ONLY):
                d.pop(f.name, None)
            elif f.metadata.get(IDENTITY_WHEN_SET) and getattr(obj, f.name) == (
                f.default
            ):
                d.pop(f.name, None)
            elif dataclasses.is_dataclass(getattr(obj, f.name)) and isinstance(
                d.get(f.name), dict
            ):
                drop(getattr(obj, f.name), d[f.name])

    drop(config, out)
    return out


def config_from_dict(cls: type, data: dict[str, Any]) -> Any:
    """Rebuild a config dataclass from :func:`config_to_dict` output.

    Nested dataclass fields are rebuilt from their declared types; lists become
    tuples (configs are hashable). Unknown keys raise :class:`ConfigError`.
    """
    import typing

    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise ConfigError(
            f"unknown {cls.__name__} field(s) {sorted(unknown)}; valid: {sorted(names)}"
        )
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        hint = hints.get(name)
        if dataclasses.is_dataclass(hint) and isinstance(value, dict):
            value = config_from_dict(hint, value)
        elif isinstance(value, list):
            value = _tuplify(value)
        kwargs[name] = value
    return cls(**kwargs)


def _tuplify(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_tuplify(v) for v in value)
    return value
