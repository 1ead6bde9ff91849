"""Fetch Reach / Push / PickAndPlace (gymnasium-robotics v4) seen through three cameras.

Observation (LeRobot's env conventions, see ``lerobot.envs.utils.preprocess_observation``):

* ``pixels``: ``{camera: uint8 (H, W, 3)}`` for the configured cameras;
* ``agent_pos``: float32 (10,) robot proprioception — gripper xyz, the two finger joints, and their
  per-step displacements. Never the goal or the block: those must come from the pixels.

With ``obs_type="state"`` nothing is rendered and the observation is ``agent_pos`` plus
``environment_state`` = float32 [block xyz (zeros for Reach), goal xyz] (6,) on Reach and, with the
block's rotation, linear and angular velocity (the rest of gymnasium-robotics' own Fetch observation),
(15,) on Push and PickAndPlace: the state-observation mode that isolates the RL algorithm from the
representation. ``obs_type="pixels_agent_pos_env_state"`` gives
both (pixels, ``agent_pos`` and ``environment_state``): a diagnostic that hands a pixel policy the true goal.

``info`` carries the full simulator state (``gripper_pos``, ``finger_pos``, ``object_pos`` — zeros for
Reach — ``goal_pos``) for experts, probes and debugging, and ``is_success`` (the stock definition:
achieved goal within 5 cm of the goal). Rewards are the stock sparse rewards: 0 at the goal, -1 otherwise.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium_robotics.envs.fetch.pick_and_place import MujocoFetchPickAndPlaceEnv
from gymnasium_robotics.envs.fetch.push import MujocoFetchPushEnv
from gymnasium_robotics.envs.fetch.reach import MujocoFetchReachEnv

from lerobot_o2o.envs import cameras as cams
from lerobot_o2o.envs.rendering import SharedContextRenderer
from lerobot_o2o.envs.state import FetchState, environment_state_names

MAX_EPISODE_STEPS = 50  # the stock Fetch horizon (2 s at 25 Hz)
RENDER_FPS = 25
MIN_IMAGE_SIZE = 16  # below this the views carry nothing usable
OBS_TYPES = ("pixels_agent_pos", "state", "pixels_agent_pos_env_state")


@dataclass(frozen=True)
class TaskSpec:
    stock_env: type  # the gymnasium-robotics v4 class we subclass
    gym_name: str  # the stock id's name, reused under our namespace
    description: str  # the LeRobot task string (dataset frames, eval)

    @property
    def has_object(self) -> bool:
        return self.gym_name != "FetchReach"

    @property
    def environment_state_names(self) -> list[str]:
        return environment_state_names(self.has_object)


TASKS: dict[str, TaskSpec] = {
    "reach": TaskSpec(MujocoFetchReachEnv, "FetchReach", "Move the gripper to the red goal marker."),
    "push": TaskSpec(MujocoFetchPushEnv, "FetchPush", "Push the block to the red goal marker on the table."),
    "pick_and_place": TaskSpec(
        MujocoFetchPickAndPlaceEnv,
        "FetchPickAndPlace",
        "Pick up the block and place it at the red goal marker.",
    ),
}


def check_task(task: str) -> TaskSpec:
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}: choose one of {', '.join(TASKS)}")
    return TASKS[task]


def check_cameras(cameras: Sequence[str]) -> tuple[str, ...]:
    cameras = tuple(cameras)
    unknown = [c for c in cameras if c not in cams.CAMERA_NAMES]
    if unknown or not cameras or len(set(cameras)) != len(cameras):
        raise ValueError(
            f"invalid cameras {list(cameras)}: use distinct names from {list(cams.CAMERA_NAMES)} "
            "(e.g. global,wrist for the no-GSI ablation)"
        )
    return cameras


def _with_camera_rig(stock_env: type) -> type:
    """Subclass a stock Fetch env so its model is compiled from an MjSpec with our cameras added."""

    def _initialize_simulation(self) -> None:
        # Same as MujocoRobotEnv._initialize_simulation, but through MjSpec so cameras can be added.
        spec = mujoco.MjSpec.from_file(self.fullpath)
        cams.add_cameras(spec, self._o2o_rig)
        self.model = spec.compile()
        self.model.vis.quality.offsamples = 4 if self._o2o_multisampling else 0
        self.data = self._mujoco.MjData(self.model)
        self._model_names = self._utils.MujocoModelNames(self.model)
        self.model.vis.global_.offwidth = max(self.width, self._o2o_image_size)
        self.model.vis.global_.offheight = max(self.height, self._o2o_image_size)
        self._env_setup(initial_qpos=self.initial_qpos)
        self.initial_time = self.data.time
        self.initial_qpos = np.copy(self.data.qpos)
        self.initial_qvel = np.copy(self.data.qvel)

    def __init__(self, image_size: int, multisampling: bool, camera_rig: cams.Rig, **kwargs) -> None:
        # Read by _initialize_simulation, which the stock __init__ calls.
        self._o2o_rig = camera_rig
        self._o2o_image_size = image_size
        self._o2o_multisampling = multisampling
        stock_env.__init__(self, **kwargs)

    attrs = {"__init__": __init__, "_initialize_simulation": _initialize_simulation}
    return type(f"Rigged{stock_env.__name__}", (stock_env,), attrs)


_RIGGED = {name: _with_camera_rig(spec.stock_env) for name, spec in TASKS.items()}


class O2OFetchEnv(gym.Env):
    """A Fetch task with the ``global`` / ``wrist`` / ``goal`` cameras; see the module docstring."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": RENDER_FPS}

    def __init__(
        self,
        task: str = "reach",
        cameras: Sequence[str] = cams.CAMERA_NAMES,
        image_size: int = 100,
        multisampling: bool = False,
        obs_type: str = "pixels_agent_pos",
        render_mode: str | None = "rgb_array",
        camera_rig: str = cams.DEFAULT_RIG,
    ):
        self.task_spec = check_task(task)
        self.task_name = task
        self.cameras = check_cameras(cameras)
        if image_size < MIN_IMAGE_SIZE:
            raise ValueError(
                f"image_size={image_size} is too small: use at least {MIN_IMAGE_SIZE} (default 100)"
            )
        if obs_type not in OBS_TYPES:
            raise ValueError(f"unknown obs_type {obs_type!r}: choose one of {', '.join(OBS_TYPES)}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode={render_mode!r} is not supported: use 'rgb_array' (headless)")
        self.rig = cams.check_rig(camera_rig)
        self.image_size = image_size
        self.multisampling = multisampling
        self.obs_type = obs_type
        self.render_mode = render_mode
        # LeRobot's eval reads these (vector envs call them on the workers).
        self.task = task
        self.task_description = self.task_spec.description

        self.sim = _RIGGED[task](image_size=image_size, multisampling=multisampling, camera_rig=self.rig)
        self._renderer: SharedContextRenderer | None = None  # made lazily: no GL context before a fork
        self._camera_ids = {c: cams.camera_id(self.sim.model, c) for c in cams.CAMERA_NAMES}

        agent_pos = spaces.Box(-np.inf, np.inf, (10,), dtype=np.float32)
        env_state_dim = len(self.task_spec.environment_state_names)
        env_state = spaces.Box(-np.inf, np.inf, (env_state_dim,), dtype=np.float32)
        if obs_type == "state":
            self.observation_space = spaces.Dict({"agent_pos": agent_pos, "environment_state": env_state})
        else:
            image = spaces.Box(0, 255, (image_size, image_size, 3), dtype=np.uint8)
            pixels = spaces.Dict({c: image for c in self.cameras})
            obs_space = {"pixels": pixels, "agent_pos": agent_pos}
            if obs_type == "pixels_agent_pos_env_state":
                obs_space["environment_state"] = env_state
            self.observation_space = spaces.Dict(obs_space)
        self.action_space = spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
        self.state: FetchState | None = None

    # -- gymnasium API ------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        goal_obs, _ = self.sim.reset(seed=seed)
        self._move_goal_marker_and_camera()
        self.state = FetchState.from_goal_obs(goal_obs)
        info = self._info(bool(self.sim._is_success(goal_obs["achieved_goal"], self.sim.goal)))
        return self._observation(), info

    def step(self, action: np.ndarray):
        action = np.asarray(action, dtype=np.float32)
        if action.shape != (4,):
            raise ValueError(f"action must have shape (4,) [dx, dy, dz, gripper], got {action.shape}")
        goal_obs, reward, terminated, truncated, stock_info = self.sim.step(action)
        self.state = FetchState.from_goal_obs(goal_obs)
        info = self._info(bool(stock_info["is_success"]))
        return self._observation(), float(reward), bool(terminated), bool(truncated), info

    # MuJoCo's whole integration state: time, qpos, qvel, actuators, warm start, controls, mocap targets
    _PHYSICS = mujoco.mjtState.mjSTATE_INTEGRATION

    def snapshot(self) -> dict[str, np.ndarray]:
        """The episode in progress (physics and goal), for a checkpoint taken mid-episode: :meth:`restore`
        continues it exactly."""
        model, data = self.sim.model, self.sim.data
        physics = np.empty(mujoco.mj_stateSize(model, self._PHYSICS))
        mujoco.mj_getState(model, data, physics, self._PHYSICS)
        return {"physics": physics, "goal": self.sim.goal.copy()}

    def restore(self, snapshot: dict[str, np.ndarray]) -> dict[str, Any]:
        """Back to a :meth:`snapshot`; returns the observation there."""
        mujoco.mj_setState(self.sim.model, self.sim.data, snapshot["physics"], self._PHYSICS)
        self.sim.goal = np.asarray(snapshot["goal"]).copy()
        self._move_goal_marker_and_camera()  # (runs mj_forward: positions and contacts as after the step)
        self.state = FetchState.from_goal_obs(self.sim._get_obs())
        return self._observation()

    def with_goal(
        self, snapshots: list[dict[str, np.ndarray]], goal: np.ndarray | None = None
    ) -> tuple[list[dict[str, Any]], np.ndarray]:
        """An episode seen with another goal: the observations at its :meth:`snapshot` s (in order)
        re-rendered with the goal at ``goal`` (None: where the episode's last snapshot has the block, HER's
        "final" goal), marker, disc and goal camera moved with it, and the reward of each step toward it
        (``len(snapshots) - 1`` of them). Leaves the env at the last snapshot with that goal."""
        if goal is None:
            self.restore(snapshots[-1])
            goal = self.state.achieved_goal
        observations, achieved = [], []
        for snapshot in snapshots:
            observations.append(self.restore({**snapshot, "goal": goal}))
            achieved.append(self.state.achieved_goal)
        goals = np.broadcast_to(goal, (len(snapshots) - 1, 3))
        return observations, self.compute_reward(np.stack(achieved[1:]), goals)

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        """The stock env's sparse reward for (batches of) goals: 0 within the success distance, -1 beyond
        (what hindsight relabelling recomputes)."""
        return np.asarray(self.sim.compute_reward(achieved_goal, desired_goal, {}), dtype=np.float32)

    def render(self) -> np.ndarray:
        """The global view (what LeRobot's eval writes to videos), whatever cameras are observed."""
        return self.render_camera("global")

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()  # avoids an EGLError message at interpreter exit
            self._renderer = None
        self.sim.close()

    # -- rendering ----------------------------------------------------------------------------------
    def refresh_kinematics(self) -> None:
        """Body, site and camera poses for the current joint positions (cheap). After ``mj_step`` they are
        those of the last substep's start; rendering refreshes them, so the wrist camera and the bodies are
        drawn where they are. The next step's mocap set-up reads them too (gymnasium-robotics'
        ``reset_mocap2body_xpos``), so an env that renders moves differently from one
        that does not (a PickAndPlace demo's block strays by up to 2 cm): a replay of a recorded
        (rendered) episode calls this after every step."""
        mujoco.mj_kinematics(self.sim.model, self.sim.data)
        mujoco.mj_camlight(self.sim.model, self.sim.data)

    def render_camera(self, camera: str) -> np.ndarray:
        """Render one camera (any of the three, observed or not) as uint8 (H, W, 3)."""
        if self._renderer is None:
            # (freed at exit even if close() is never called: lerobot_o2o/envs/rendering.py)
            self._renderer = SharedContextRenderer(self.sim.model, self.image_size, self.image_size)
        self.refresh_kinematics()
        self._renderer.update_scene(self.sim.data, camera=self._camera_ids[camera])
        return self._renderer.render()

    def _observation(self) -> dict[str, Any]:
        if self.obs_type == "state":
            return {"agent_pos": self.state.agent_pos, "environment_state": self.state.environment_state}
        obs = {"pixels": {c: self.render_camera(c) for c in self.cameras}, "agent_pos": self.state.agent_pos}
        if self.obs_type == "pixels_agent_pos_env_state":
            obs["environment_state"] = self.state.environment_state
        return obs

    def _move_goal_marker_and_camera(self) -> None:
        # The stock env moves the goal marker only in _render_callback (which also runs mj_forward).
        cams.aim_goal_camera(self.sim.model, self.sim.goal)
        cams.place_goal_disc(self.sim.model, self.sim.goal)
        self.sim._render_callback()

    def _info(self, is_success: bool) -> dict[str, Any]:
        return {"is_success": is_success, **self.state.as_info()}
