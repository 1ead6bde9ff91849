"""What ``lerobot-o2o-train`` is told: the run's config (``--key=value`` or ``--config_path``), its checks, and
the resolved form a run writes beside its results and compares on resume."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

from lerobot.configs import PreTrainedConfig

from lerobot_o2o.envs.cameras import DEFAULT_RIG, check_rig
from lerobot_o2o.policies.o2o_td3.configuration_o2o_td3 import O2OTD3Config
from lerobot_o2o.utils.threads import idle_cores, threads_asked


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
    # Deviation (off by default; for a goal seen only through the cameras, where HER has no goal vector to
    # relabel): store each online episode again, re-rendered with its goal where the block ended (rl/rendered_hindsight.py).
    rendered_hindsight: bool = False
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
    # torch intra-op threads; 0 = auto: OMP_NUM_THREADS where it is set, else one per core other processes
    # leave idle from true state and 1 from pixels (utils/threads.py); pass 1 beside other runs.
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


def torch_threads(cfg: TrainConfig) -> int:
    """``cfg.torch_threads``, or for 0 (auto) ``OMP_NUM_THREADS`` where it is set, else 1 from pixels, where
    the renderer shares the cores, and from true state one per core that other processes leave idle
    (``utils/threads.py``)."""
    if cfg.torch_threads:
        return cfg.torch_threads
    return threads_asked() or (1 if cfg.policy.encoder_path else idle_cores())


def resolved_config(cfg: TrainConfig) -> dict[str, Any]:
    import draccus

    return json.loads(json.dumps(draccus.encode(cfg), default=str))
