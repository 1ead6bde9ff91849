"""The linear probe behind benchmarks/encoder_probe.py: what it recovers, what it refuses, what it targets."""

import numpy as np
import pytest

from lerobot_o2o.encoders.probe import TARGETS, linear_probe, probe_targets, r2_score, select_alpha


def test_targets_are_read_from_the_dataset_columns_and_include_the_goal_seen_from_the_gripper():
    state = np.array([[1.0, 2.0, 3.0, 0.01, 0.02, 0, 0, 0, 0, 0]])
    environment_state = np.array([[0.0, 0.0, 0.0, 1.5, 2.5, 3.5]])
    targets = probe_targets(state, environment_state)
    assert set(targets) == set(TARGETS)
    np.testing.assert_allclose(targets["gripper_pos"], [[1.0, 2.0, 3.0]])
    np.testing.assert_allclose(targets["goal_pos"], [[1.5, 2.5, 3.5]])
    np.testing.assert_allclose(targets["finger_width"], [[0.03]])
    np.testing.assert_allclose(targets["goal_from_gripper"], [[0.5, 0.5, 0.5]])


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


def test_a_constant_target_has_no_r2_and_one_episode_cannot_select_alpha():
    assert r2_score(np.ones((5, 3)), np.zeros((5, 3))) is None
    with pytest.raises(ValueError, match="needs >= 2 episodes"):
        select_alpha(np.zeros((4, 2)), np.zeros((4, 1)), np.zeros(4))


def test_a_fitting_set_of_one_episode_is_bad_input_with_the_fix():
    from lerobot_o2o.errors import ConfigError

    with pytest.raises(ConfigError, match=r"found 1: fit the probe on a dataset of 2 or more episodes"):
        select_alpha(np.zeros((4, 2)), np.zeros((4, 1)), np.zeros(4))
