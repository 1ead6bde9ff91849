"""Offline → online training in one process (``lerobot-o2o-train``).

1. The replay buffer is initialised with the demos (a LeRobot dataset).
2. ``offline_steps`` updates on them: TD3+BC (bc_weight 1, no env interaction).
3. Online: one env step and ``updates_per_step`` updates per step. The schedule's ``t`` is
   ``offline_steps + env steps``, so bc_weight falls 1 → 0 and exploration_scale rises 0 → 1 over
   ``transition_steps`` env steps; then plain TD3.

Evaluation (deterministic, fixed seeds) runs after the offline phase and every ``eval.every`` env steps; each
row of ``eval.jsonl`` / ``eval.csv`` carries the schedule values at that step and what training did since the
last row (``train_*`` means of the update metrics, the behaviour policy's ``explore_success``;
``rl/train_stats.py``). ``checkpoint/`` holds everything needed to continue (policy, optimizer, buffer,
schedule step, RNG states), ``offline_checkpoint/`` the same at the end of the offline phase (for
``--branch_from``); ``--resume=true`` continues a killed run, ``--extend=true --online_steps=N`` a finished
one to a larger budget. The final policy is saved in LeRobot format under ``policy/``
(``from_pretrained``-loadable).
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import json
import logging
import math
import random
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from lerobot.configs import PreTrainedConfig

from lerobot_o2o.envs.cameras import DEFAULT_RIG, check_rig, check_views_hide_goal
from lerobot_o2o.envs.state import BLOCK_COLUMNS, GOAL_COLUMNS, GRIPPER_COLUMNS
from lerobot_o2o.errors import ConfigError, InputNotFoundError, OutputExistsError
from lerobot_o2o.policies.feature_policy import STATE_KEYS
from lerobot_o2o.policies.o2o_td3.configuration_o2o_td3 import O2OTD3Config
from lerobot_o2o.rl import checkpoint
from lerobot_o2o.rl.buffer import Hindsight, ReplayBuffer
from lerobot_o2o.rl.collector import EnvProcess, LocalEnv
from lerobot_o2o.rl.curves import plot_learning_curve
from lerobot_o2o.rl.eval_process import EvalProcess
from lerobot_o2o.rl.evaluate import evaluate, make_policy_env
from lerobot_o2o.rl.train_stats import TrainStats
from lerobot_o2o.utils.io import partial_path, replace_dir, write_json
from lerobot_o2o.utils.provenance import provenance
from lerobot_o2o.utils.run_lock import run_lock
from lerobot_o2o.utils.threads import idle_cores

log = logging.getLogger(__name__)
LOGGED = ("critic_loss", "q_mean", "bc_mse")  # training metrics on the offline progress bar


@dataclass
class DatasetConfig:
    repo_id: str = "lerobot_o2o/reach_expert"  # the demos (a LeRobot dataset with next.reward)
    root: str | None = "datasets/reach_expert"  # local folder (None: the Hub / LeRobot's cache)
    revision: str | None = None  # Hub revision when downloading


@dataclass
class EvalConfig:
    every: int = 1000  # env steps between evaluations (one also runs right after the offline phase)
    episodes: int = 20  # deterministic episodes per evaluation
    seed: int = 100_000  # reset seeds seed, seed+1, ... (clear of the datasets' 0-2000)
    video: bool = False  # save the first episode's global view of each evaluation as an MP4
    # Evaluate in a process of its own while training goes on (rl/eval_process.py): the same episodes,
    # weights and eval log, without stopping training for them. None = auto: on with the env process (from
    # pixels, where an evaluation renders as many frames as 1000 training steps), off from true state.
    background: bool | None = None


@dataclass
class TrainConfig:
    task: str = "reach"  # reach | push | pick_and_place
    dataset: DatasetConfig = field(default_factory=DatasetConfig)
    # --policy.type=o2o_td3 (the paper's method, default) or ferm_sac (the FERM baseline);
    # encoder_path=None -> state observations
    policy: PreTrainedConfig = field(default_factory=O2OTD3Config)
    online_steps: int = 10_000  # env steps after the offline phase (the budget)
    batch_size: int = 256  # transitions per update
    num_crops: int = 4  # random crops encoded per stored frame (pixel mode)
    # Deviation: fraction of every batch drawn from the demos once online data exists (RLPD-style
    # symmetric sampling). None = uniform over the buffer (the paper), where 490 demo transitions are
    # soon a small minority.
    demo_ratio: float | None = 0.5
    # Sim-only (a real robot cannot be put into a demo's state), off by default: the share of online
    # training episodes that start from a state along a demo, drawn uniformly over the demos' frames
    # (Nair et al. 2018's resets to demo states), so exploration also starts past the stages the policy
    # cannot reach yet. The demos are replayed from their recorded reset seeds (envs/demo_states.py).
    # Evaluations always start from the env's own resets. 0 = the paper.
    demo_reset_ratio: float = 0.0
    # Deviation (experimental, off by default): for this many online steps after the offline phase only the
    # critics learn (the actor and the targets stay), so the critic sees the policy's own states before the
    # actor follows its action-gradient. 0 = the paper.
    critic_warmup_steps: int = 0
    # Gradient updates per online env step (update-to-data ratio). 1 = the paper. The schedule's clock
    # online is N_off + env steps, so D_trans is a number of env steps whatever this is.
    updates_per_step: int = 1
    seed: int = 0  # seeds torch, numpy, python and the env resets
    # The camera rig the env renders from pixels (envs/cameras.py RIGS; unused from true state): the dataset
    # and the encoder must come from the same rig, else the run stops before any work.
    camera_rig: str = DEFAULT_RIG
    eval: EvalConfig = field(default_factory=EvalConfig)
    # env steps between checkpoints online; updates between them offline (a pixel fine-tune's offline phase
    # is ~25 min on CPU: a kill there must not lose it); and one at the end of the offline phase
    checkpoint_every: int = 2000
    # Keep a copy of the end-of-offline checkpoint in offline_checkpoint/ (checkpoint/ moves on with the
    # run): --branch_from=RUN/offline_checkpoint then tries online variants without redoing the offline phase.
    keep_offline_checkpoint: bool = True
    output_dir: str = "outputs/train/o2o_reach"  # results, checkpoint, final policy
    resume: bool = False  # continue the run in output_dir from its checkpoint
    # Continue a finished (or killed) run to a larger --online_steps: the budget is the one config change
    # allowed, the replay buffer grows to fit, the schedule and the eval log go on. Implies --resume.
    extend: bool = False
    init_from: str | None = None  # start from a lerobot-train checkpoint (pretrained_model folder)
    # Start a new run (in output_dir) from another run's checkpoint: its policy, optimizer, replay buffer,
    # schedule step, RNG states and eval log so far, then this config. Compares online variants from one
    # offline phase (a pixel fine-tune's is ~30 min on CPU); the fields that differ go to branch.json.
    # A run directory or its checkpoint/ folder; copy it first if that run is still writing checkpoints.
    branch_from: str | None = None
    log_every: int = 500  # updates between training-metric log lines
    # torch intra-op threads; 0 = auto: from true state one per core that other processes leave idle (the
    # lower of the last minute's load average and the last quarter second's busy cores; alone on 2 cores a
    # short PickAndPlace run took 68 s on 2 threads, 88 s on 1; beside a CURL pretrain and a pixel run,
    # 2 threads made 1.3-1.8 offline updates/s against 36 on 1), 1 from pixels, where the
    # renderer shares the cores (beside one other CPU-bound process an update took 19.0 ms on 2 threads vs
    # 8.4 ms on 1; experiments/torch_threads.py). Pass 1 when runs start together on shared cores.
    torch_threads: int = 0
    # Step the online env in its own process, overlapped with the updates (rl/collector.py). None = auto:
    # on from pixels, where render+physics (~10 ms a step) costs about an update; off from true state (~1 ms).
    # The transitions and the run's numbers are the same either way.
    env_process: bool | None = None

    def __post_init__(self):
        from lerobot_o2o.envs import check_task

        check_task(self.task)
        check_rig(self.camera_rig)
        self.policy.push_to_hub = False  # pushing is explicit (lerobot-o2o-hub / push_to_hub on the policy)
        at_least = {
            "online_steps": 0,
            "batch_size": 1,
            "num_crops": 1,
            "critic_warmup_steps": 0,
            "updates_per_step": 1,
            "checkpoint_every": 1,
            "log_every": 1,
            "torch_threads": 0,
            "eval.every": 1,
            "eval.episodes": 1,
        }
        for name, low in at_least.items():
            section, _, leaf = name.rpartition(".")
            value = getattr(getattr(self, section) if section else self, leaf)
            if value < low:
                raise ValueError(f"--{name}={value}: use {low} or more")
        if self.demo_ratio is not None and not 0.0 <= self.demo_ratio <= 1.0:
            raise ValueError(f"--demo_ratio={self.demo_ratio}: a fraction in [0, 1], or null (uniform)")
        if not 0.0 <= self.demo_reset_ratio <= 1.0:
            raise ValueError(f"--demo_reset_ratio={self.demo_reset_ratio}: a fraction in [0, 1]")


def _torch_threads(cfg: TrainConfig) -> int:
    """``cfg.torch_threads``, or for 0 (auto) 1 from pixels, where the renderer shares the cores, and from
    true state one per core that other processes leave idle (``utils/threads.py``)."""
    if cfg.torch_threads:
        return cfg.torch_threads
    return 1 if cfg.policy.encoder_path else idle_cores()


def _seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def resolved_config(cfg: TrainConfig) -> dict[str, Any]:
    import draccus

    return json.loads(json.dumps(draccus.encode(cfg), default=str))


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


class Trainer:
    def __init__(self, cfg: TrainConfig):
        from lerobot.utils.feature_utils import dataset_to_policy_features

        from lerobot_o2o.data.load import (
            check_dataset_rig,
            check_dataset_task,
            check_dataset_values,
            check_env_shapes,
            open_dataset,
        )
        from lerobot_o2o.policies import make_pre_post_processors, policy_class
        from lerobot_o2o.rl.observations import Featurizer

        self.cfg = cfg
        self.out = Path(cfg.output_dir)
        _seed_everything(cfg.seed)
        torch.set_num_threads(_torch_threads(cfg))
        self.rng = np.random.default_rng(cfg.seed)

        self.dataset = open_dataset(cfg.dataset.repo_id, cfg.dataset.root, cfg.dataset.revision)
        check_dataset_task(self.dataset, cfg.task)  # (data/load.py: one-line errors before any work)
        pcfg = cfg.policy
        features = dataset_to_policy_features(self.dataset.meta.features)
        if pcfg.uses_pixels:
            keep = [f"observation.images.{c}" for c in self._encoder_setting(pcfg, "cameras")]
            missing = [k for k in keep if k not in features]
            if missing:
                raise ConfigError(
                    f"the encoder reads {missing}, which dataset {cfg.dataset.repo_id!r} does not have "
                    f"(it has {sorted(k for k in features if k.startswith('observation.images.'))}): pass "
                    "an encoder pretrained on this dataset's cameras (lerobot-o2o-pretrain)"
                )
            check_dataset_rig(self.dataset, cfg.camera_rig, self._encoder_setting(pcfg, "camera_rig"))
            if getattr(pcfg, "her_ratio", 0.0) and pcfg.goal_vector:
                check_views_hide_goal(self._encoder_setting(pcfg, "cameras"), cfg.camera_rig)
            keep += ["observation.state"] if pcfg.use_agent_pos else []
            if pcfg.reads_environment_state:
                if "observation.environment_state" not in features:
                    field_name = next(
                        f
                        for f in ("goal_vector", "privileged_critic", "privileged_environment_state")
                        if getattr(pcfg, f)
                    )
                    raise ConfigError(
                        f"{field_name} needs observation.environment_state, which dataset "
                        f"{cfg.dataset.repo_id!r} does not have (lerobot-o2o-record stores it)"
                    )
                keep.append("observation.environment_state")
        else:
            keep = [k for k in STATE_KEYS if k in features]
            if not keep:
                raise ConfigError(
                    f"dataset {cfg.dataset.repo_id!r} has none of {list(STATE_KEYS)}, which the state mode "
                    f"reads (its features: {sorted(features)}): record them, or train from pixels with "
                    "--policy.encoder_path"
                )
        check_env_shapes(self.dataset, cfg.task, [k for k in keep if k in STATE_KEYS])
        check_dataset_values(self.dataset, [k for k in keep if k in STATE_KEYS])
        self.demo_starts = self._demo_starts()
        pcfg.input_features = {k: features[k] for k in keep}
        pcfg.output_features = {"action": features["action"]}
        cls = policy_class(pcfg)
        stats = self.dataset.meta.stats
        self.policy = (
            _init_policy(cls, cfg.init_from, pcfg) if cfg.init_from else cls(pcfg, dataset_stats=stats)
        )
        self.policy.to(pcfg.device)
        self.preprocessor, self.postprocessor = make_pre_post_processors(pcfg, self.dataset.meta.stats)
        self.featurizer = Featurizer(self.policy, self.preprocessor, cfg.num_crops, cfg.seed)
        self.optim_params = self.policy.get_optim_params()
        self.optimizer = self.policy.make_optimizer()

        capacity = self.dataset.num_frames + cfg.online_steps + 1
        frame_shape, frame_dtype = self.featurizer.frame_spec()
        self.buffer = ReplayBuffer(
            capacity,
            self.featurizer.num_crops,
            self.featurizer.feature_dim,
            self.featurizer.state_dim,
            4,
            frame_shape,
            frame_dtype,
        )
        self.collector = self._make_collector()
        # one env per evaluation episode: they run side by side, the policy acting on all at once; in the
        # eval process (eval.background), or here and, with an env process, half of them there (idle during
        # evaluations, it renders those episodes)
        self.eval_process = (
            EvalProcess(self._env_factory(), cfg.eval.episodes, self.policy.config, stats)
            if self.background_eval
            else None
        )
        remote = isinstance(self.collector, EnvProcess) and self.eval_process is None
        self.remote_eval_envs = self.collector.eval_envs() if remote else []
        local = 0 if self.eval_process else cfg.eval.episodes - len(self.remote_eval_envs)
        self.eval_envs = [self._make_env() for _ in range(local)]
        self.hindsight = self._hindsight()
        self.env_steps = 0  # online env steps so far
        self.eval_rows: list[dict[str, Any]] = []
        self.eval_seconds = 0.0  # time this process spent evaluating or waiting for an evaluation
        self.train_stats = TrainStats()  # since the last eval row
        self.current_frame: int | None = None  # the buffer frame of the online env's current observation
        self.resumed_episode: dict[str, Any] | None = None  # from a checkpoint, for run_online
        self.episode_from_demo = False  # whether the online episode in progress started from a demo state

    # -- set-up ----------------------------------------------------------------------------------------
    @staticmethod
    def _encoder_setting(pcfg, name: str):
        """A field of the policy's encoder config: ``cameras`` (the views it was pretrained on, e.g. no goal
        view for the no-GSI ablation) or ``camera_rig`` (the rig of those frames; None: not recorded)."""
        if pcfg.encoder_config is not None:
            return pcfg.encoder_config.get(name)
        from lerobot_o2o.encoders.checkpoint import load_encoder_config

        return getattr(load_encoder_config(pcfg.encoder_path), name)  # the weights load once, in the policy

    def _env_factory(self) -> functools.partial:
        """Builds the task env at the dataset's image size (see ``make_policy_env``); pickles, for the env
        process."""
        pcfg = self.cfg.policy
        size = self.dataset.meta.features[pcfg.camera_keys[0]]["shape"][0] if pcfg.uses_pixels else None
        return functools.partial(
            make_policy_env, self.cfg.task, pcfg, size, pcfg.reads_environment_state, self.cfg.camera_rig
        )

    def _make_env(self):
        return self._env_factory()()

    @property
    def uses_env_process(self) -> bool:
        """``env_process``, or for None (auto) whether the policy reads pixels."""
        return self.cfg.policy.uses_pixels if self.cfg.env_process is None else self.cfg.env_process

    @property
    def background_eval(self) -> bool:
        """``eval.background``, or for None (auto) whether the online env has a process of its own."""
        return self.uses_env_process if self.cfg.eval.background is None else self.cfg.eval.background

    def _make_collector(self) -> LocalEnv | EnvProcess:
        """The online env: in its own process (``env_process``; auto: from pixels) or in this one."""
        if not self.uses_env_process:
            return LocalEnv(self._make_env())
        return EnvProcess(
            self._env_factory(), num_eval_envs=0 if self.background_eval else self.cfg.eval.episodes // 2
        )

    def _demo_starts(self) -> list[dict[str, np.ndarray]]:
        """The simulator states along the demos that ``demo_reset_ratio`` starts episodes from (none at 0):
        each demo replayed from its recorded reset seed, as far as the replay matches the recording."""
        cfg = self.cfg
        if not cfg.demo_reset_ratio:
            return []
        from lerobot_o2o.envs import O2OFetchEnv
        from lerobot_o2o.envs.demo_states import replay_states

        meta, hf, name = self.dataset.meta.episodes, self.dataset.hf_dataset, cfg.dataset.repo_id
        if "seed" not in meta.column_names:
            raise ConfigError(
                f"--demo_reset_ratio={cfg.demo_reset_ratio} replays each demo from its reset seed, which "
                f"dataset {name!r} does not record (the episodes' 'seed' that lerobot-o2o-record writes): "
                "pass --demo_reset_ratio=0"
            )
        episode_index = np.asarray(hf["episode_index"])
        actions = np.stack(hf["action"]).astype(np.float32)
        columns = {"agent_pos": "observation.state", "environment_state": "observation.environment_state"}
        recorded = {k: np.stack(hf[c]) for k, c in columns.items() if c in hf.column_names}
        env = O2OFetchEnv(cfg.task, obs_type="state", render_mode=None, camera_rig=cfg.camera_rig)
        starts: list[dict[str, np.ndarray]] = []
        try:
            for episode, seed in zip(meta["episode_index"], meta["seed"], strict=True):
                rows = np.flatnonzero(episode_index == episode)
                states, deviation = replay_states(
                    env, int(seed), actions[rows], {k: v[rows] for k, v in recorded.items()}
                )
                if not states:
                    raise ConfigError(
                        f"demo episode {episode} of dataset {name!r} does not start where its recorded seed "
                        f"{seed} resets the {cfg.task} env (off by {deviation:.3g}): it was recorded in "
                        "another simulator or task; pass --demo_reset_ratio=0"
                    )
                if len(states) < len(rows):
                    log.warning(
                        "demo episode %d: its replay leaves the recording (by %.3g) at frame %d of %d; the "
                        "states before that are demo starts",
                        episode,
                        deviation,
                        len(states),
                        len(rows),
                    )
                starts += states
        finally:
            env.close()
        log.info("demo starts: %d states along %d demos", len(starts), len(meta))
        return starts

    def _hindsight(self) -> Hindsight | None:
        """HER's relabelling spec from the policy's config (``her_ratio``), rewards from the env's own
        ``compute_reward``."""
        pcfg = self.policy.config
        ratio = getattr(pcfg, "her_ratio", 0.0)
        if not ratio:
            return None
        state_input = self.policy.state_input
        if pcfg.achieved_goal == "block":
            achieved = state_input.columns("observation.environment_state", BLOCK_COLUMNS)
        else:
            achieved = state_input.columns("observation.state", GRIPPER_COLUMNS)
        desired = state_input.columns("observation.environment_state", GOAL_COLUMNS)
        from lerobot_o2o.envs import O2OFetchEnv

        # (any env of the task computes it: a camera-less one when the eval envs live in another process)
        env = self.eval_envs[0].unwrapped if self.eval_envs else O2OFetchEnv(self.cfg.task, obs_type="state")
        return Hindsight(ratio, achieved, desired, env.compute_reward)

    def load_demos(self) -> None:
        """Every dataset episode becomes frames and transitions t -> t+1 (the last frame has no successor)."""
        from lerobot_o2o.utils.progress import progress

        hf = self.dataset.hf_dataset
        episodes = np.asarray(hf["episode_index"])
        actions = np.stack(hf["action"]).astype(np.float32)
        rewards = np.asarray(hf["next.reward"], dtype=np.float32).reshape(-1)
        keys = list(self.policy.config.input_features)
        pixels = self.policy.config.uses_pixels
        for ep in progress(np.unique(episodes), desc="encode demos", unit="ep"):
            rows = np.flatnonzero(episodes == ep)
            if pixels:  # decode the episode's images
                items = [self.dataset[int(i)] for i in rows]
                raw = {k: torch.stack([it[k] for it in items]) for k in keys}
            else:  # states only: read the columns, skip the image decoding
                raw = {k: torch.as_tensor(np.stack([hf[int(i)][k] for i in rows])) for k in keys}
            batch = self.preprocessor(raw)
            frame_ids = self.buffer.add_frames(*self.featurizer.frames(batch))
            for j in range(len(rows) - 1):
                self.buffer.add_transition(
                    frame_ids[j], actions[rows[j]], rewards[rows[j]], frame_ids[j + 1], False, demo=True
                )
        log.info("demo buffer: %d transitions from %d episodes", self.buffer.size, len(np.unique(episodes)))
        if self.cfg.init_from is None:  # (a pretrained policy keeps the statistics it was trained with)
            raw = torch.as_tensor(self.buffer.states[: self.buffer.num_frames])
            self.policy.state_input.fit(raw)  # exact statistics of the demo frames, relative positions too

    # -- learning --------------------------------------------------------------------------------------
    def update(self, t: int) -> dict[str, float]:
        """One gradient update at schedule time ``t``."""
        pcfg = self.policy.config
        b = self.buffer.sample(
            self.cfg.batch_size,
            self.rng,
            pcfg.device,
            self.cfg.demo_ratio,
            pcfg.n_step,
            pcfg.discount,
            self.hindsight,
            keep_recorded_goals=self.policy.needs_recorded_goals(t),
        )
        warmup_end = pcfg.offline_steps + self.cfg.critic_warmup_steps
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

    @property
    def t(self) -> int:
        """Gradient updates so far."""
        return int(self.policy.num_updates)

    @property
    def schedule_t(self) -> int:
        """The schedule's clock: updates offline, then N_off + online env steps."""
        return self.policy.config.offline_steps + self.env_steps if self.env_steps else self.t

    def run_offline(self) -> None:
        from lerobot_o2o.utils.progress import progress

        pcfg = self.policy.config
        desc = f"offline ({getattr(pcfg, 'offline_objective', pcfg.type)})"
        with progress(total=pcfg.offline_steps, initial=self.t, desc=desc, unit="upd") as bar:
            while self.t < pcfg.offline_steps:
                info = self.update(self.t + 1)
                bar.update(1)
                if self.t % self.cfg.log_every == 0:  # (BC-only offline updates have no critic terms)
                    bar.set_postfix({k: f"{v:.3f}" for k, v in info.items() if k in LOGGED})
                if self.t % self.cfg.checkpoint_every == 0 and self.t < pcfg.offline_steps:
                    self.save_checkpoint()  # the last one follows the end-of-offline evaluation

    def run_online(self) -> None:
        from lerobot_o2o.utils.progress import progress

        cfg, pcfg = self.cfg, self.policy.config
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
        start, updates_time, eval_seconds_before = time.perf_counter(), 0.0, self.eval_seconds
        env_seconds_before = self.collector.env_seconds
        if self.eval_due() and not any(r["env_step"] == self.env_steps for r in self.eval_rows):
            # resumed from the checkpoint taken just before a background evaluation: run it (same weights)
            self.evaluate(wait=self.eval_process is None)
        with progress(total=cfg.online_steps, initial=self.env_steps, desc="online", unit="step") as bar:
            while self.env_steps < cfg.online_steps:
                t = pcfg.offline_steps + self.env_steps + 1  # the schedule's clock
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
                if terminated or truncated:
                    self.train_stats.add_episode(step_info["is_success"], self.episode_from_demo)
                    current, batch = self._insert_frame(self._start_episode())
                self.current_frame = current
                self.env_steps += 1
                bar.update(1)
                if self.eval_process is None:
                    row = self.evaluate() if self.eval_due() else None
                else:  # a finished background evaluation joins the log
                    row = self.collect_evaluation(block=False)
                if self.env_steps % cfg.checkpoint_every == 0:
                    self.save_checkpoint()
                if self.eval_process is not None and self.eval_due():
                    self.evaluate(wait=False)  # after the checkpoint: a resume from it re-runs this one
                if row is not None:
                    elapsed = time.perf_counter() - start
                    bar.set_postfix(success=f"{row['success']:.0%}", sps=f"{bar.n / max(elapsed, 1e-9):.0f}")
        self.collect_evaluation(block=True)  # the last background evaluation counts in the run's time
        eval_time = self.eval_seconds - eval_seconds_before
        steps = cfg.online_steps - first_step
        if steps > 0:
            elapsed = max(time.perf_counter() - start, 1e-9)
            ceiling = steps / max(self.collector.env_seconds - env_seconds_before, 1e-9)
            self.throughput = {
                "online_env_steps_per_s": steps / elapsed,  # end to end, evaluations included
                "collection_env_steps_per_s": steps / max(elapsed - eval_time, 1e-9),  # evaluations not
                "updates_per_s": steps * cfg.updates_per_step / max(updates_time, 1e-9),
                # the collection ceiling: the training env's own render+physics time per step, measured where
                # it runs (the env process or this one), and the share of it the run achieved end to end
                "env_ceiling_steps_per_s": ceiling,
                "collection_share": steps / elapsed / ceiling,
                "env_process": isinstance(self.collector, EnvProcess),
                "eval_background": self.eval_process is not None,
            }

    def _start_episode(self) -> dict[str, Any]:
        """Reset the online env (seeded by the env step) and return its observation; with
        ``demo_reset_ratio`` that share of episodes then goes to a state along a demo."""
        obs, _ = self.collector.reset(seed=self.cfg.seed + 10_000_000 + self.env_steps)
        # (no draw without demo starts: a run at 0 takes the random numbers it always took)
        self.episode_from_demo = bool(self.demo_starts) and self.rng.random() < self.cfg.demo_reset_ratio
        if self.episode_from_demo:
            obs = self.collector.call("restore", self.demo_starts[self.rng.integers(len(self.demo_starts))])
        return obs

    def _insert_frame(self, obs) -> tuple[int, dict[str, torch.Tensor]]:
        """Store an env observation as a frame; returns its id and its LeRobot batch (the policy acts on it)."""
        batch = self.featurizer.lerobot_batch(obs)
        (frame_id,) = self.buffer.add_frames(*self.featurizer.frames(batch))
        return frame_id, batch

    def eval_due(self) -> bool:
        """Whether the current env step has an evaluation (every ``eval.every`` and at the budget's end)."""
        return self.env_steps > 0 and (
            self.env_steps % self.cfg.eval.every == 0 or self.env_steps == self.cfg.online_steps
        )

    def evaluate(self, wait: bool = True) -> dict[str, Any] | None:
        """Evaluate the policy as it is now and log the row; returns it. With the eval process the policy's
        weights go there and, unless ``wait``, training goes on: the row joins the log when it comes back
        (:meth:`collect_evaluation`) and None is returned."""
        cfg = self.cfg
        head = {"env_step": self.env_steps, "update": self.t, **self.policy.schedule_values(self.schedule_t)}
        if self.eval_process is None:
            frames: list | None = [] if cfg.eval.video else None

            def act(obs):
                return self.featurizer.act(self.featurizer.lerobot_batch(obs))

            envs = [*self.eval_envs, *self.remote_eval_envs]  # (the first, for the video, in this process)
            tic = time.perf_counter()
            result = evaluate(envs, act, cfg.eval.episodes, cfg.eval.seed, frames)
            self.eval_seconds += time.perf_counter() - tic
            return self._log_evaluation(head, self.train_stats.row(), result, frames)
        self.collect_evaluation(block=True)  # (one at a time: the previous one is long done by now)
        tic = time.perf_counter()
        weights = self.policy.state_dict()
        self.eval_process.submit(
            (head, self.train_stats.row()), weights, cfg.eval.episodes, cfg.eval.seed, cfg.eval.video
        )
        self.eval_seconds += time.perf_counter() - tic
        return self.collect_evaluation(block=True) if wait else None

    def collect_evaluation(self, block: bool) -> dict[str, Any] | None:
        """The background evaluation's row once it has finished (``block``: wait for it), else None."""
        if self.eval_process is None:
            return None
        tic = time.perf_counter()
        done = self.eval_process.wait() if block else self.eval_process.poll()
        self.eval_seconds += time.perf_counter() - tic
        if done is None:
            return None
        (head, train), result, frames = done
        return self._log_evaluation(head, train, result, frames)

    def _log_evaluation(self, head: dict, train: dict, result, frames: list | None) -> dict[str, Any]:
        row = {**head, **result.row(), **train}
        self.eval_rows.append(row)
        write_eval_log(self.out, self.eval_rows)
        if frames:
            self._write_video(frames, self.out / "videos" / f"eval_{row['env_step']:07d}.mp4")
        log.info("eval %s", row)
        return row

    # -- outputs ---------------------------------------------------------------------------------------
    def _write_video(self, frames: list[np.ndarray], path: Path) -> None:
        import imageio.v2 as imageio

        path.parent.mkdir(parents=True, exist_ok=True)
        imageio.mimsave(path, frames, fps=25)

    def save_checkpoint(self) -> None:
        self.collect_evaluation(block=True)  # an earlier step's background evaluation belongs in it
        state = {
            "optimizer": self.optimizer.state_dict(),
            "env_steps": self.env_steps,
            "rng": checkpoint.rng_state(self.rng),
            "eval_rows": self.eval_rows,
            "config": resolved_config(self.cfg),
            "train_stats": self.train_stats.state_dict(),
            "episode": self._episode_state(),
        }
        checkpoint.write(self.out / "checkpoint", state, self.buffer.state_dict(), self._save_policy)

    def _episode_state(self) -> dict[str, Any] | None:
        """The online episode in progress (None before the first online step): the simulator's state, the
        time limit's count and the buffer frame of the current observation. A run resumed from it takes the
        same next step as the uninterrupted run."""
        if self.current_frame is None:
            return None
        return {
            "env": self.collector.call("snapshot"),
            "elapsed_steps": self.collector.elapsed_steps,
            "frame": self.current_frame,
            "from_demo": self.episode_from_demo,
        }

    def keep_offline_checkpoint(self) -> Path:
        """Copy checkpoint/ (just written at the end of the offline phase) to offline_checkpoint/, atomically."""
        return checkpoint.copy(self.out / "checkpoint", self.out / "offline_checkpoint")

    def load_checkpoint(self, ckpt: Path | None = None) -> dict[str, list[Any]]:
        """Continue from ``ckpt`` (default: this run's own checkpoint, which must have the same config).

        With ``cfg.branch_from`` any field may differ (returned as {dotted field: [then, now]}) as long as
        the weights and the buffer fit; otherwise only ``online_steps`` under ``--extend``.
        """
        branching = ckpt is not None
        ckpt = ckpt if branching else self.out / "checkpoint"
        state = checkpoint.read(ckpt)
        defaults = resolved_config(TrainConfig(policy=type(self.cfg.policy)()))
        diff = checkpoint.check_continuation(
            ckpt,
            state["config"],
            resolved_config(self.cfg),
            defaults,
            state["env_steps"],
            branching=branching,
            extend=self.cfg.extend,
        )
        from safetensors.torch import load_file

        try:
            self.policy.load_state_dict(load_file(ckpt / "policy" / "model.safetensors"))
        except RuntimeError as err:  # only reachable when branching: a resume refuses any change earlier
            raise ConfigError(
                f"the weights in {ckpt} do not fit this config (changed: {', '.join(sorted(diff))}): a branch "
                f"may change training settings, not the networks' shapes or inputs. {str(err)[:300]}"
            ) from err
        settings = [{k: v for k, v in g.items() if k != "params"} for g in self.optimizer.param_groups]
        self.optimizer.load_state_dict(state["optimizer"])
        if branching:  # keep Adam's moments, take this config's lr etc. (loading restores the saved ones)
            for group, mine in zip(self.optimizer.param_groups, settings, strict=True):
                group.update(mine)
        self.buffer.load_state_dict(checkpoint.read_buffer(ckpt))
        self.env_steps = state["env_steps"]
        self.eval_rows = state["eval_rows"]
        checkpoint.set_rng_state(self.rng, state["rng"])
        if "episode" not in state and state["env_steps"] > 0:  # older: no episode in progress kept
            log.warning(
                "%s predates checkpoints of the online episode in progress: the run goes on with a new "
                "episode, so it is not the uninterrupted run from here on",
                ckpt,
            )
        self.resumed_episode = state.get("episode")
        if "train_stats" in state:  # (older checkpoints: the next eval row's train_* cover the resumed part)
            self.train_stats.load_state_dict(state["train_stats"])
        log.info("resumed from %s at update %d, env step %d", ckpt, self.t, self.env_steps)
        return diff

    def save_final(self) -> Path:
        from lerobot_o2o.rl.model_card import model_card

        final = self.out / "policy"
        tmp = partial_path(final)
        shutil.rmtree(tmp, ignore_errors=True)
        self._save_policy(tmp)
        origin = self.out / "provenance.json"
        entries = json.loads(origin.read_text()) if origin.is_file() else []
        card = model_card(resolved_config(self.cfg), self.eval_rows, entries)
        (tmp / "README.md").write_text(card)
        replace_dir(tmp, final)
        return final

    def _save_policy(self, folder: Path) -> None:
        # with its processors, so every saved policy (also checkpoint/ and offline_checkpoint/) is a
        # complete LeRobot policy: lerobot-eval --policy.path=RUN/offline_checkpoint/policy runs as is
        self.policy.save_pretrained(folder)
        self.preprocessor.save_pretrained(folder)
        self.postprocessor.save_pretrained(folder)

    def plot(self) -> Path:
        title = f"{self.policy.config.type} {self.cfg.task}"
        trans = getattr(self.policy.config, "transition_steps", 0)
        return plot_learning_curve(self.eval_rows, self.out / "learning_curve.png", title, trans)

    def close(self) -> None:
        for env in (self.collector, *self.eval_envs, *filter(None, [self.eval_process])):
            env.close()


def _init_policy(cls: type, path: str, pcfg: PreTrainedConfig) -> Any:
    """``--init_from``'s policy (a lerobot-train checkpoint's pretrained_model folder) under this run's
    policy settings, or one line naming the settings that make its networks not fit."""
    folder = Path(path)
    if not (folder / "config.json").is_file():
        raise InputNotFoundError(
            f"--init_from={path}: no policy there (no config.json): give the pretrained_model folder of a "
            "lerobot-train checkpoint, e.g. <its output_dir>/checkpoints/last/pretrained_model"
        )
    try:
        return cls.from_pretrained(folder, config=pcfg)
    except RuntimeError as error:
        if "state_dict" not in str(error):
            raise
        saved = json.loads((folder / "config.json").read_text())
        ours = json.loads(json.dumps(dataclasses.asdict(pcfg), default=str))
        differ = [
            f"{k}: {saved[k]} there, {ours[k]} here"
            for k in sorted(saved.keys() & ours.keys())
            if not isinstance(saved[k], dict) and saved[k] != ours[k]
        ]
        raise ConfigError(
            f"--init_from={path}: its networks do not fit this run's policy settings "
            f"({'; '.join(differ[:8]) or 'the input features'}{'; ...' if len(differ) > 8 else ''}): "
            "train it with lerobot-train under the same --policy settings as this run, or give this run "
            "the checkpoint's"
        ) from None


def _record_provenance(path: Path, env_step: int) -> None:
    """Append what runs now (package version, git commit, libraries) to the run's ``provenance.json``: one
    entry per process, so a resumed run says which code ran from which env step."""
    entries = json.loads(path.read_text()) if path.is_file() else []
    write_json(path, [*entries, {"from_env_step": env_step, **provenance()}])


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
        trainer.load_checkpoint()
    elif source is not None:
        changes = trainer.load_checkpoint(source)
        branch = {"from": str(source), "env_step": trainer.env_steps, "update": trainer.t, "changed": changes}
    else:
        trainer.load_demos()
    out.mkdir(parents=True, exist_ok=True)  # only now that every check passed: nothing half-made is left
    if branch is not None:
        write_json(out / "branch.json", branch)
    # after the checks above: a refused resume or branch leaves the run's config as it was
    write_json(out / "train_config.json", resolved_config(cfg))
    _record_provenance(out / "provenance.json", trainer.env_steps)
    try:
        start, started_at = time.perf_counter(), trainer.env_steps  # > 0 when resumed or extended
        trainer.run_offline()
        if trainer.env_steps == 0 and not any(r["env_step"] == 0 for r in trainer.eval_rows):
            trainer.evaluate()  # the end of the offline phase: must keep what the demos teach
            trainer.save_checkpoint()
        # (a branch at step 0: no copy)
        at_offline_end = trainer.env_steps == 0 and (out / "checkpoint").exists()
        if cfg.keep_offline_checkpoint and at_offline_end and not (out / "offline_checkpoint").exists():
            trainer.keep_offline_checkpoint()  # here, not above: a kill between the writes resumes to this
        trainer.run_online()
        trainer.save_checkpoint()
        final = trainer.save_final()
        curve = trainer.plot()
        summary = {
            "final_success": trainer.eval_rows[-1]["success"],
            "offline_end_success": next(r["success"] for r in trainer.eval_rows if r["env_step"] == 0),
            "seconds": time.perf_counter() - start,  # this process's wall time, from env step started_at
            "started_at_env_step": started_at,
            "torch_threads": torch.get_num_threads(),
            **getattr(trainer, "throughput", {}),
        }
        write_json(out / "summary.json", summary)
    finally:  # (a failed or interrupted run leaves no env or evaluation process behind)
        trainer.close()
    speed = ""
    if "collection_share" in summary:  # (a resumed run that had no online steps left has no rates)
        speed = (
            f"  online: {summary['online_env_steps_per_s']:.1f} env steps/s end to end, "
            f"{summary['updates_per_s']:.1f} updates/s; render+physics alone: "
            f"{summary['env_ceiling_steps_per_s']:.0f} env steps/s ({summary['collection_share']:.0%} reached)\n"
        )
    print(
        f"done: success {summary['final_success']:.0%} after {cfg.online_steps} online steps "
        f"(end of offline phase: {summary['offline_end_success']:.0%})\n{speed}"
        f"  eval log: {out / 'eval.csv'}\n  learning curve: {curve}\n  policy (LeRobot format): {final}"
    )
    return out
