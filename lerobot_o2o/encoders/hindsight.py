"""Hindsight goal labels from proprioception and reward alone: where the gripper was when the task said success.

A robot knows its gripper's position (``observation.state[:3]``) and, in a recorded episode, when the reward
said the task was done. In Reach the goal is where the gripper is at success (within the 5 cm success radius;
an expert ends on it); in PickAndPlace the gripper holds the block at the goal; in Push it stays behind the
block it pushed there. Averaged over an episode's successful frames, that position labels every frame of the
episode with its goal, without the simulator's goal. Episodes that never succeed get no label.
"""

from __future__ import annotations

import numpy as np

SUCCESS_REWARD = -0.5  # Fetch's sparse reward is 0 at the goal and -1 elsewhere: success is reward > this


def hindsight_goals(gripper: np.ndarray, reward: np.ndarray, episode_index: np.ndarray) -> np.ndarray:
    """``(N, 6)`` float32 per frame: its episode's hindsight goal xyz, then that goal minus the frame's gripper
    xyz (what a policy that knows its gripper still needs); NaN rows for the frames of episodes without one.

    ``gripper`` ``(N, 3)``: each frame's gripper xyz; ``reward`` ``(N,)`` or ``(N, 1)``: LeRobot's
    ``next.reward``, the reward on arriving at the next frame of the same episode. A success on an episode's
    last step reaches no recorded frame, so it labels nothing.
    """
    gripper = np.asarray(gripper, np.float64).reshape(len(gripper), 3)
    reward = np.asarray(reward, np.float64).reshape(len(gripper))
    episode_index = np.asarray(episode_index).reshape(len(gripper))
    # Frame t + 1 is a success frame when the step into it was rewarded as success within one episode.
    arrived = np.zeros(len(gripper), dtype=bool)
    arrived[1:] = (reward[:-1] > SUCCESS_REWARD) & (episode_index[1:] == episode_index[:-1])
    targets = np.full((len(gripper), 6), np.nan)
    for episode in np.unique(episode_index):
        frames = episode_index == episode
        successes = frames & arrived
        if successes.any():
            goal = gripper[successes].mean(0)
            targets[frames, :3] = goal
            targets[frames, 3:] = goal - gripper[frames]
    return targets.astype(np.float32)
