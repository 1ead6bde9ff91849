"""``--policy.type=o2o_td3_rl``: O2O-TD3 with the fields LeRobot's actor–learner reads from its policy config."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from lerobot.configs import PreTrainedConfig

from lerobot_o2o.policies.o2o_td3.configuration_o2o_td3 import O2OTD3Config


# The two groups LeRobot's learner and actor read by attribute (their fields as in LeRobot's SAC config, which
# is not imported: its package loads the SAC networks, ~3 s at every plugin discovery).
@dataclass
class ActorLearnerConfig:
    learner_host: str = "127.0.0.1"  # where the learner's gRPC server listens
    learner_port: int = 50051
    policy_parameters_push_frequency: float = 4.0  # seconds between weight pushes to the actor
    queue_get_timeout: float = 2.0  # seconds a transport thread waits on its queue


@dataclass
class ConcurrencyConfig:
    actor: str = "threads"  # threads | processes for the actor's transport
    learner: str = "threads"  # ... and the learner's
    multiprocessing_context: str | None = "spawn"  # the start method when processes are used


@PreTrainedConfig.register_subclass("o2o_td3_rl")
@dataclass
class O2OTD3RLConfig(O2OTD3Config):
    # Env steps the actor runs (LeRobot's actor loop and the learner's last checkpoint).
    online_steps: int = 10_000
    # The learner's replay of the actor's transitions: keep it >= online_steps, since the schedule's online
    # clock is the number of transitions received and a full ring stops counting.
    online_buffer_capacity: int = 100_000
    # The dataset's transitions (the demos) held for the offline phase and the demo share of batches.
    offline_buffer_capacity: int = 100_000
    # Where the learner's replay buffers live.
    storage_device: str = "cpu"
    # The learner's gRPC address and how often (seconds) it pushes weights to the actor.
    actor_learner_config: ActorLearnerConfig = field(default_factory=ActorLearnerConfig)
    # Threads or processes for the learner's and the actor's communication.
    concurrency: ConcurrencyConfig = field(default_factory=ConcurrencyConfig)
    # This package's Fetch actor waits while it is this many env steps ahead of the learner's online updates,
    # so updates per env step stay ~1 as in lerobot-o2o-train; None: it runs free (LeRobot's actor does).
    max_steps_ahead: int | None = None
    # This package's Fetch actor evaluates the weights it holds at the hand-over and every this many env steps
    # (deterministic episodes, as lerobot-o2o-train's eval) into <output_dir>_actor/eval.jsonl; 0: never.
    eval_every: int = 1000
    eval_episodes: int = 20  # episodes per evaluation, run side by side
    eval_seed: int = 100_000  # their reset seeds: eval_seed, eval_seed + 1, ... (never a training seed)
    # Per-feature statistics; None: the learner fits the state statistics to the dataset's frames, as
    # lerobot-o2o-train fits them to the demos.
    dataset_stats: dict[str, dict[str, Any]] | None = None

    # Read by LeRobot's learner and actor, fixed here: the learner waits for no online transition before its
    # first update (the offline phase runs there, and the actor waits for its end); no discrete action head.
    online_step_before_learning = 0
    num_discrete_actions = None

    @property
    def observation_delta_indices(self) -> None:
        return None  # the learner pairs frames itself (ReplayBuffer.from_lerobot_dataset); no (o_t, o_t+1) stacks

    def __post_init__(self):
        super().__post_init__()
        if self.online_buffer_capacity < self.online_steps:
            raise ValueError(
                f"online_buffer_capacity={self.online_buffer_capacity} < online_steps={self.online_steps}: "
                "the schedule counts the transitions the learner holds, so keep every one"
            )
