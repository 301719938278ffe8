"""What one run of ``perf_svi.py`` was asked to measure, and how."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, kw_only=True)
class RunOptions:
    """The command line of one run, resolved.

    Attributes:
        mode: ``quick``, ``standard`` or ``full`` (the step grid and repeats).
        reps: timed steps per step configuration.
        skip: the parts not measured (``--skip``, and all but ``--update``'s).
        env: environment the worker subprocesses get on top of this process's.
        update: re-measure into the existing results file (``--update``).
        no_write: print only (``--no-write``).
    """

    mode: str
    reps: int
    skip: frozenset[str]
    env: dict[str, str]
    update: bool
    no_write: bool
