"""A child process and its pipe, shared by the env process (``rl/collector.py``) and the eval process
(``rl/eval_process.py``); a child that dies turns into one error that says what to do, not a bare
``EOFError``.

Children start from ``forkserver``: MuJoCo's EGL context does not survive a fork, so a child may not be
forked from the trainer (which renders), but the fork server never renders. It imports the children's
modules once (torch, LeRobot, MuJoCo), and each child is forked from it, where ``spawn`` paid those
imports again in every child (``experiments/startup_costs.py`` times both). Like ``spawn``, each child still imports the main script."""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable
from typing import Any

# What every child imports: loaded once, in the fork server, before its first child.
PRELOAD = [
    "lerobot_o2o.rl.collector",
    "lerobot_o2o.rl.eval_process",
    "lerobot_o2o.policies.o2o_td3.modeling_o2o_td3",
    "lerobot_o2o.policies.ferm_sac.modeling_ferm_sac",
]


def context() -> mp.context.BaseContext:
    """The fork server's context, its preload set before it starts (the server starts with the first child
    and serves every later one of this process)."""
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(PRELOAD)
    return ctx


class ChildProcess:
    """``target(conn, *args)`` in a daemon child process; ``what`` names it in errors (``"the env
    process"``) and ``opt_out`` is the flag that keeps its work in the trainer's process."""

    def __init__(self, target: Callable[..., None], args: tuple, name: str, what: str, opt_out: str):
        ctx = context()
        self._conn, child = ctx.Pipe()
        self._process = ctx.Process(target=target, args=(child, *args), daemon=True, name=name)
        self._process.start()
        child.close()
        self._what, self._opt_out = what, opt_out

    def send(self, message: Any, doing: str) -> None:
        try:
            return self._conn.send(message)
        except ConnectionError:  # (broken pipe, or reset by a child that died meanwhile)
            pass
        # raised outside the handler: the pipe error's traceback holds the pickled message's buffer, which
        # CPython reports as a SystemError when the two are freed in the wrong order
        raise self.exited(doing)

    def recv(self, doing: str) -> Any:
        try:
            return self._conn.recv()
        except (EOFError, ConnectionError):  # (a reset, when the child died after our last send)
            pass
        raise self.exited(doing)

    def poll(self) -> bool:
        return self._conn.poll()

    def exited(self, doing: str) -> RuntimeError:
        """The error for a child that is gone, ``doing`` said where (``"before 'step'"``)."""
        # a dying interpreter still unwinds after its pipe closes: on a loaded machine that takes seconds
        self._process.join(timeout=30)
        return RuntimeError(
            f"{self._what} exited {doing} (exit code {self._process.exitcode}; its traceback is above). A "
            "child process re-imports the main script: run training from a file or a console script (not "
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
