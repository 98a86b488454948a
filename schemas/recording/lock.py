"""One writer per session: an advisory lock file naming the process that writes.

``DIR/.writer.lock`` is locked with ``flock`` for as long as a ``record`` or ``run``
writes into ``DIR`` and holds the writer's pid, host and start time.  The kernel drops
the lock when its process dies (even by ``kill -9``), so the lock of a dead writer is
stale by construction and the next writer takes it over; a second live writer is
refused with a line naming the holder.  (On network file systems without ``flock``
the lock is as good as the file system's.)
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import time
from contextlib import contextmanager
from pathlib import Path

from grasplog.schemas.ground.errors import SessionError

LOCK_FILE = ".writer.lock"


def _holder(fd: int) -> dict:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        return json.loads(os.read(fd, 4096) or b"{}")
    except (OSError, ValueError):
        return {}


@contextmanager
def writer_lock(directory: Path, command: str):
    """Hold the writer lock of ``directory`` (created if missing) for the ``with`` body.

    Yields the previous holder's record (pid, host, ...) when a stale lock was taken
    over, else ``None``.

    Raises
    ------
    SessionError
        Another live process writes into ``directory``; or it is a file.
    """
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise SessionError(f"{directory} exists and is not a directory")
    created = not directory.exists()
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / LOCK_FILE
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            h = _holder(fd)
            raise SessionError(
                f"{directory} is being written by pid {h.get('pid', '?')} on "
                f"{h.get('host', '?')} ('grasplog {h.get('command', '?')}', since "
                f"{h.get('started', '?')}); wait for it to finish, or stop that process"
            ) from None
        stale = _holder(fd) or None
        me = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "command": command,
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(me).encode(), 0)
        ok = False
        try:
            yield stale
            ok = True
        finally:
            os.ftruncate(fd, 0)  # free; the file stays, so no second inode can be locked
            if created and not ok and {p.name for p in directory.iterdir()} <= {LOCK_FILE}:
                path.unlink(missing_ok=True)  # a refused start leaves no directory behind
                directory.rmdir()
    finally:
        os.close(fd)
