"""Configuration of O2O-TD3: TD3+BC offline, a scheduled hand-over, TD3 online (``--policy.type=o2o_td3``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from lerobot.configs import FeatureType, NormalizationMode, PreTrainedConfig
from lerobot.optim.optimizers import AdamConfig

from lerobot_o2o.rl.schedule import O2OSchedule

STATE_KEYS = ("observation.state", "observation.environment_state")


@PreTrainedConfig.register_subclass("o2o_td3")
@dataclass
class O2OTD3Config(PreTrainedConfig):
    """Defaults are PAPER.md's TD3(+BC) values unless a comment says why not."""

    # -- observation -------------------------------------------------------------------------------
    # Folder (or Hub repo id) of a `lerobot-o2o-pretrain` output. None = state-observation mode: the
    # policy reads observation.state (+ observation.environment_state when present), no images.
    encoder_path: str | None = None
    # The encoder's architecture (its CurlConfig), filled in from encoder_path when the policy is first
    # built and saved with it, so a saved policy reloads without the encoder folder.
    encoder_config: dict[str, Any] | None = None
    # Fine-tune the CNN with the RL losses (GPU only in practice: ~0.65 s/update on 2 CPU cores).
    finetune_encoder: bool = False
    # Feed the robot's proprioception (observation.state) beside the encoder features in pixel mode.
    use_agent_pos: bool = True

    # -- networks ----------------------------------------------------------------------------------
    hidden_dims: list[int] = field(default_factory=lambda: [256, 256])  # actor and each critic

    # -- TD3 ---------------------------------------------------------------------------------------
    discount: float = 0.99  # gamma
    tau: float = 0.005  # target networks' soft-update rate
    policy_noise: float = 0.2  # target-policy smoothing noise std
    noise_clip: float = 0.5  # ... clipped to this
    policy_delay: int = 2  # actor and targets updated every this many critic updates
    exploration_noise: float = 0.1  # std of the Gaussian exploration noise, scaled by exploration_scale(t)
    lr: float = 3e-4  # Adam, actor and critics
    grad_clip_norm: float = 10.0  # global gradient-norm clip (LeRobot's Adam preset default)

    # -- TD3+BC and the schedule ---------------------------------------------------------------------
    alpha: float = 2.5  # TD3+BC: lambda = alpha / mean|Q|
    # Deviation (measured: benchmarks/offline_phase.py, README): a floor on mean|Q| in lambda. With 10
    # sparse-reward demos the critic's |Q| stays ~0.3-2 for thousands of updates, lambda = 2.5 / mean|Q|
    # becomes large and the actor follows the critic's extrapolation off the data: the paper's TD3+BC ended
    # the offline phase at 0% on Reach where pure BC reached 15-35%. Floored at 10 (lambda <= 0.25) it
    # kept 35-40%. Once |Q| grows past the floor online, lambda is the paper's. 0 disables the floor.
    q_scale_floor: float = 10.0
    # Deviation: clip TD targets to the range the rewards allow, [r_min, r_max] / (1 - gamma). Sparse
    # rewards in {-1, 0} put every true Q in [-1/(1-gamma), 0]; without the clip Q was seen going positive.
    clip_td_target: bool = True
    # Deviation: the BC term pulls towards the *demonstrations'* actions only. Over the whole buffer
    # (the paper's E_B), once online data outnumbers the 490 demo transitions the BC term mostly pulls the
    # actor towards its own past actions, and the hand-over lost the offline skill (README).
    bc_on_demos_only: bool = True
    reward_range: tuple[float, float] = (-1.0, 0.0)  # the env's sparse reward (0 at the goal, -1 otherwise)
    offline_steps: int = 5000  # N_off: TD3+BC updates on the demos
    transition_steps: int = 5000  # D_trans: bc_weight 1 -> 0 and exploration_scale 0 -> 1 over this window

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,  # the encoder takes uint8-range images itself
            "STATE": NormalizationMode.MEAN_STD,
            "ENV": NormalizationMode.MEAN_STD,
            "ACTION": NormalizationMode.IDENTITY,  # Fetch actions are already in [-1, 1]
        }
    )

    def __post_init__(self):
        super().__post_init__()
        if self.policy_delay < 1:
            raise ValueError(f"policy_delay={self.policy_delay}: use 1 or more")
        O2OSchedule(self.offline_steps, self.transition_steps)  # validates the step counts

    @property
    def schedule(self) -> O2OSchedule:
        return O2OSchedule(self.offline_steps, self.transition_steps)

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

    def get_optimizer_preset(self) -> AdamConfig:
        # One optimizer for actor and critics: their losses touch disjoint parameters (the actor loss goes
        # through detached critic weights), so one Adam equals TD3's two with the same learning rate.
        return AdamConfig(lr=self.lr, grad_clip_norm=self.grad_clip_norm)

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        if self.action_feature is None or tuple(self.action_feature.shape) != (4,):
            found = None if self.action_feature is None else tuple(self.action_feature.shape)
            raise ValueError(f"O2O-TD3 expects a (4,) 'action' feature [dx, dy, dz, gripper], found {found}")
        if self.uses_pixels:
            if not self.image_features:
                raise ValueError(
                    "encoder_path is set but the inputs have no image features: pass a dataset/env with "
                    "observation.images.<camera>, or unset encoder_path for the state mode"
                )
        elif not any(k in self.input_features for k in STATE_KEYS):
            raise ValueError(
                f"state mode needs one of {list(STATE_KEYS)} among the inputs, found {list(self.input_features)}"
            )

    @property
    def state_keys(self) -> list[str]:
        """The low-dimensional inputs the policy reads, in order."""
        keys = [k for k in STATE_KEYS if k in self.input_features]
        if self.uses_pixels:
            return ["observation.state"] if self.use_agent_pos and "observation.state" in keys else []
        return keys

    @property
    def camera_keys(self) -> list[str]:
        return [k for k, ft in self.input_features.items() if ft.type is FeatureType.VISUAL]
