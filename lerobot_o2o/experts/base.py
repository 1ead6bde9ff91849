"""The interface every scripted controller implements, plus small helpers they share."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from lerobot_o2o.envs.state import FetchState

# One unit of a displacement action moves the gripper's mocap target this far (gymnasium-robotics Fetch).
METRES_PER_ACTION_UNIT = 0.05
GRIPPER_OPEN = 1.0
GRIPPER_CLOSE = -1.0


class Expert(ABC):
    """A state-based controller for one Fetch task.

    ``act`` maps the named simulator state to a float32 action ``[dx, dy, dz, gripper]`` in ``[-1, 1]``
    (0.05 m per unit of displacement; gripper +1 opens, -1 closes). ``reset`` is called at every episode start.
    """

    def reset(self) -> None:  # noqa: B027  (stateless experts need nothing; stateful ones override)
        """Forget any per-episode memory."""

    @abstractmethod
    def act(self, state: FetchState) -> np.ndarray: ...


def move_towards(
    current: np.ndarray, target: np.ndarray, gripper: float, gain: float, max_speed: float = 1.0
) -> np.ndarray:
    """A proportional step from ``current`` towards ``target`` (world xyz), as a clipped float32 action."""
    delta = gain * (np.asarray(target, dtype=np.float64) - current) / METRES_PER_ACTION_UNIT
    action = np.append(np.clip(delta, -max_speed, max_speed), gripper)
    return np.clip(action, -1.0, 1.0).astype(np.float32)


def hold(gripper: float) -> np.ndarray:
    """No displacement, gripper commanded as given."""
    return np.array([0.0, 0.0, 0.0, gripper], dtype=np.float32)


def fly_to(
    grip: np.ndarray,
    target: np.ndarray,
    block: np.ndarray,
    clearance_radius: float,
    gripper: float,
    gain: float,
) -> np.ndarray:
    """Move towards ``target`` (a point above the block's height); when low and within ``clearance_radius``
    of the block (xy), rise straight up first, so the fingers do not sweep the block away."""
    if grip[2] < target[2] - 0.01 and np.linalg.norm((grip - block)[:2]) < clearance_radius:
        target = np.array([grip[0], grip[1], target[2]])
    return move_towards(grip, target, gripper, gain)
