"""The full simulator state of a Fetch task, named.

Experts, probes, stage metrics and the state-observation mode read this (a pixel policy's observation is
pixels + ``agent_pos``). Built from gymnasium-robotics' goal-env observation dict, whose flat ``observation`` vector is
``[grip_pos(3), object_pos(3), object_rel_pos(3), gripper_state(2), object_rot(3), object_velp(3),
object_velr(3), grip_velp(3), gripper_vel(2)]`` for object tasks and ``[grip_pos(3), gripper_state(2),
grip_velp(3), gripper_vel(2)]`` for Reach (velocities are already multiplied by the step time dt).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Names of ``FetchState.environment_state``'s entries (dataset feature names).
POSITION_NAMES = ["block_x", "block_y", "block_z", "goal_x", "goal_y", "goal_z"]
BLOCK_MOTION_NAMES = ["block_rx", "block_ry", "block_rz", "block_dx", "block_dy", "block_dz"]
BLOCK_MOTION_NAMES += ["block_drx", "block_dry", "block_drz"]


# Where the positions are: columns of agent_pos (observation.state) and environment_state.
GRIPPER_COLUMNS = slice(0, 3)  # gripper xyz in agent_pos
BLOCK_COLUMNS = slice(0, 3)  # block xyz in environment_state (zeros on Reach)
GOAL_COLUMNS = slice(3, 6)  # goal xyz in environment_state


def environment_state_names(has_object: bool) -> list[str]:
    """What ``FetchState.environment_state`` holds on a task with (Push, PickAndPlace) or without a block."""
    return POSITION_NAMES + (BLOCK_MOTION_NAMES if has_object else [])


@dataclass(frozen=True)
class FetchState:
    gripper_pos: np.ndarray  # (3,) world xyz of the grip site between the fingers, metres
    finger_pos: np.ndarray  # (2,) the two finger joint positions, metres (~0.0 closed, ~0.05 each fully open)
    gripper_vel: np.ndarray  # (3,) grip site linear displacement per env step (velocity * dt), metres
    finger_vel: np.ndarray  # (2,) finger joint displacement per env step, metres
    goal_pos: np.ndarray  # (3,) desired goal xyz
    object_pos: np.ndarray | None  # (3,) block xyz, None for Reach
    # The block's motion, as gymnasium-robotics observes it (None for Reach): rotation (Euler xyz, radians),
    # linear displacement per env step (world frame, not relative to the gripper) and angular
    # displacement per env step.
    object_rot: np.ndarray | None = None
    object_velp: np.ndarray | None = None
    object_velr: np.ndarray | None = None

    @property
    def finger_width(self) -> float:
        """Opening between the fingers (sum of both joints), metres."""
        return float(self.finger_pos.sum())

    @property
    def has_object(self) -> bool:
        return self.object_pos is not None

    @property
    def agent_pos(self) -> np.ndarray:
        """Robot proprioception only (never goal or object): gripper xyz, fingers, their velocities. (10,)"""
        return np.concatenate([self.gripper_pos, self.finger_pos, self.gripper_vel, self.finger_vel]).astype(
            np.float32
        )

    @property
    def achieved_goal(self) -> np.ndarray:
        """What the goal is compared with (gymnasium-robotics' ``achieved_goal``): the block, or the gripper
        on Reach. (3,)"""
        return self.object_pos if self.object_pos is not None else self.gripper_pos

    @property
    def environment_state(self) -> np.ndarray:
        """What the state-observation mode adds to ``agent_pos``: block xyz (zeros for Reach) and goal xyz,
        then, on the block tasks, the block's rotation, linear and angular velocity (the rest of
        gymnasium-robotics' Fetch observation). (6,) on Reach, (15,) on Push and PickAndPlace."""
        if self.object_pos is None:
            return np.concatenate([np.zeros(3), self.goal_pos]).astype(np.float32)
        parts = [self.object_pos, self.goal_pos, self.object_rot, self.object_velp, self.object_velr]
        return np.concatenate(parts).astype(np.float32)

    @classmethod
    def from_goal_obs(cls, obs: dict[str, np.ndarray]) -> FetchState:
        """Parse gymnasium-robotics' ``{"observation", "achieved_goal", "desired_goal"}`` dict."""
        o = np.asarray(obs["observation"], dtype=np.float64)
        goal = np.asarray(obs["desired_goal"], dtype=np.float64).copy()
        if o.shape == (10,):  # Reach: no object
            return cls(o[0:3].copy(), o[3:5].copy(), o[5:8].copy(), o[8:10].copy(), goal, None)
        if o.shape == (25,):
            grip_velp = o[20:23].copy()
            return cls(
                o[0:3].copy(),
                o[9:11].copy(),
                grip_velp,
                o[23:25].copy(),
                goal,
                o[3:6].copy(),
                object_rot=o[11:14].copy(),
                object_velp=o[14:17] + grip_velp,  # the stock observation gives it relative to the gripper
                object_velr=o[17:20].copy(),
            )
        raise ValueError(f"expected a Fetch observation of shape (10,) or (25,), got {o.shape}")

    def as_info(self) -> dict[str, np.ndarray]:
        """Flat arrays for ``info`` (vector envs stack them per key)."""
        info = {
            "gripper_pos": self.gripper_pos.copy(),
            "finger_pos": self.finger_pos.copy(),
            "goal_pos": self.goal_pos.copy(),
        }
        # Reach has no block: zeros, so every task exposes the same keys and shapes (NaN would break
        # gymnasium's determinism check, which compares infos with ==).
        info["object_pos"] = self.object_pos.copy() if self.object_pos is not None else np.zeros(3)
        return info
