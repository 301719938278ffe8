"""Names and format version of a results folder (see :mod:`rgp_zoo.bench.store`)."""

from __future__ import annotations

__all__ = ["FORMAT_VERSION", "STATUSES", "task_file_stem"]


FORMAT_VERSION = 1


STATUSES = ("ok", "failed", "diverged", "skipped", "missing")


def task_file_stem(preset: str, dataset: str, seed_index: int) -> str:
    """File name stem of a task's record and samples."""
    return f"{preset}__{dataset}__seed{seed_index}"
