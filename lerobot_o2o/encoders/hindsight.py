"""Hindsight position labels from proprioception, actions and reward alone, for label-free encoder pretraining.

A robot knows its gripper's position (``observation.state[:3]``), its fingers' opening, what it commanded,
and, in a recorded episode, when the reward said the task was done. Two positions follow from them:

- **the goal** (``hindsight_goals``): where the gripper was when the reward said success. In Reach the
  gripper is on the goal (within the 5 cm success radius; an expert ends on it); in PickAndPlace it holds the
  block at the goal; in Push it stays behind the block it pushed there. Averaged over an episode's successful
  frames, it labels every frame of the episode. Episodes that never succeed get no label.
- **the block** (``hindsight_blocks``): where the gripper was when its fingers closed on something and
  stayed apart. Until that grasp the block rests where the close was commanded; while it is held, it is
  where the gripper is. Episodes without a grasp (Push, most non-expert ones) get no label.
"""

from __future__ import annotations

import numpy as np

SUCCESS_REWARD = -0.5  # Fetch's sparse reward is 0 at the goal and -1 elsewhere: success is reward > this
# The fingers' summed opening when they hold something: Fetch's open to 0.1 m and close to ~0 on nothing, and
# its 5 cm block keeps them at ~0.048 while they squeeze it.
HELD_OPENING = (0.02, 0.09)
STILL_OPENING = 0.002  # m per step: fingers that squeeze an object have stopped closing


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


def hindsight_blocks(
    gripper: np.ndarray, fingers: np.ndarray, action: np.ndarray, episode_index: np.ndarray
) -> np.ndarray:
    """``(N, 6)`` float32 per frame: the block's xyz as the gripper's grasp tells it, then that minus the
    frame's gripper xyz; NaN rows where no grasp tells it (episodes without one, and frames after the grasp
    once the fingers let go).

    ``fingers`` ``(N, 2)``: the two finger joints (``observation.state[:, 3:5]``); ``action`` ``(N, 4)``:
    the recorded action, whose last entry closes the fingers when negative. The grasp is the episode's first
    frame at which the fingers, closing since the previous step, have stopped within ``HELD_OPENING``. The
    frames before it get the gripper's position where that close was commanded (the block rests there); the
    frames it is held get the gripper's own position.
    """
    gripper = np.asarray(gripper, np.float64).reshape(len(gripper), 3)
    opening = np.asarray(fingers, np.float64).reshape(len(gripper), 2).sum(1)
    close = np.asarray(action, np.float64).reshape(len(gripper), -1)[:, -1] < 0
    episode_index = np.asarray(episode_index).reshape(len(gripper))
    targets = np.full((len(gripper), 6), np.nan)
    for episode in np.unique(episode_index):
        frames = np.flatnonzero(episode_index == episode)
        width, position = opening[frames], gripper[frames]
        closing = np.r_[False, close[frames][:-1]]  # the step into this frame commanded a close
        still = np.abs(np.diff(width, prepend=width[0])) < STILL_OPENING
        held = closing & still & (width > HELD_OPENING[0]) & (width < HELD_OPENING[1])
        if not held.any():
            continue
        grasp = int(np.argmax(held))
        commanded = grasp
        while commanded > 0 and closing[commanded]:
            commanded -= 1  # back to the frame at which this close began: the block rests under it
        block = np.full((len(frames), 3), np.nan)
        block[:grasp] = position[commanded]
        release = grasp + int(np.argmin(held[grasp:])) if not held[grasp:].all() else len(frames)
        block[grasp:release] = position[grasp:release]
        targets[frames, :3] = block
        targets[frames, 3:] = block - position
    return targets.astype(np.float32)
