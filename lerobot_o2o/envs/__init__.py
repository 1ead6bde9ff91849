"""Three-camera Fetch tasks, registered as gym ids under ``lerobot_o2o/``.

The LeRobot ``--env.type=o2o_fetch`` config lives in :mod:`lerobot_o2o.envs.configs`; it is not imported
here because importing LeRobot costs ~5 s, which every env worker process would pay.
"""

import os

# Headless by default: MuJoCo picks its GL backend when it is first imported, and with MUJOCO_GL unset it
# tries glfw, which fails without a display. `MUJOCO_GL=osmesa` (or a display + glfw) still wins if set.
os.environ.setdefault("MUJOCO_GL", "egl")


from gymnasium.envs.registration import register, registry

from lerobot_o2o.envs import quiet  # noqa: F401  (before gymnasium-robotics is imported)
from lerobot_o2o.envs.cameras import CAMERA_NAMES
from lerobot_o2o.envs.fetch import MAX_EPISODE_STEPS, TASKS, O2OFetchEnv, check_cameras, check_task
from lerobot_o2o.envs.state import FetchState

GYM_NAMESPACE = "lerobot_o2o"


def gym_id(task: str) -> str:
    """``reach`` -> ``lerobot_o2o/FetchReach-v4`` (the stock id's name and version, our namespace)."""
    return f"{GYM_NAMESPACE}/{check_task(task).gym_name}-v4"


for _task in TASKS:
    if gym_id(_task) not in registry:
        register(
            id=gym_id(_task),
            entry_point="lerobot_o2o.envs.fetch:O2OFetchEnv",
            kwargs={"task": _task},
            max_episode_steps=MAX_EPISODE_STEPS,
        )

__all__ = [
    "CAMERA_NAMES",
    "GYM_NAMESPACE",
    "MAX_EPISODE_STEPS",
    "TASKS",
    "FetchState",
    "O2OFetchEnv",
    "check_cameras",
    "check_task",
    "gym_id",
]
