"""One writer per output: an exclusive lock file held while a command writes a dataset or a head.

`exclusive(lock_path, what)` takes an advisory `flock` on `lock_path` for the duration of a
`with` block, and writes the holder (pid, host, command) into it. A second writer, in this process
or another, is refused at once with a message naming the holder. The operating system drops the
lock when its holder dies (even by kill -9), so a lock file left behind by a dead process is taken
over by the next writer without any cleanup. The file is removed on release, and so are the
folders made for it that are still empty: a run refused or failed before writing leaves nothing.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from uniact_adapt.errors import UniactError


class LockHeld(UniactError):
    """Another live process is writing the same output."""


def _holder_text() -> str:
    return json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "command": " ".join(sys.argv)}) + "\n"


def _describe_holder(path: Path) -> str:
    try:
        holder = json.loads(path.read_text())
        return f"pid {holder['pid']} on {holder['host']} ({holder['command']})"
    except (OSError, ValueError, KeyError, TypeError):
        return "another process (its lock file names none yet)"


@contextmanager
def exclusive(lock_path: Path, what: str) -> Iterator[None]:
    """Hold the lock `lock_path` while `what` (e.g. "dataset /x/demos") is written, or raise LockHeld."""
    lock_path = Path(lock_path)
    made = [folder for folder in (lock_path.parent, *lock_path.parent.parents) if not folder.exists()]
    lock_path.parent.mkdir(parents=True, exist_ok=True)
    try:
        with _held(lock_path, what):
            yield
    finally:
        for folder in made:  # innermost first; stops at the first folder a run wrote into
            try:
                folder.rmdir()
            except OSError:
                break


@contextmanager
def _held(lock_path: Path, what: str) -> Iterator[None]:
    while True:
        try:
            fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        except FileNotFoundError:  # the last holder removed the folder it had made for its lock
            lock_path.parent.mkdir(parents=True, exist_ok=True)
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise LockHeld(
                f"{what} is being written by {_describe_holder(lock_path)}; wait for it to finish or stop it (lock file {lock_path})"
            ) from None
        # The previous holder removes the file before it lets go: a lock taken on a removed file
        # guards nothing, so take it again on the file now at that path.
        try:
            if os.stat(lock_path).st_ino == os.fstat(fd).st_ino:
                break
        except FileNotFoundError:
            pass
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.write(fd, _holder_text().encode())
        yield
    finally:
        lock_path.unlink(missing_ok=True)
        os.close(fd)
