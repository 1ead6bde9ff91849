"""One writer per run directory: a lock file beside it (``<dir>.lock``) that names its holder.

Two processes writing one run (a second ``--resume=true`` while the first still trains) would each
resume, train and overwrite the other's checkpoint, eval log and policy. The lock is an ``flock`` held on
the file for as long as the writer runs, so the kernel releases it when that process ends, however it
ends: a killed run leaves at most a stale file, which the next writer takes over. It sits beside the
directory, not in it, so a run refused before any work leaves no folder behind. Re-entrant within a
process (``run_cell`` holds its cell's lock and the trainer it calls takes the same one).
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

from lerobot_o2o.errors import O2OError

_held: dict[str, int] = {}  # lock files this process holds -> how many nested run_lock calls


class RunLockedError(O2OError, RuntimeError):
    """Another process is writing the run directory."""


def lock_path(directory: str | Path) -> Path:
    directory = Path(directory).absolute()
    return directory.with_name(directory.name + ".lock")


@contextmanager
def run_lock(directory: str | Path) -> Iterator[Path]:
    """Hold ``directory``'s lock for the block, or raise :class:`RunLockedError` naming its holder."""
    lock = lock_path(directory)
    key = str(lock)
    if key in _held:
        _held[key] += 1
        try:
            yield lock
        finally:
            _held[key] -= 1
        return
    fd = _acquire(lock, Path(directory))
    _held[key] = 1
    try:
        os.ftruncate(fd, 0)
        holder = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "since": time.strftime("%Y-%m-%d %H:%M:%S"),
        }
        os.write(fd, json.dumps({**holder, "command": " ".join(sys.argv)}).encode())
        yield lock
    finally:
        del _held[key]
        lock.unlink(missing_ok=True)  # (still holding it: a process waiting on this file retries)
        os.close(fd)


def _acquire(lock: Path, directory: Path) -> int:
    lock.parent.mkdir(parents=True, exist_ok=True)
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 4096).decode(errors="replace")
            os.close(fd)
            raise RunLockedError(
                f"{directory} is being written by another process ({_describe(holder)}; lock {lock}): "
                "wait for it to end or stop it, or write to another --output_dir"
            ) from None
        try:  # the holder may have released and unlinked the file between our open and our lock
            if os.fstat(fd).st_ino == os.stat(lock).st_ino:
                return fd
        except FileNotFoundError:
            pass
        os.close(fd)


def _describe(holder: str) -> str:
    try:
        info = json.loads(holder)
        return f"pid {info['pid']} on {info['host']} since {info['since']}: {info['command']}"
    except (ValueError, KeyError, TypeError):
        return "its holder has not written its name yet"
