"""The ``latent`` and ``compile_anatomy`` parts, measured by ``perf_latent.py``."""

from __future__ import annotations

from perf.environment import set_precision


def work_latent(task: dict) -> dict:
    from perf_latent import measure  # noqa: PLC0415 - a sibling script

    set_precision("f64")
    return {"rows": measure(task["steps"])}


def work_compile_anatomy(task: dict) -> dict:
    from perf_latent import compile_anatomy  # noqa: PLC0415 - a sibling script

    set_precision("f64")
    return {"rows": compile_anatomy()}
