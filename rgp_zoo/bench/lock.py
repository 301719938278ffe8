"""One run per results folder: an exclusive ``flock`` on ``DIR/.lock``.

See :mod:`rgp_zoo.bench.store`; :func:`check_output_folder` refuses a folder that
cannot be created before any lock is taken.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import socket
import sys
from pathlib import Path

from rgp_zoo.bench.errors import ResultsFolderError, ResultsLockedError

__all__ = ["LOCK_NAME", "FolderLock", "check_output_folder"]

#: the lock file inside a results folder
LOCK_NAME = ".lock"


def check_output_folder(path: str | Path) -> Path:
    """Refuse a results folder that is a file or cannot be created (creates none).

    Raises:
        ResultsFolderError: ``path`` or an existing ancestor is not a folder, or
            the nearest existing ancestor is not writable.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ResultsFolderError(
            f"{path}: exists and is not a folder; --out needs a results folder"
        )
    probe = path
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise ResultsFolderError(
            f"{path}: cannot be created, {probe} is a file, not a folder"
        )
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ResultsFolderError(
            f"{path}: cannot be created or written ({probe} is not writable)"
        )
    return path


class FolderLock:
    """An exclusive, non-blocking ``flock`` on ``folder/.lock``.

    The file holds the holder's pid, host, command and start time (JSON), for
    the error another run gets. Released by :meth:`release` (which removes the
    file) or by the kernel when the process dies (the file stays, unlocked).

    Args:
        folder: an existing folder.
        command: what the holder runs (default: ``sys.argv``).
    """

    def __init__(self, folder: str | Path, command: str | None = None) -> None:
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME
        self.command = command if command is not None else " ".join(sys.argv)
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        """Whether this object holds the lock."""
        return self._fd is not None

    def acquire(self) -> FolderLock:
        """Take the lock or raise.

        Raises:
            ResultsLockedError: another process (or store) holds it.
            ResultsFolderError: the lock file cannot be created.
        """
        try:
            import fcntl
        except ImportError:  # Windows: no flock; one run per folder is on the user
            return self
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise ResultsFolderError(
                    f"{self.folder}: cannot create its lock file {self.path} ({exc})"
                ) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise ResultsLockedError(
                    f"{self.folder} is in use by another run ({self._holder()}); "
                    "one run per results folder at a time: wait for it to finish "
                    "or use another --out folder"
                ) from None
            # a holder that released (and removed the file) between our open and
            # our flock leaves us locking an orphan inode: retry on the new file
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        info = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "command": self.command,
            "since": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M:%S UTC"),
        }
        # written in place, not by os.replace: the lock belongs to this inode
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(info).encode(), 0)
        self._fd = fd
        return self

    def _holder(self) -> str:
        try:
            info = json.loads(self.path.read_text())
            return (
                f"pid {info['pid']} on {info.get('host', '?')}, since "
                f"{info.get('since', '?')}: {info.get('command') or '?'}"
            )
        except (OSError, ValueError, KeyError, TypeError):
            return "holder not recorded"

    def release(self) -> None:
        """Remove the lock file and drop the lock (idempotent)."""
        if self._fd is None:
            return
        self.path.unlink(missing_ok=True)  # while held: nobody else owns this name
        os.close(self._fd)
        self._fd = None
