"""HER ("future") on LeRobot's replay buffers, which keep transitions in arrival order but no episodes.

An episode is recovered from the flags: it runs up to the next transition marked ``done`` (a dataset
episode's last frame, in LeRobot's conversion) or ``truncated`` (an online time limit; one actor streams
whole episodes, so they arrive contiguous), or to the newest transition for the episode still running.
A relabelled sample takes as its goal the goal achieved at a uniformly drawn later observation of its
episode (its own next observation included), in both its observation and next observation, and the reward
the env's ``compute_reward`` gives its next observation for that goal: ``lerobot-o2o-train``'s
``Hindsight``, on LeRobot's tensors. Buffers must not have wrapped (capacities >= what they hold: the
policy config checks ``online_buffer_capacity >= online_steps``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from lerobot_o2o.envs.state import BLOCK_COLUMNS, GOAL_COLUMNS, GRIPPER_COLUMNS

ENV_STATE, AGENT_POS = "observation.environment_state", "observation.state"


@dataclass(frozen=True)
class LeRobotHindsight:
    ratio: float  # share of each batch relabelled (her_ratio)
    achieved_key: str  # where the achieved goal is: the block (environment_state) or the gripper (state)
    reward: Callable[[np.ndarray, np.ndarray], np.ndarray]  # the env's compute_reward(achieved, goal)

    @classmethod
    def for_policy(cls, config, task: str) -> LeRobotHindsight:
        from lerobot_o2o.envs import O2OFetchEnv

        key = ENV_STATE if config.achieved_goal == "block" else AGENT_POS
        return cls(config.her_ratio, key, O2OFetchEnv(task, obs_type="state").compute_reward)

    def achieved(self, state: dict[str, torch.Tensor]) -> torch.Tensor:
        columns = BLOCK_COLUMNS if self.achieved_key == ENV_STATE else GRIPPER_COLUMNS
        return state[self.achieved_key][:, columns]

    def relabel(
        self, buffer, batch: dict, idx: torch.Tensor, generator: torch.Generator | None = None
    ) -> dict:
        """``batch`` (drawn at ``idx`` by :func:`sample`) with ``ratio`` of it relabelled, in place."""
        chosen = torch.rand(len(idx), generator=generator) < self.ratio
        last = episode_last(buffer, idx) - (1 if buffer.optimize_memory else 0)  # the last with a next obs
        chosen &= last >= idx
        if not chosen.any():
            return batch
        i, end = idx[chosen], last[chosen]
        future = i + (torch.rand(len(i), generator=generator) * (end - i + 1)).long().clamp(max=end - i)
        goal = self.achieved(next_states(buffer, future))
        for part in ("state", "next_state"):
            env_state = batch[part][ENV_STATE].clone()
            env_state[chosen, GOAL_COLUMNS] = goal
            batch[part][ENV_STATE] = env_state
        achieved = self.achieved({k: v[chosen] for k, v in batch["next_state"].items()})
        reward = batch["reward"].clone()
        reward[chosen] = torch.as_tensor(self.reward(achieved.numpy(), goal.numpy()), dtype=reward.dtype)
        batch["reward"] = reward
        return batch


def sample(buffer, n: int, generator: torch.Generator | None = None) -> tuple[dict, torch.Tensor]:
    """LeRobot's ``ReplayBuffer.sample`` (without DrQ), returning the indices drawn too."""
    size = len(buffer)
    high = size - 1 if buffer.optimize_memory and size < buffer.capacity else size  # (the newest has no next)
    idx = torch.randint(0, max(high, 1), (min(n, size),), generator=generator)
    batch = {
        "state": {k: v[idx].to(buffer.device) for k, v in buffer.states.items()},
        "action": buffer.actions[idx].to(buffer.device),
        "reward": buffer.rewards[idx].to(buffer.device),
        "next_state": {k: v.to(buffer.device) for k, v in next_states(buffer, idx).items()},
        "done": buffer.dones[idx].to(buffer.device).float(),
        "truncated": buffer.truncateds[idx].to(buffer.device).float(),
    }
    return batch, idx


def next_states(buffer, idx: torch.Tensor) -> dict[str, torch.Tensor]:
    if buffer.optimize_memory:  # (the next transition's observation)
        return {k: v[(idx + 1) % buffer.capacity] for k, v in buffer.states.items()}
    return {k: v[idx] for k, v in buffer.next_states.items()}


def episode_last(buffer, idx: torch.Tensor) -> torch.Tensor:
    """The index of the last transition of each ``idx``'s episode (the newest for the running one)."""
    size = len(buffer)
    flagged = torch.nonzero(buffer.dones[:size] | buffer.truncateds[:size]).squeeze(1)
    ends = torch.cat([flagged, torch.tensor([size - 1])])  # (the newest ends the running episode)
    return ends[torch.searchsorted(ends, idx)]
