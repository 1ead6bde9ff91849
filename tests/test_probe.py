"""The linear (and MLP) probe behind benchmarks/encoder_probe.py: what it recovers, what it refuses, what it targets."""

import numpy as np
import pytest

from lerobot_o2o.encoders.probe import (
    TARGETS,
    linear_probe,
    mlp_probe,
    near_block_split,
    probe_targets,
    r2_score,
    rmse_of,
    select_alpha,
)


def test_targets_are_read_from_the_dataset_columns_and_include_the_goal_seen_from_the_gripper():
    state = np.array([[1.0, 2.0, 3.0, 0.01, 0.02, 0, 0, 0, 0, 0]])
    environment_state = np.array([[0.5, 1.0, 4.0, 1.5, 2.5, 3.5]])
    targets = probe_targets(state, environment_state)
    assert set(targets) == set(TARGETS)
    np.testing.assert_allclose(targets["gripper_pos"], [[1.0, 2.0, 3.0]])
    np.testing.assert_allclose(targets["goal_pos"], [[1.5, 2.5, 3.5]])
    np.testing.assert_allclose(targets["finger_width"], [[0.03]])
    np.testing.assert_allclose(targets["goal_from_gripper"], [[0.5, 0.5, 0.5]])
    np.testing.assert_allclose(targets["object_from_gripper"], [[-0.5, -1.0, 1.0]])


def test_a_linear_target_is_recovered_on_held_out_episodes_and_noise_is_not():
    rng = np.random.default_rng(0)
    x_train, x_test = rng.standard_normal((400, 16)), rng.standard_normal((100, 16))
    weights = rng.standard_normal((16, 3))
    episodes = np.repeat(np.arange(20), 20)
    result = linear_probe(
        x_train,
        {"linear": x_train @ weights, "noise": rng.standard_normal((400, 3))},
        episodes,
        x_test,
        {"linear": x_test @ weights, "noise": rng.standard_normal((100, 3))},
    )
    assert result["linear"]["r2"] > 0.99
    assert result["noise"]["r2"] < 0.05  # validation picks a strong ridge: no fit to the training noise
    # errors in the target's unit, per coordinate: ~0 where recovered, the spread (predicting the mean) where not
    assert max(result["linear"]["rmse"]) < 0.1 * min(result["linear"]["spread"])
    np.testing.assert_allclose(result["noise"]["rmse"], result["noise"]["spread"], rtol=0.1)


def test_the_mlp_probe_reads_a_position_a_linear_probe_cannot_with_the_same_results_layout():
    # a target that is the absolute value of a feature: no linear readout holds it, an MLP does
    rng = np.random.default_rng(0)
    x_train, x_test = rng.standard_normal((400, 4)), rng.standard_normal((200, 4))
    episodes = np.repeat(np.arange(20), 20)
    targets = ({"abs": np.abs(x_train[:, :2])}, {"abs": np.abs(x_test[:, :2])})
    near = {"abs": {"near": x_test[:, 0] > 0, "elsewhere": x_test[:, 0] <= 0}}
    linear = linear_probe(x_train, targets[0], episodes, x_test, targets[1], splits=near)
    mlp = mlp_probe(x_train, targets[0], episodes, x_test, targets[1], splits=near, hidden=32, epochs=300)
    assert linear["abs"]["r2"] < 0.1 and mlp["abs"]["r2"] > 0.8
    assert set(mlp["abs"]) == set(linear["abs"]) - {"alpha"} | {"epochs"}
    assert mlp["abs"]["split"]["near"]["frames"] + mlp["abs"]["split"]["elsewhere"]["frames"] == 200


def test_a_constant_target_has_no_r2_and_one_episode_cannot_select_alpha():
    assert r2_score(np.ones((5, 3)), np.zeros((5, 3))) is None
    with pytest.raises(ValueError, match="needs >= 2 episodes"):
        select_alpha(np.zeros((4, 2)), np.zeros((4, 1)), np.zeros(4))


def test_a_fitting_set_of_one_episode_is_bad_input_with_the_fix():
    from lerobot_o2o.errors import ConfigError

    with pytest.raises(ConfigError, match=r"found 1: fit the probe on a dataset of 2 or more episodes"):
        select_alpha(np.zeros((4, 2)), np.zeros((4, 1)), np.zeros(4))


def test_block_from_gripper_errors_are_split_at_10_cm_from_the_block():
    # gripper at the origin; the block 5 cm away in the first 4 frames, 30 cm away in the last 6
    state = np.zeros((10, 10))
    environment_state = np.zeros((10, 6))
    environment_state[:4, 0] = 0.05
    environment_state[4:, 1] = 0.30
    environment_state[4, 1] = 0.10  # exactly 10 cm counts as elsewhere
    masks = near_block_split(state, environment_state)
    np.testing.assert_array_equal(masks["near"], [True] * 4 + [False] * 6)
    np.testing.assert_array_equal(masks["elsewhere"], ~masks["near"])

    error = np.zeros((10, 3))
    error[:4] = [0.03, 0.0, 0.04]  # 5 cm off near the block
    error[4:, 2] = 0.01  # 1 cm off elsewhere
    near, far = rmse_of(error[masks["near"]]), rmse_of(error[masks["elsewhere"]])
    np.testing.assert_allclose(near["rmse"], [0.03, 0.0, 0.04])
    assert near["rmse_euclidean"] == pytest.approx(0.05) and near["frames"] == 4
    np.testing.assert_allclose(far["rmse"], [0.0, 0.0, 0.01])
    assert far["rmse_euclidean"] == pytest.approx(0.01) and far["frames"] == 6
    assert rmse_of(np.zeros((0, 3))) == {"rmse": None, "rmse_euclidean": None, "frames": 0}

    # through linear_probe: a perfectly linear target has ~0 error in both subsets, each counted
    rng = np.random.default_rng(0)
    x_train, x_test = rng.standard_normal((200, 8)), rng.standard_normal((10, 8))
    weights = rng.standard_normal((8, 3))
    result = linear_probe(
        x_train,
        {"object_from_gripper": x_train @ weights},
        np.repeat(np.arange(10), 20),
        x_test,
        {"object_from_gripper": x_test @ weights},
        splits={"object_from_gripper": masks},
    )
    split = result["object_from_gripper"]["split"]
    assert (split["near"]["frames"], split["elsewhere"]["frames"]) == (4, 6)
    assert max(split["near"]["rmse_euclidean"], split["elsewhere"]["rmse_euclidean"]) < 1e-2
    assert result["object_from_gripper"]["rmse_euclidean"] < 1e-2
