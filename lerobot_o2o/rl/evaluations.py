"""A run's evaluations and their log: deterministic episodes from fixed reset seeds, here (this process's
envs, and with an env process half of them there) or in the eval process while training goes on; each one
a row of ``eval.jsonl`` / ``eval.csv`` (and with ``eval.video`` the first episode's global view)."""

from __future__ import annotations

import csv
import json
import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from lerobot_o2o.rl.config import EvalConfig
from lerobot_o2o.rl.evaluate import evaluate

log = logging.getLogger(__name__)


def write_eval_log(out: Path, rows: list[dict[str, Any]]) -> None:
    """``eval.jsonl`` and ``eval.csv`` in ``out``, all rows so far."""
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "eval.jsonl", "w") as f:
        f.writelines(json.dumps(r) + "\n" for r in rows)
    with open(out / "eval.csv", "w", newline="") as f:
        # the union of the rows' scalar keys (per-episode lists stay in eval.jsonl): some metrics are
        # policy- or phase-specific, and rows written before a resume by an older version may lack some
        scalar = [{k: v for k, v in r.items() if not isinstance(v, list | dict)} for r in rows]
        writer = csv.DictWriter(f, fieldnames=list(dict.fromkeys(k for r in scalar for k in r)))
        writer.writeheader()
        writer.writerows(scalar)


class Evaluations:
    """The evaluation envs (or process) of a run and the rows logged so far (``rows``); ``seconds``: the time
    the trainer spent evaluating or waiting for an evaluation."""

    def __init__(self, cfg: EvalConfig, out: Path, featurizer, process, envs: list, remote_envs: list):
        self.cfg, self.out, self.featurizer = cfg, out, featurizer
        self.process = process  # rl/eval_process.EvalProcess, or None: evaluations run here
        self.envs = envs  # this process's envs (the first records the video)
        self.remote_envs = remote_envs  # the env process's
        self.rows: list[dict[str, Any]] = []
        self.seconds = 0.0

    def run(self, head: dict, train: dict, weights: Callable[[], dict], wait: bool = True) -> dict | None:
        """Evaluate the policy as it is now and log the row (``head`` and ``train`` beside the results);
        returns it. With the eval process ``weights()`` go there and, unless ``wait``, training goes on: the
        row joins the log when it comes back (:meth:`collect`) and None is returned."""
        cfg = self.cfg
        if self.process is None:
            frames: list | None = [] if cfg.video else None

            def act(obs):
                return self.featurizer.act(self.featurizer.lerobot_batch(obs))

            tic = time.perf_counter()
            result = evaluate([*self.envs, *self.remote_envs], act, cfg.episodes, cfg.seed, frames)
            self.seconds += time.perf_counter() - tic
            return self._log(head, train, result, frames)
        self.collect(block=True)  # (one at a time: the previous one is long done by now)
        tic = time.perf_counter()
        self.process.submit((head, train), weights(), cfg.episodes, cfg.seed, cfg.video)
        self.seconds += time.perf_counter() - tic
        return self.collect(block=True) if wait else None

    def collect(self, block: bool) -> dict[str, Any] | None:
        """The background evaluation's row once it has finished (``block``: wait for it), else None."""
        if self.process is None:
            return None
        tic = time.perf_counter()
        done = self.process.wait() if block else self.process.poll()
        self.seconds += time.perf_counter() - tic
        if done is None:
            return None
        (head, train), result, frames = done
        return self._log(head, train, result, frames)

    def _log(self, head: dict, train: dict, result, frames: list | None) -> dict[str, Any]:
        row = {**head, **result.row(), **train}
        self.rows.append(row)
        write_eval_log(self.out, self.rows)
        if frames:
            _write_video(frames, self.out / "videos" / f"eval_{row['env_step']:07d}.mp4")
        # one readable line: the per-episode list (20+ entries) is in eval.jsonl
        log.info(
            "eval %s",
            {k: round(v, 4) if isinstance(v, float) else v for k, v in row.items() if k != "per_episode"},
        )
        return row

    def close(self) -> None:
        for env in (*self.envs, *filter(None, [self.process])):
            env.close()


def _write_video(frames: list[np.ndarray], path: Path) -> None:
    import imageio.v2 as imageio

    path.parent.mkdir(parents=True, exist_ok=True)
    imageio.mimsave(path, frames, fps=25)
