"""A spawned child process and its pipe, shared by the env process (``rl/collector.py``) and the eval
process (``rl/eval_process.py``): ``spawn``, because MuJoCo's EGL context does not survive a fork; a child
that dies turns into one error that says what to do, not a bare ``EOFError``."""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable
from typing import Any


class ChildProcess:
    """``target(conn, *args)`` in a spawned daemon process; ``what`` names it in errors (``"the env
    process"``) and ``opt_out`` is the flag that keeps its work in the trainer's process."""

    def __init__(self, target: Callable[..., None], args: tuple, name: str, what: str, opt_out: str):
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._process = ctx.Process(target=target, args=(child, *args), daemon=True, name=name)
        self._process.start()
        child.close()
        self._what, self._opt_out = what, opt_out

    def send(self, message: Any, doing: str) -> None:
        try:
            self._conn.send(message)
        except ConnectionError:  # (broken pipe, or reset by a child that died meanwhile)
            raise self.exited(doing) from None

    def recv(self, doing: str) -> Any:
        try:
            return self._conn.recv()
        except (EOFError, ConnectionError):  # (a reset, when the child died after our last send)
            raise self.exited(doing) from None

    def poll(self) -> bool:
        return self._conn.poll()

    def exited(self, doing: str) -> RuntimeError:
        """The error for a child that is gone, ``doing`` said where (``"before 'step'"``)."""
        # a dying interpreter still unwinds after its pipe closes: on a loaded machine that takes seconds
        self._process.join(timeout=30)
        return RuntimeError(
            f"{self._what} exited {doing} (exit code {self._process.exitcode}; its traceback is above). A "
            "spawned process re-imports the main script: run training from a file or a console script (not "
            f"stdin), or pass {self._opt_out}"
        )

    def close(self, stop: Any, before: Callable[[], Any] | None = None) -> None:
        """Ask the child to stop (after ``before``, e.g. collecting a reply still due), then end it."""
        if self._process.is_alive():
            try:
                if before is not None:
                    before()
                self._conn.send(stop)
                self._process.join(timeout=10)
            except (ConnectionError, EOFError, RuntimeError):
                pass
        if self._process.is_alive():
            self._process.terminate()
        self._conn.close()
