"""The observation side every policy of this project shares: which inputs it reads (a CURL encoder's
features and the robot state, or the states alone), how they are normalised, and the TD settings both
policies share. ``FeaturePolicy`` (``feature_policy.py``) reads these fields."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch
from lerobot.configs import FeatureType, NormalizationMode, PreTrainedConfig

from lerobot_o2o.errors import ConfigError

STATE_KEYS = ("observation.state", "observation.environment_state")
REWARD_RANGE = (-1.0, 0.0)  # Fetch's sparse reward: 0 at the goal, -1 otherwise
ACHIEVED_GOALS = ("block", "gripper")


@dataclass
class FeaturePolicyConfig(PreTrainedConfig):
    # Folder (or Hub repo id) of a `lerobot-o2o-pretrain` output. None = state-observation mode: the
    # policy reads observation.state (+ observation.environment_state when present), no images.
    encoder_path: str | None = None
    # The encoder's architecture (its CurlConfig), filled in from encoder_path when the policy is first
    # built and saved with it, so a saved policy reloads without the encoder folder.
    encoder_config: dict[str, Any] | None = None
    # Fine-tune the encoder with the critic's TD loss, as FERM/CURL/DrQ do: the actor reads detached
    # features, the TD targets read an EMA copy of the encoder (encoder_tau).
    finetune_encoder: bool = False
    # Fine-tuning leaves the first this many conv layers as pretrained (0: the whole CNN learns, FERM); the
    # buffer then stores their maps once per frame, and each update runs only the layers that learn.
    frozen_conv_layers: int = 0
    # EMA rate of the target encoder behind the TD targets (CURL/FERM's encoder_tau), updated with the
    # critic targets.
    encoder_tau: float = 0.05
    # Feed the robot's proprioception (observation.state) beside the encoder features in pixel mode.
    use_agent_pos: bool = True
    # Diagnostic, never a result of the method: in pixel mode the actor and critics also read the true
    # block and goal xyz (observation.environment_state; env obs_type "pixels_agent_pos_env_state").
    privileged_environment_state: bool = False
    # Pixel mode: the goal also as the xyz a user commands (environment_state's goal columns), so HER can
    # relabel it; the views must not show it (rig "workspace_unmarked"). False: cameras alone (the paper).
    goal_vector: bool = False
    # Experimental, sim only (asymmetric actor-critic, Pinto et al. 2018): in pixel mode the critics also
    # read the simulator's block and goal xyz; the actor never does, so the policy still acts from pixels.
    privileged_critic: bool = False
    # Deviation: states are normalised with std floored at this (metres, metres per step): 10 demos leave
    # some dimensions nearly constant, and online jitter then became normalised values of ~100.
    state_std_floor: float = 0.01
    # Normalised states are clipped to [-state_clip, state_clip] (HER's clip_range; 0 = no clip): the demo
    # statistics cover a narrow slice of what exploration visits.
    state_clip: float = 10.0
    # State mode: also feed block - gripper and goal - achieved goal (metres), so the same configuration
    # reads the same anywhere on the table. False = the stored vectors alone (the paper's state baseline).
    relative_positions: bool = False
    # What the goal is compared with: "block" (Push, PickAndPlace) or "gripper" (Reach); the relative
    # positions and hindsight relabelling (her_ratio) read it.
    achieved_goal: str = "block"
    # -- the TD learning both policies share (FeaturePolicy.td_target, the trainer's update) ------------
    discount: float = 0.99  # gamma
    # Deviation (DDPGfD, Vecerik et al. 2017): n-step TD targets in lerobot-o2o-train (lerobot-train's
    # loader gives (o_t, o_t+1) pairs, so its steps stay 1-step). 1 = the paper and FERM.
    n_step: int = 1
    # Deviation: clip TD targets to what the sparse {-1, 0} reward allows, [-1, 0] / (1 - gamma).
    clip_td_target: bool = True
    grad_clip_norm: float = 10.0  # global gradient-norm clip (LeRobot's Adam preset default)
    # Every input passes LeRobot's preprocessor unchanged: the states are normalised inside the policy
    # (StateInput), so acting and training from the replay buffer share one function.
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.IDENTITY,
            "ENV": NormalizationMode.IDENTITY,
            "ACTION": NormalizationMode.IDENTITY,
        }
    )

    @property
    def uses_pixels(self) -> bool:
        return self.encoder_path is not None

    # LeRobot's dataset loader gives (o_t, o_t+1) per sample: the TD target needs the next observation.
    @property
    def observation_delta_indices(self) -> list[int]:
        return [0, 1]

    @property
    def action_delta_indices(self) -> None:
        return None

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_scheduler_preset(self) -> None:
        return None

    def __post_init__(self):
        if self.device in (None, "auto"):  # the best there is, without LeRobot's "not available" warning
            self.device = "cuda" if torch.cuda.is_available() else "cpu"
        super().__post_init__()
        if self.frozen_conv_layers < 0:
            raise ConfigError(f"frozen_conv_layers={self.frozen_conv_layers} must be >= 0")
        if not 0.0 <= self.encoder_tau <= 1.0:
            raise ConfigError(f"encoder_tau={self.encoder_tau} must be in [0, 1]")
        if self.privileged_critic and not self.uses_pixels:
            raise ConfigError(
                "privileged_critic is for pixel policies (the state mode's actor reads environment_state "
                "already): set encoder_path or drop privileged_critic"
            )
        if self.privileged_critic and self.privileged_environment_state:
            raise ConfigError(
                "privileged_critic and privileged_environment_state both set: the first keeps the true "
                "state from the actor, the second gives it to the actor too; choose one"
            )
        if self.goal_vector and not self.uses_pixels:
            raise ConfigError(
                "goal_vector is for pixel policies (the state mode reads the goal's xyz already): set "
                "encoder_path or drop goal_vector"
            )
        if self.goal_vector and self.reads_true_block:
            raise ConfigError(
                "goal_vector gives the policy the goal alone, privileged_environment_state and "
                "privileged_critic the block too: choose one"
            )
        if self.achieved_goal not in ACHIEVED_GOALS:
            raise ConfigError(f"achieved_goal={self.achieved_goal!r}: choose one of {list(ACHIEVED_GOALS)}")
        if self.state_std_floor < 0 or self.state_clip < 0:
            raise ConfigError(
                f"state_std_floor={self.state_std_floor}, state_clip={self.state_clip}: use values >= 0"
            )

    def validate_features(self) -> None:
        if self.action_feature is None or tuple(self.action_feature.shape) != (4,):
            found = None if self.action_feature is None else tuple(self.action_feature.shape)
            raise ConfigError(
                f"{self.type} expects a (4,) 'action' feature [dx, dy, dz, gripper], found {found}: use a Fetch "
                "dataset (lerobot-o2o-record) or env, whose actions are 4-d"
            )
        if self.uses_pixels:
            if not self.image_features:
                raise ConfigError(
                    "encoder_path is set but the inputs have no image features: pass a dataset/env with "
                    "observation.images.<camera>, or unset encoder_path for the state mode"
                )
        elif not any(k in self.input_features for k in STATE_KEYS):
            raise ConfigError(
                f"state mode needs one of {list(STATE_KEYS)} among the inputs, found {list(self.input_features)}: "
                "use a dataset/env with those, or set encoder_path for the pixel mode"
            )
        if self.relative_positions and not set(STATE_KEYS) <= set(self.state_keys):
            raise ConfigError(
                f"relative_positions needs both {list(STATE_KEYS)} among the policy's state inputs (the "
                f"state mode, or privileged state), it reads {self.state_keys}: set relative_positions=false"
            )

    @property
    def state_keys(self) -> list[str]:
        """The low-dimensional inputs the policy reads, in order."""
        keys = [k for k in STATE_KEYS if k in self.input_features]
        if self.uses_pixels:
            wanted = {
                "observation.state": self.use_agent_pos,
                "observation.environment_state": self.reads_environment_state,
            }
            return [k for k in keys if wanted[k]]
        return keys

    @property
    def reads_environment_state(self) -> bool:
        """Pixel mode: whether the policy takes observation.environment_state (its goal columns alone with
        goal_vector; the simulator's block too with the privileged fields)."""
        return self.goal_vector or self.reads_true_block

    @property
    def reads_true_block(self) -> bool:
        """Pixel mode: whether a network reads the simulator's block position (sim only: the actor with
        privileged_environment_state, the critics alone with privileged_critic)."""
        return self.privileged_environment_state or self.privileged_critic

    @property
    def actor_state_keys(self) -> list[str]:
        """The low-dimensional inputs the actor reads: ``state_keys`` less the critic's privileged state
        (last in ``STATE_KEYS``, so the actor's input is a prefix of the critic's)."""
        if self.privileged_critic:
            return [k for k in self.state_keys if k != "observation.environment_state"]
        return self.state_keys

    @property
    def camera_keys(self) -> list[str]:
        return [k for k, ft in self.input_features.items() if ft.type is FeatureType.VISUAL]
