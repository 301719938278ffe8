"""Exceptions of the motion-capture readers and the CMU downloader."""

from __future__ import annotations

from pathlib import Path

__all__ = ["ChecksumError", "DownloadError", "MocapFormatError"]


class MocapFormatError(ValueError):
    """An ASF or AMC file is malformed.

    The message starts with ``file:line:`` so editors and terminals can jump to the
    offending line.

    Attributes:
        path: the file (``"<string>"`` when parsing text that has no file).
        line: 1-based line number of the problem, or ``None`` for whole-file problems.
        reason: the message without the location prefix.

    """

    def __init__(self, path: str | Path, line: int | None, reason: str) -> None:
        self.path = str(path)
        self.line = line
        self.reason = reason
        where = self.path if line is None else f"{self.path}:{line}"
        super().__init__(f"{where}: {reason}")


class DownloadError(OSError):
    """A file could not be downloaded, or what arrived is not the file.

    Offline, HTTP error, dropped connection, a length that differs from the
    server's, or content that does not parse as the ASF/AMC file it should be. The
    message names the URL (or file) and what was wrong.
    """


class ChecksumError(DownloadError):
    """A downloaded file's SHA-256 differs from the published one."""
