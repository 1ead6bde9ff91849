"""The full simulator state of a Fetch task, named.

Experts, probes and debugging read this; the policy never does (its observation is pixels + ``agent_pos``).
Built from gymnasium-robotics' goal-env observation dict, whose flat ``observation`` vector is
``[grip_pos(3), object_pos(3), object_rel_pos(3), gripper_state(2), object_rot(3), object_velp(3),
object_velr(3), grip_velp(3), gripper_vel(2)]`` for object tasks and ``[grip_pos(3), gripper_state(2),
grip_velp(3), gripper_vel(2)]`` for Reach (velocities are already multiplied by the step time dt).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FetchState:
    gripper_pos: np.ndarray  # (3,) world xyz of the grip site between the fingers, metres
    finger_pos: np.ndarray  # (2,) the two finger joint positions, metres (~0.0 closed, ~0.05 each fully open)
    gripper_vel: np.ndarray  # (3,) grip site linear displacement per env step (velocity * dt), metres
    finger_vel: np.ndarray  # (2,) finger joint displacement per env step, metres
    goal_pos: np.ndarray  # (3,) desired goal xyz
    object_pos: np.ndarray | None  # (3,) block xyz, None for Reach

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
    def environment_state(self) -> np.ndarray:
        """What the state-observation mode adds to ``agent_pos``: block xyz (zeros for Reach), goal xyz. (6,)"""
        block = self.object_pos if self.object_pos is not None else np.zeros(3)
        return np.concatenate([block, self.goal_pos]).astype(np.float32)

    @classmethod
    def from_goal_obs(cls, obs: dict[str, np.ndarray]) -> FetchState:
        """Parse gymnasium-robotics' ``{"observation", "achieved_goal", "desired_goal"}`` dict."""
        o = np.asarray(obs["observation"], dtype=np.float64)
        goal = np.asarray(obs["desired_goal"], dtype=np.float64).copy()
        if o.shape == (10,):  # Reach: no object
            return cls(o[0:3].copy(), o[3:5].copy(), o[5:8].copy(), o[8:10].copy(), goal, None)
        if o.shape == (25,):
            return cls(o[0:3].copy(), o[9:11].copy(), o[20:23].copy(), o[23:25].copy(), goal, o[3:6].copy())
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
