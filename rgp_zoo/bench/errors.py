"""Exceptions of the benchmark harness; each message says what, where and why."""

from __future__ import annotations

__all__ = [
    "BenchError",
    "DirtyTreeError",
    "PresetError",
    "ResultsCorruptError",
    "ResultsFolderError",
    "ResultsFormatError",
    "ResultsLockedError",
    "SchedulerUnreachableError",
    "SpecError",
    "TaskTimeoutError",
    "UnknownPresetError",
    "UnknownSuiteError",
    "UnmetRequirementsError",
]


class BenchError(Exception):
    """Base class of harness errors (the CLI prints these without a traceback)."""


class SpecError(BenchError, ValueError):
    """A suite file is malformed or names something that does not exist."""


class UnknownSuiteError(SpecError, KeyError):
    """No suite of that name; the message lists the valid ones."""

    def __str__(self) -> str:
        return str(self.args[0])


class PresetError(BenchError, ValueError):
    """A preset file is malformed (the message gives file and line where known)."""


class UnknownPresetError(PresetError, KeyError):
    """No preset of that name; the message lists the valid ones."""

    def __str__(self) -> str:
        return str(self.args[0])


class UnmetRequirementsError(BenchError):
    """A suite is valid but needs things that are not here yet.

    E.g. a preset whose architecture is not registered, or a dataset whose files
    have not been downloaded; the message lists each and what to do.
    """


class ResultsFormatError(BenchError):
    """A results folder was written by an incompatible harness version."""


class ResultsCorruptError(BenchError):
    """A results file is truncated, unreadable, or differs from its recorded hash.

    The message starts with the file's path and says what is wrong with it.
    """


class ResultsFolderError(BenchError, OSError):
    """The results folder (``--out``) cannot be created or is not a folder."""


class ResultsLockedError(BenchError):
    """Another run holds the results folder's lock (the message names its pid)."""


class DirtyTreeError(BenchError):
    """A run would write committed results from a git tree with uncommitted changes."""


class SchedulerUnreachableError(BenchError, ConnectionError):
    """``--scheduler`` could not be reached within the timeout."""


class TaskTimeoutError(BenchError, TimeoutError):
    """A task ran past its wall-clock limit."""
