"""Exclusive writer locks for dataset stores and run folders.

A store or run folder has one writer at a time (the store's commit protocol and a run's metrics
log assume it). `writer_lock(path)` takes an exclusive `flock` on the file `<path>.lock` beside it
and holds it until the block ends. The kernel releases a flock when its process dies, so a lock
left by a killed writer is never stale: the next writer simply gets it. The lock file records
who holds it (pid, host, command, start time) so that a refused second writer can say whom it
waited for. The holder removes the file when it is done (a killed one leaves it, harmlessly).
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from affcli.errors import InputError


def lock_path(path: Path) -> Path:
    path = Path(path)
    return path.with_name(path.name + ".lock")


@contextmanager
def writer_lock(path: Path, what: str = "it") -> Iterator[None]:
    """Hold the exclusive writer lock of `path` (a store or run folder, existing or not).
    InputError naming the holder when another live process holds it."""
    lock = lock_path(path)
    created = _make_parents(lock.parent)
    try:
        fd = _acquire(lock, path, what)
    except BaseException:
        _remove_empty(created)
        raise
    try:
        info = {"pid": os.getpid(), "host": socket.gethostname(), "since": time.strftime("%Y-%m-%dT%H:%M:%S"),
                "command": " ".join(["affcli", *sys.argv[1:]])[:500]}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(info).encode(), 0)
        yield
    finally:
        # Unlink while still holding the lock (no litter beside the output); _acquire re-checks the
        # inode, so a process that opened the old file meanwhile retries on a fresh one.
        try:
            os.unlink(lock)
        except OSError:
            pass
        os.close(fd)  # closing the descriptor releases the flock
        if not Path(path).exists():  # the command failed before writing: leave no folders behind
            _remove_empty(created)


def _make_parents(folder: Path) -> list[Path]:
    """Create folder and its missing parents; returns the ones created, deepest first."""
    missing = []
    while not folder.exists() and folder != folder.parent:
        missing.append(folder)
        folder = folder.parent
    for f in reversed(missing):
        try:
            f.mkdir()
        except OSError as err:
            _remove_empty(missing[missing.index(f) + 1:])
            raise InputError(f"cannot create {f}: {err.strerror}") from None
    return missing


def _remove_empty(folders: list[Path]) -> None:
    for f in folders:  # deepest first
        try:
            f.rmdir()
        except OSError:
            return


def _acquire(lock: Path, path: Path, what: str) -> int:
    while True:
        try:
            if not lock.parent.is_dir():
                raise InputError(f"cannot write {path}: {lock.parent} is not a folder")
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as err:
            raise InputError(f"cannot write {path}: {err.strerror} ({lock})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            raise InputError(f"{path} is being written by another process ({holder}); "
                             f"wait for it to finish or stop it, then re-run to resume {what}") from None
        try:
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)  # the holder unlinked it as we opened it: lock the file that is there now


def _holder(fd: int) -> str:
    try:
        info = json.loads(os.pread(fd, 4096, 0).decode() or "{}")
        return f"pid {info['pid']} on {info['host']}, `{info['command']}`, since {info['since']}"
    except (ValueError, KeyError, TypeError, UnicodeDecodeError):
        return "holder unknown"
