"""Evaluations in their own process, while training goes on (``eval.background``).

From pixels an evaluation renders as many frames as 1000 training steps do (20 episodes of 50 steps, three
views each): run in the trainer's process it stops training for that long, a third of a run's wall time.
Here a child process holds the evaluation envs and a copy of the policy: :meth:`EvalProcess.submit` sends
it the policy's weights of that moment and returns at once; the child renders and acts, niced below the
trainer and the env process, in the CPU time they leave idle (the env process's core while the trainer
updates), and :meth:`EvalProcess.poll` hands the result back later. The episodes, their seeds and the
weights are those a synchronous evaluation at the same step would use, and all its envs act in one batch as
there, so the eval log is the same either way.
"""

from __future__ import annotations

import os
import traceback
from collections.abc import Callable
from typing import Any

from lerobot_o2o.rl.child_process import ChildProcess

EVAL_NICENESS = 10  # the eval process's nice increment (Linux: ~1/10 of the trainer's CPU weight)


def _serve(conn, make_env: Callable[[], Any], num_envs: int, policy_config, dataset_stats) -> None:
    """The eval process: ``num_envs`` envs and a policy built from ``policy_config``, on its device; answers
    ``(tag, weights as torch.save bytes, episodes, seed, video)`` with ``(ok, tag, EvalResult or traceback,
    frames)`` until ``None``."""
    import io

    import torch

    from lerobot_o2o.policies import make_pre_post_processors, policy_class
    from lerobot_o2o.rl.evaluate import evaluate
    from lerobot_o2o.rl.observations import Featurizer

    torch.set_num_threads(1)  # beside the trainer and the env process on the same cores
    # below them in the scheduler: the updates and the training env are the run's critical path, and an
    # evaluation has the next 1000 env steps' time to finish in the CPU time they leave idle (at nice 0
    # the three processes shared the cores evenly: 32.9 env steps/s end to end against 40.2 niced)
    os.nice(EVAL_NICENESS)
    envs = [make_env() for _ in range(num_envs)]
    policy = policy_class(policy_config)(policy_config, dataset_stats=dataset_stats).to(policy_config.device)
    preprocessor, _ = make_pre_post_processors(policy_config, dataset_stats)
    featurizer = Featurizer(policy, preprocessor, num_crops=1, seed=0)  # (acting only: no crops drawn)

    def act(obs):
        return featurizer.act(featurizer.lerobot_batch(obs))

    while True:
        request = conn.recv()
        if request is None:
            for env in envs:
                env.close()
            conn.close()
            return
        tag, weights, episodes, seed, video = request
        try:
            weights = torch.load(io.BytesIO(weights), map_location=policy_config.device, weights_only=True)
            policy.load_state_dict(weights)
            frames: list | None = [] if video else None
            conn.send((True, tag, evaluate(envs, act, episodes, seed, frames), frames))
        except Exception:
            conn.send((False, tag, traceback.format_exc(), None))


class EvalProcess:
    """A child process (forked from a fork server that never renders: MuJoCo's EGL context does not survive
    a fork) with ``num_envs`` envs from ``make_env`` (must pickle) and a policy of ``policy_config``'s
    type; one evaluation runs at a time. ``policy_config`` must already carry everything that builds the
    networks without files (a pixel policy's ``encoder_config``: the weights come with each request)."""

    def __init__(self, make_env: Callable[[], Any], num_envs: int, policy_config, dataset_stats):
        self._child = ChildProcess(
            _serve,
            (make_env, num_envs, policy_config, dataset_stats),
            "o2o-eval",
            "the evaluation process",
            "--eval.background=false",
        )
        self.pending: Any = None  # the tag of the evaluation in flight, or None

    def submit(self, tag: Any, weights: dict, episodes: int, seed: int, video: bool = False) -> None:
        """Start evaluating ``weights`` (a state dict), copied now: later updates do not reach it (tensors
        sent as they are would move to shared memory and stay live). One runs at a time: call :meth:`wait`
        first if one is in flight."""
        import io

        import torch

        if self.pending is not None:
            raise RuntimeError("an evaluation is already in flight: wait() for it first")
        buffer = io.BytesIO()
        torch.save(weights, buffer)
        self._child.send((tag, buffer.getvalue(), episodes, seed, video), f"before evaluating {tag!r}")
        self.pending = tag

    def poll(self) -> tuple[Any, Any, list | None] | None:
        """The finished evaluation ``(tag, EvalResult, frames)``, or None while none has finished."""
        if self.pending is None or not self._child.poll():
            return None
        return self._receive()

    def wait(self) -> tuple[Any, Any, list | None] | None:
        """Block until the evaluation in flight finishes (None if there is none)."""
        return None if self.pending is None else self._receive()

    def _receive(self) -> tuple[Any, Any, list | None]:
        ok, tag, value, frames = self._child.recv(f"while evaluating {self.pending!r}")
        self.pending = None
        if not ok:
            raise RuntimeError(f"the evaluation process failed at {tag!r}:\n{value}")
        return tag, value, frames

    def close(self) -> None:
        self._child.close(None)
