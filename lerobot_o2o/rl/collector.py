"""The online env behind a split step: ``step_async(action)`` starts a step, ``step_wait()`` returns it.

The trainer runs its gradient updates between the two, so with :class:`EnvProcess` the simulator steps and
renders on one core while the updates run on the other: from pixels a step's render+physics (~10 ms for
three 100 px views) and an update cost about as much, and serially they add up. :class:`LocalEnv` keeps the
env in the trainer's process (from true state a step is ~1 ms: a process hop buys nothing). Both feed the
trainer the same transitions in the same order, so a run's numbers do not depend on which one it uses.

Both count ``env_seconds``: the time the env itself spent in ``step`` and ``reset``, measured where it runs.
``steps / env_seconds`` is the collection ceiling of the run: what render+physics alone would allow.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable
from typing import Any

from lerobot_o2o.rl.child_process import ChildProcess


class LocalEnv:
    """The env in this process; ``step_async`` steps at once and ``step_wait`` hands the result back."""

    remote = False

    def __init__(self, env):
        self.env = env
        self.env_seconds = 0.0
        self._pending: tuple | None = None

    def _timed(self, fn, *args, **kwargs):
        tic = time.perf_counter()
        out = fn(*args, **kwargs)
        self.env_seconds += time.perf_counter() - tic
        return out

    def reset(self, seed: int):
        return self._timed(self.env.reset, seed=seed)

    def step_async(self, action) -> None:
        self._pending = self._timed(self.env.step, action)

    def step_wait(self):
        out, self._pending = self._pending, None
        return out

    def call(self, method: str, *args) -> Any:
        """A method of the unwrapped env (``snapshot``, ``restore``)."""
        return getattr(self.env.unwrapped, method)(*args)

    @property
    def elapsed_steps(self) -> int:
        return self.env._elapsed_steps  # (the TimeLimit wrapper's count: part of a mid-episode checkpoint)

    @elapsed_steps.setter
    def elapsed_steps(self, value: int) -> None:
        self.env._elapsed_steps = value

    def render(self):
        return self.env.render()

    def close(self) -> None:
        self.env.close()


def _serve(conn, make_env: Callable[[], Any], num_eval_envs: int) -> None:
    """The env process: build the training env (index 0) and ``num_eval_envs`` evaluation envs (1, 2, ...;
    they report their episode's stages, ``envs/stages.py``), then answer ``(command, index, args)`` until
    ``close``, in order. Every reply is ``(ok, value, seconds the env took)``; a failure sends its traceback
    instead of dying silently."""
    from lerobot_o2o.envs.stages import StageInfo

    envs = [make_env(), *(StageInfo(make_env()) for _ in range(num_eval_envs))]
    while True:
        command, index, args = conn.recv()
        if command == "close":
            for env in envs:
                env.close()
            conn.close()
            return
        env = envs[index]
        tic = time.perf_counter()
        try:
            if command == "reset":
                value = env.reset(seed=args[0])
            elif command == "step":
                value = env.step(args[0])
            elif command == "elapsed_steps":
                value = env._elapsed_steps
            elif command == "set_elapsed_steps":
                value, env._elapsed_steps = None, args[0]
            else:
                value = getattr(env.unwrapped, command)(*args)
        except Exception:
            conn.send((False, traceback.format_exc(), 0.0))
            continue
        conn.send((True, value, time.perf_counter() - tic))


class EnvProcess:
    """The training env in a child process (forked from a fork server that never renders: MuJoCo's EGL
    context does not survive a fork), with ``num_eval_envs`` evaluation envs beside it
    (:meth:`eval_envs`): idle while the trainer evaluates, the process renders those episodes while the
    trainer's own envs render the rest. ``make_env`` must pickle (e.g. a ``functools.partial`` of a
    module-level function)."""

    def __init__(self, make_env: Callable[[], Any], num_eval_envs: int = 0):
        self._child = ChildProcess(
            _serve, (make_env, num_eval_envs), "o2o-env", "the env process", "--env_process=false"
        )
        self.num_eval_envs = num_eval_envs
        self.env_seconds = 0.0  # the training env's (index 0)
        self._pending = False

    def _send(self, command: str, index: int, args: tuple) -> None:
        self._child.send((command, index, args), f"before {command!r}")

    def _reply(self, command: str, index: int = 0) -> Any:
        ok, value, seconds = self._child.recv(f"before {command!r}")
        if not ok:
            raise RuntimeError(f"the env process failed in {command!r}:\n{value}")
        if index == 0 and command in ("reset", "step"):
            self.env_seconds += seconds
        return value

    def _request(self, command: str, *args, index: int = 0) -> Any:
        self._send(command, index, args)
        return self._reply(command, index)

    def reset(self, seed: int):
        return self._request("reset", seed)

    def step_async(self, action) -> None:
        if self._pending:
            raise RuntimeError("step_async called twice without step_wait")
        self._send("step", 0, (action,))
        self._pending = True

    def step_wait(self):
        self._pending = False
        return self._reply("step")

    def call(self, method: str, *args) -> Any:
        return self._request(method, *args)

    @property
    def elapsed_steps(self) -> int:
        return self._request("elapsed_steps")

    @elapsed_steps.setter
    def elapsed_steps(self, value: int) -> None:
        self._request("set_elapsed_steps", value)

    def eval_envs(self) -> list[RemoteEvalEnv]:
        return [RemoteEvalEnv(self, i) for i in range(1, self.num_eval_envs + 1)]

    def close(self) -> None:
        self._child.close(("close", 0, ()), before=self.step_wait if self._pending else None)


class RemoteEvalEnv:
    """An evaluation env of an :class:`EnvProcess` (its ``info`` carries ``stages``), for ``evaluate``:
    replies come back in the order of the requests, so a wave's steps are all sent, then all collected."""

    remote = True

    def __init__(self, process: EnvProcess, index: int):
        self.process, self.index = process, index

    def reset(self, seed: int):
        return self.process._request("reset", seed, index=self.index)

    def step_async(self, action) -> None:
        self.process._send("step", self.index, (action,))

    def step_wait(self):
        return self.process._reply("step", self.index)

    def close(self) -> None:  # (the process closes its envs)
        pass
