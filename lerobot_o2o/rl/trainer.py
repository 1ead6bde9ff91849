"""Offline → online training in one process (``lerobot-o2o-train``): the method's loop, top to bottom.

1. The replay buffer holds the demos (a LeRobot dataset).
2. ``offline_steps`` updates on them: TD3+BC, f = 1, no env interaction.
3. Online: one env step of the behaviour policy and ``updates_per_step`` updates per step, on one clock,
   ``offline_steps + env steps``: f falls 1 → 0 and g rises 0 → 1 over ``transition_steps`` env steps (the
   hand-over), then plain TD3.

Evaluations run after the offline phase and every ``eval.every`` env steps. Around the loop, each in a
module of its own: the config (``rl/config.py``), what a run is built from (``rl/build.py``), the demos
(``rl/demos.py``), evaluations and their log (``rl/evaluations.py``), checkpoints, resume, extend, branch
and the final LeRobot policy (``rl/lifecycle.py``), the CPU-thread choice (``utils/threads.py``).
"""

from __future__ import annotations

import math
import random
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from lerobot_o2o.errors import ConfigError, InputNotFoundError, OutputExistsError
from lerobot_o2o.rl import build, checkpoint, lifecycle
from lerobot_o2o.rl.buffer import ReplayBuffer
from lerobot_o2o.rl.collector import EnvProcess
from lerobot_o2o.rl.config import DatasetConfig, EvalConfig, TrainConfig, resolved_config, torch_threads
from lerobot_o2o.rl.demos import demo_starts, load_demos
from lerobot_o2o.rl.eval_process import EvalProcess
from lerobot_o2o.rl.evaluations import Evaluations
from lerobot_o2o.rl.rendered_hindsight import EpisodeTrace
from lerobot_o2o.rl.train_stats import TrainStats
from lerobot_o2o.utils.io import write_json
from lerobot_o2o.utils.run_lock import run_lock

__all__ = ["DatasetConfig", "EvalConfig", "TrainConfig", "Trainer", "train"]
LOGGED = ("critic_loss", "q_mean", "bc_mse")  # training metrics on the offline progress bar


def train(cfg: TrainConfig) -> Path:
    """Run (or resume) the run in ``cfg.output_dir``, its one writer while it runs (``utils/run_lock.py``)."""
    with run_lock(cfg.output_dir):
        return _train(cfg)


def _train(cfg: TrainConfig) -> Path:
    out = Path(cfg.output_dir)
    cfg.resume = cfg.resume or cfg.extend
    if out.exists() and any(out.iterdir()) and not cfg.resume:
        raise OutputExistsError(
            f"output_dir {out} already exists: pass --resume=true to continue it, or a new --output_dir"
        )
    if cfg.resume and not checkpoint.exists(out / "checkpoint"):
        raise InputNotFoundError(
            f"nothing to resume in {out} (no checkpoint/): drop --resume to start a new run"
        )
    source = None if cfg.resume or not cfg.branch_from else checkpoint.checkpoint_dir(Path(cfg.branch_from))
    if source is not None and cfg.init_from:
        raise ConfigError(
            "pass --branch_from or --init_from, not both: a branch takes the source run's policy"
        )
    trainer = Trainer(cfg)
    branch = None
    if cfg.resume:
        lifecycle.load_checkpoint(trainer)
    elif source is not None:
        changes = lifecycle.load_checkpoint(trainer, source)
        branch = {"from": str(source), "env_step": trainer.env_steps, "update": trainer.t, "changed": changes}
    else:
        trainer.load_demos()
    out.mkdir(parents=True, exist_ok=True)  # only now that every check passed: nothing half-made is left
    if branch is not None:
        write_json(out / "branch.json", branch)
    # after the checks above: a refused resume or branch leaves the run's config as it was
    write_json(out / "train_config.json", resolved_config(cfg))
    lifecycle.record_provenance(out / "provenance.json", trainer.env_steps)
    try:
        start, started_at = time.perf_counter(), trainer.env_steps  # > 0 when resumed or extended
        trainer.run_offline()
        if trainer.env_steps == 0 and not any(r["env_step"] == 0 for r in trainer.evals.rows):
            trainer.evaluate()  # the end of the offline phase: must keep what the demos teach
            lifecycle.save_checkpoint(trainer)
        # (a branch at step 0: no copy)
        at_offline_end = trainer.env_steps == 0 and (out / "checkpoint").exists()
        if cfg.keep_offline_checkpoint and at_offline_end and not (out / "offline_checkpoint").exists():
            lifecycle.keep_offline_checkpoint(trainer)  # here: a kill between the writes resumes to this
        trainer.run_online()
        lifecycle.save_checkpoint(trainer)
        final = lifecycle.save_final(trainer)
        curve = lifecycle.plot_curve(trainer)
        summary = lifecycle.write_summary(trainer, time.perf_counter() - start, started_at)
    finally:  # (a failed or interrupted run leaves no env or evaluation process behind)
        trainer.close()
    print(lifecycle.report(summary, cfg.online_steps, out, curve, final))
    return out


class Trainer:
    def __init__(self, cfg: TrainConfig):
        from lerobot_o2o.data.load import check_dataset_task, open_dataset
        from lerobot_o2o.policies import make_pre_post_processors
        from lerobot_o2o.rl.observations import Featurizer

        self.cfg, self.out = cfg, Path(cfg.output_dir)
        random.seed(cfg.seed)
        np.random.seed(cfg.seed)
        torch.manual_seed(cfg.seed)
        torch.set_num_threads(torch_threads(cfg))
        self.rng = np.random.default_rng(cfg.seed)

        self.dataset = open_dataset(cfg.dataset.repo_id, cfg.dataset.root, cfg.dataset.revision)
        check_dataset_task(self.dataset, cfg.task)  # (data/load.py: one-line errors before any work)
        build.select_inputs(cfg, self.dataset)
        self.demo_starts = demo_starts(cfg, self.dataset)
        self.policy = build.make_policy(cfg, self.dataset)
        stats = self.dataset.meta.stats
        self.preprocessor, self.postprocessor = make_pre_post_processors(cfg.policy, stats)
        self.featurizer = Featurizer(self.policy, self.preprocessor, cfg.num_crops, cfg.seed)
        self.optim_params = self.policy.get_optim_params()
        self.optimizer = self.policy.make_optimizer()
        capacity = self.dataset.num_frames + cfg.online_steps * (1 + cfg.rendered_hindsight) + 1
        f = self.featurizer
        self.buffer = ReplayBuffer(capacity, f.num_crops, f.feature_dim, f.state_dim, 4, *f.frame_spec())

        factory = build.env_factory(cfg, self.dataset)
        self.collector = build.make_collector(cfg, factory)
        # one env per evaluation episode: they run side by side, the policy acting on all at once; in the
        # eval process (eval.background), or here and, with an env process, half of them there (idle during
        # evaluations, it renders those episodes)
        background = build.background_eval(cfg)
        process = EvalProcess(factory, cfg.eval.episodes, self.policy.config, stats) if background else None
        remote = (
            self.collector.eval_envs() if isinstance(self.collector, EnvProcess) and not background else []
        )
        local = [factory() for _ in range(0 if background else cfg.eval.episodes - len(remote))]
        self.evals = Evaluations(cfg.eval, self.out, self.featurizer, process, local, remote)
        self.hindsight = build.make_hindsight(self.policy, cfg.task, local)
        self.env_steps = 0  # online env steps so far
        self.train_stats = TrainStats()  # since the last eval row
        self.current_frame: int | None = None  # the buffer frame of the online env's current observation
        self.resumed_episode: dict[str, Any] | None = None  # from a checkpoint, for run_online
        self.episode_from_demo = False  # whether the online episode in progress started from a demo state
        self.trace = EpisodeTrace(cfg.rendered_hindsight)  # (off: a no-op)

    def load_demos(self) -> None:
        fit = self.cfg.init_from is None  # (a pretrained policy keeps the statistics it was trained with)
        load_demos(self.dataset, self.policy, self.preprocessor, self.featurizer, self.buffer, fit)

    @property
    def t(self) -> int:
        """Gradient updates so far."""
        return int(self.policy.num_updates)

    def clock(self, env_step: int | None = None) -> int:
        """The schedule's one clock at ``env_step`` (default: now): the updates so far in the offline phase,
        then ``offline_steps`` + env steps, whatever the updates per env step."""
        env_step = self.env_steps if env_step is None else env_step
        return self.policy.config.offline_steps + env_step if env_step else self.t

    # -- the offline phase ---------------------------------------------------------------------------
    def run_offline(self) -> None:
        from lerobot_o2o.utils.progress import progress

        pcfg = self.policy.config
        desc = f"offline ({getattr(pcfg, 'offline_objective', pcfg.type)})"
        with progress(total=pcfg.offline_steps, initial=self.t, desc=desc, unit="upd") as bar:
            while self.t < pcfg.offline_steps:
                info = self.update(self.clock() + 1)
                bar.update(1)
                if self.t % self.cfg.log_every == 0:  # (BC-only offline updates have no critic terms)
                    bar.set_postfix({k: f"{v:.3f}" for k, v in info.items() if k in LOGGED})
                if self.t % self.cfg.checkpoint_every == 0 and self.t < pcfg.offline_steps:
                    lifecycle.save_checkpoint(self)  # the last one follows the end-of-offline evaluation

    # -- the hand-over and the online phase: one loop, the schedule moves f and g --------------------------
    def run_online(self) -> None:
        from lerobot_o2o.utils.progress import progress

        cfg, evals = self.cfg, self.evals
        first_step = self.env_steps  # > 0 after a resume: throughput counts this process's steps only
        if self.resumed_episode is not None:  # a checkpoint taken mid-episode: go on exactly from there
            obs = self.collector.call("restore", self.resumed_episode["env"])
            self.collector.elapsed_steps = self.resumed_episode["elapsed_steps"]
            current, batch = self.resumed_episode["frame"], self.featurizer.lerobot_batch(obs)
            self.episode_from_demo = self.resumed_episode.get("from_demo", False)
            self.resumed_episode = None
        else:
            current, batch = self._insert_frame(self._start_episode())
        self.current_frame = current
        start, updates_time, eval_seconds_before = time.perf_counter(), 0.0, evals.seconds
        env_seconds_before = self.collector.env_seconds
        if self.eval_due() and not any(r["env_step"] == self.env_steps for r in evals.rows):
            # resumed from the checkpoint taken just before a background evaluation: run it (same weights)
            self.evaluate(wait=evals.process is None)
        with progress(total=cfg.online_steps, initial=self.env_steps, desc="online", unit="step") as bar:
            while self.env_steps < cfg.online_steps:
                t = self.clock(self.env_steps + 1)
                action = self.featurizer.explore(batch, t, self.rng)[0]
                self.train_stats.add_behaviour(self.policy.explore_info)
                # the env steps (in its process: renders) while the updates run; they see the transitions
                # up to the previous step's, whichever collector runs
                self.collector.step_async(action)
                tic = time.perf_counter()
                for _ in range(cfg.updates_per_step):
                    self.update(t)
                updates_time += time.perf_counter() - tic
                obs, reward, terminated, truncated, step_info = self.collector.step_wait()
                nxt, batch = self._insert_frame(obs)
                self.buffer.add_transition(current, action, reward, nxt, terminated)
                current = nxt
                self.trace.step(self.collector, action, terminated)
                if terminated or truncated:
                    self.train_stats.add_episode(step_info["is_success"], self.episode_from_demo)
                    self.trace.store(self.collector, self._insert_frame, self.buffer)
                    current, batch = self._insert_frame(self._start_episode())
                self.current_frame = current
                self.env_steps += 1
                bar.update(1)
                if evals.process is None:
                    row = self.evaluate() if self.eval_due() else None
                else:  # a finished background evaluation joins the log
                    row = evals.collect(block=False)
                if self.env_steps % cfg.checkpoint_every == 0:
                    lifecycle.save_checkpoint(self)
                if evals.process is not None and self.eval_due():
                    self.evaluate(wait=False)  # after the checkpoint: a resume from it re-runs this one
                if row is not None:
                    elapsed = time.perf_counter() - start
                    bar.set_postfix(success=f"{row['success']:.0%}", sps=f"{bar.n / max(elapsed, 1e-9):.0f}")
        evals.collect(block=True)  # the last background evaluation counts in the run's time
        steps, seconds = cfg.online_steps - first_step, time.perf_counter() - start
        if steps > 0:  # (a resumed run that had no online steps left has no rates)
            env_seconds = self.collector.env_seconds - env_seconds_before
            eval_seconds = evals.seconds - eval_seconds_before
            self.throughput = lifecycle.rates(self, steps, seconds, eval_seconds, updates_time, env_seconds)

    def update(self, t: int) -> dict[str, float]:
        """One gradient update at schedule time ``t``: the policy's loss (``rl_loss``) on a sampled batch."""
        pcfg, cfg = self.policy.config, self.cfg
        self.buffer.cache_frames(self.policy.frame_cache_encoder())  # frames stored since the last update
        b = self.buffer.sample(
            cfg.batch_size,
            self.rng,
            pcfg.device,
            cfg.demo_ratio,
            pcfg.n_step,
            pcfg.discount,
            self.hindsight,
            keep_recorded_goals=self.policy.needs_recorded_goals(t),
        )
        warmup_end = pcfg.offline_steps + cfg.critic_warmup_steps
        loss, info = self.policy.rl_loss(b, t, update_actor=not (pcfg.offline_steps < t <= warmup_end))
        if not math.isfinite(loss.item()):
            raise FloatingPointError(
                f"non-finite loss at update {t} ({info}): stopping; the last good checkpoint is in "
                f"{self.out / 'checkpoint'}"
            )
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.optim_params, self.policy.config.grad_clip_norm)
        self.optimizer.step()
        self.policy.update()
        self.train_stats.add_update(info)
        return info

    def _start_episode(self) -> dict[str, Any]:
        """Reset the online env (seeded by the env step) and return its observation; with
        ``demo_reset_ratio`` that share of episodes then goes to a state along a demo."""
        obs, _ = self.collector.reset(seed=self.cfg.seed + 10_000_000 + self.env_steps)
        # (no draw without demo starts: a run at 0 takes the random numbers it always took)
        self.episode_from_demo = bool(self.demo_starts) and self.rng.random() < self.cfg.demo_reset_ratio
        if self.episode_from_demo:
            obs = self.collector.call("restore", self.demo_starts[self.rng.integers(len(self.demo_starts))])
        self.trace.start(self.collector)
        return obs

    def _insert_frame(self, obs) -> tuple[int, dict[str, torch.Tensor]]:
        """Store an env observation as a frame; returns its id and its LeRobot batch (the policy acts on it)."""
        batch = self.featurizer.lerobot_batch(obs)
        (frame_id,) = self.buffer.add_frames(*self.featurizer.frames(batch))
        return frame_id, batch

    # -- evaluations -----------------------------------------------------------------------------------
    def eval_due(self) -> bool:
        """Whether the current env step has an evaluation (every ``eval.every`` and at the budget's end)."""
        every, budget = self.cfg.eval.every, self.cfg.online_steps
        return self.env_steps > 0 and (self.env_steps % every == 0 or self.env_steps == budget)

    def evaluate(self, wait: bool = True) -> dict[str, Any] | None:
        """Evaluate the policy as it is now (``Evaluations.run``): its row, or None while it runs apart."""
        head = {"env_step": self.env_steps, "update": self.t, **self.policy.schedule_values(self.clock())}
        return self.evals.run(head, self.train_stats.row(), self.policy.state_dict, wait)

    def close(self) -> None:
        self.collector.close()
        self.evals.close()
