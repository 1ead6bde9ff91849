"""Hindsight position labels from proprioception, actions and reward (encoders/hindsight.py): on synthetic
episodes, and on the shipped demos against the simulator's positions, which the labels never read."""

from pathlib import Path

import numpy as np
import pytest

DATASETS = Path(__file__).resolve().parents[1] / "datasets"


def _shipped_table(name: str):
    """A shipped dataset's frame table (datasets/<name>/data), without decoding its images."""
    import pandas as pd

    return pd.concat([pd.read_parquet(f) for f in sorted((DATASETS / name / "data").glob("*/*.parquet"))])


def test_hindsight_goals_label_each_episode_with_where_its_gripper_was_at_success():
    from lerobot_o2o.encoders.hindsight import hindsight_goals

    gripper = np.arange(24, dtype=np.float32).reshape(8, 3)
    episode = np.array([0, 0, 0, 1, 1, 1, 2, 2])
    # next.reward: episode 0 succeeds on arriving at frames 1 and 2; episode 1 only on its last step, which
    # reaches no recorded frame (and must not leak into episode 2's first frame); episode 2 never.
    reward = np.array([0, 0, -1, -1, -1, 0, -1, -1], dtype=np.float32)[:, None]
    targets = hindsight_goals(gripper, reward, episode)
    goal = gripper[1:3].mean(0)
    np.testing.assert_allclose(targets[:3, :3], np.tile(goal, (3, 1)))
    np.testing.assert_allclose(targets[:3, 3:], goal - gripper[:3])
    assert np.isnan(targets[3:]).all()


@pytest.mark.parametrize(("name", "tolerance_cm"), [("reach_expert", 2.5), ("pick_and_place_expert", 1.5)])
def test_hindsight_goals_of_the_shipped_demos_are_their_true_goals(name, tolerance_cm):
    from lerobot_o2o.encoders.hindsight import hindsight_goals

    table = _shipped_table(name)
    state = np.stack(table["observation.state"].to_numpy())
    targets = hindsight_goals(state[:, :3], np.stack(table["next.reward"].to_numpy()), table["episode_index"])
    true_goal = np.stack(table["observation.environment_state"].to_numpy())[:, 3:6]  # checked against only
    assert not np.isnan(targets).any()  # every demo succeeds
    assert np.linalg.norm(targets[:, :3] - true_goal, axis=1).max() < tolerance_cm / 100


def test_hindsight_blocks_follow_the_grasp_and_stop_when_the_fingers_let_go():
    from lerobot_o2o.encoders.hindsight import hindsight_blocks

    gripper = np.arange(21, dtype=np.float32).reshape(7, 3)
    # Summed opening per frame: open, closing, squeezing the block at 0.048 twice, then released (open again).
    opening = np.array([0.1, 0.1, 0.07, 0.048, 0.048, 0.09, 0.1])
    fingers = np.stack([opening / 2, opening / 2], axis=1)
    action = np.zeros((7, 4), np.float32)
    action[1:4, 3] = -1.0  # close from frame 1 (so frames 2-4 follow a close), open again from frame 4
    targets = hindsight_blocks(gripper, fingers, action, np.zeros(7))
    # The grasp is frame 4 (the opening stopped at frame 3 -> 4); the close began at frame 1: the block rests
    # under the gripper's position there until the grasp, then moves with it while the fingers hold it.
    np.testing.assert_allclose(targets[:4, :3], np.tile(gripper[1], (4, 1)))
    np.testing.assert_allclose(targets[4, :3], gripper[4])
    np.testing.assert_allclose(targets[:5, 3:], targets[:5, :3] - gripper[:5])
    assert np.isnan(targets[5:]).all()
    never_closed = hindsight_blocks(gripper, fingers, np.zeros((7, 4)), np.zeros(7))
    assert np.isnan(never_closed).all()


def test_hindsight_blocks_of_the_shipped_demos_are_their_true_blocks():
    from lerobot_o2o.encoders.hindsight import hindsight_blocks

    def labels(name):
        table = _shipped_table(name)
        state = np.stack(table["observation.state"].to_numpy())
        action = np.stack(table["action"].to_numpy())
        block = np.stack(table["observation.environment_state"].to_numpy())[:, :3]  # checked against only
        return hindsight_blocks(state[:, :3], state[:, 3:5], action, table["episode_index"]), block

    targets, block = labels("pick_and_place_expert")
    labelled = ~np.isnan(targets).any(1)
    assert labelled.mean() > 0.9
    assert np.linalg.norm(targets[labelled, :3] - block[labelled], axis=1).mean() < 0.01
    assert np.isnan(labels("push_expert")[0]).all()  # pushing never grasps
