"""The ``skeleton`` part, measured by ``perf_skeleton.py``."""

from __future__ import annotations

from perf.environment import set_precision


def work_skeleton(task: dict) -> dict:
    from perf_skeleton import measure  # noqa: PLC0415 - a sibling script

    set_precision("f64")
    return {"rows": measure(task["reps"])}
