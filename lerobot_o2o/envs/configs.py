"""The LeRobot env config: ``lerobot-eval --env.type=o2o_fetch --env.task=reach|push|pick_and_place``."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGES, OBS_STATE

from lerobot_o2o.envs import CAMERA_NAMES, GYM_NAMESPACE, check_cameras, check_task, gym_id
from lerobot_o2o.envs.cameras import DEFAULT_RIG, check_rig
from lerobot_o2o.envs.fetch import MAX_EPISODE_STEPS, OBS_TYPES, RENDER_FPS


@EnvConfig.register_subclass("o2o_fetch")
@dataclass
class O2OFetchEnvConfig(EnvConfig):
    task: str | None = "reach"  # reach | push | pick_and_place
    fps: int = RENDER_FPS  # the stock Fetch control rate (25 Hz)
    episode_length: int = MAX_EPISODE_STEPS  # steps before truncation (stock: 50)
    cameras: list[str] = field(
        default_factory=lambda: list(CAMERA_NAMES)
    )  # global,wrist for the no-GSI ablation
    image_size: int = 100  # square render size; CURL/FERM render 100 and crop 84
    camera_rig: str = DEFAULT_RIG  # envs/cameras.py RIGS: where the global camera is, how the goal is drawn
    multisampling: bool = False  # MSAA 4x: smoother edges, ~2x the render cost
    # or "state": agent_pos + block/goal xyz (+ the block's rotation and velocities), nothing rendered; "pixels_agent_pos_env_state": both (a
    # diagnostic for policies trained with privileged_environment_state; the trainer also collects it for
    # privileged_critic, whose policies act without it)
    obs_type: str = "pixels_agent_pos"
    render_mode: str = "rgb_array"  # headless only
    features: dict[str, PolicyFeature] = field(
        default_factory=lambda: {ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(4,))}
    )
    features_map: dict[str, str] = field(
        default_factory=lambda: {
            ACTION: ACTION,
            "agent_pos": OBS_STATE,
            "environment_state": OBS_ENV_STATE,
            **{f"pixels/{c}": f"{OBS_IMAGES}.{c}" for c in CAMERA_NAMES},
        }
    )

    def __post_init__(self):
        check_task(self.task)
        check_rig(self.camera_rig)
        self.cameras = list(check_cameras(self.cameras))
        if self.obs_type not in OBS_TYPES:
            raise ValueError(f"unknown obs_type {self.obs_type!r}: choose one of {', '.join(OBS_TYPES)}")
        self.features["agent_pos"] = PolicyFeature(type=FeatureType.STATE, shape=(10,))
        if self.obs_type != "pixels_agent_pos":
            shape = (len(check_task(self.task).environment_state_names),)
            self.features["environment_state"] = PolicyFeature(type=FeatureType.ENV, shape=shape)
        if self.obs_type != "state":
            for c in self.cameras:
                shape = (self.image_size, self.image_size, 3)
                self.features[f"pixels/{c}"] = PolicyFeature(type=FeatureType.VISUAL, shape=shape)

    @property
    def package_name(self) -> str:
        return GYM_NAMESPACE  # imported by LeRobot if the gym id is not registered yet

    @property
    def gym_id(self) -> str:
        return gym_id(self.task)

    @property
    def gym_kwargs(self) -> dict:
        return {
            "cameras": tuple(self.cameras),
            "image_size": self.image_size,
            "camera_rig": self.camera_rig,
            "multisampling": self.multisampling,
            "obs_type": self.obs_type,
            "render_mode": self.render_mode,
            "max_episode_steps": self.episode_length,
        }


def lerobot_env_args(policy: dict[str, Any]) -> tuple[str, ...]:
    """The ``lerobot-eval`` env flags that give a saved policy (its ``config.json``, or the ``policy`` of its
    run's ``train_config.json``) the inputs it was trained on: state observations, or its cameras at its
    frame size on the rig its encoder was pretrained on (and the goal columns for ``goal_vector``)."""
    if not policy.get("encoder_path"):
        return ("--env.obs_type=state",)
    prefix = "observation.images."
    images = {k.removeprefix(prefix): f for k, f in policy["input_features"].items() if k.startswith(prefix)}
    size = next(iter(images.values()))["shape"][-1]
    rig = (policy.get("encoder_config") or {}).get("camera_rig") or DEFAULT_RIG
    obs_type = "pixels_agent_pos_env_state" if policy.get("goal_vector") else "pixels_agent_pos"
    return (
        f"--env.obs_type={obs_type}",
        f"--env.cameras=[{','.join(images)}]",
        f"--env.image_size={size}",
        f"--env.camera_rig={rig}",
    )
