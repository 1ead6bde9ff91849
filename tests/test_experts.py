"""The scripted experts solve their tasks; the non-expert degrades them as calibrated; the registry validates."""

from __future__ import annotations

import gymnasium as gym
import gymnasium_robotics
import numpy as np
import pytest

from lerobot_o2o.envs.state import FetchState
from lerobot_o2o.experts import (
    NON_EXPERT_RANDOM_ACTION_PROB,
    TASKS,
    Expert,
    NonExpert,
    make_expert,
)

gym.register_envs(gymnasium_robotics)

STOCK_GYM_IDS = {"reach": "FetchReach-v4", "push": "FetchPush-v4", "pick_and_place": "FetchPickAndPlace-v4"}
TEST_SEEDS = range(20000, 20010)  # neither the tuning seeds (0..199) nor the benchmark's (10000..)


def rollout(env: gym.Env, expert: Expert, seed: int) -> tuple[bool, list[np.ndarray]]:
    """One 50-step episode; returns final-step success and the actions taken."""
    obs, _ = env.reset(seed=seed)
    expert.reset()
    actions, terminated, truncated, info = [], False, False, {}
    while not (terminated or truncated):
        action = expert.act(FetchState.from_goal_obs(obs))
        actions.append(action)
        obs, _, terminated, truncated, info = env.step(action)
    return bool(info["is_success"]), actions


@pytest.fixture(scope="module", params=TASKS)
def task_env(request):
    env = gym.make(STOCK_GYM_IDS[request.param])
    yield request.param, env
    env.close()


@pytest.mark.slow
def test_expert_succeeds_at_final_step_on_unseen_seeds(task_env):
    task, env = task_env
    expert = make_expert(task)
    successes = [rollout(env, expert, seed)[0] for seed in TEST_SEEDS]
    assert sum(successes) >= 9, f"{task} expert: {sum(successes)}/10 final-step successes"


def test_expert_actions_are_float32_4d_within_bounds(task_env):
    task, env = task_env
    for mode in ("expert", "non_expert"):
        _, actions = rollout(env, make_expert(task, mode, seed=1), seed=20000)
        for action in actions:
            assert action.dtype == np.float32 and action.shape == (4,)
            assert np.all(np.abs(action) <= 1.0)


@pytest.mark.slow
def test_non_expert_reach_success_is_degraded_to_a_loose_band():
    env = gym.make(STOCK_GYM_IDS["reach"])
    non_expert = make_expert("reach", "non_expert", seed=0)
    assert isinstance(non_expert, NonExpert)
    assert non_expert.random_action_prob == NON_EXPERT_RANDOM_ACTION_PROB["reach"]
    rate = np.mean([rollout(env, non_expert, seed)[0] for seed in range(20100, 20140)])
    env.close()
    assert 0.05 <= rate <= 0.45, f"non-expert Reach final-step success {rate:.0%}, calibrated for ~20%"


def test_non_expert_with_zero_probability_equals_the_expert():
    env = gym.make(STOCK_GYM_IDS["pick_and_place"])  # the stateful expert: memory must be passed through
    _, expert_actions = rollout(env, make_expert("pick_and_place"), seed=20000)
    _, wrapped_actions = rollout(env, NonExpert(make_expert("pick_and_place"), 0.0, seed=5), seed=20000)
    env.close()
    np.testing.assert_array_equal(np.stack(expert_actions), np.stack(wrapped_actions))


def test_non_expert_with_probability_one_acts_uniformly_at_random():
    env = gym.make(STOCK_GYM_IDS["push"])
    _, expert_actions = rollout(env, make_expert("push"), seed=20000)
    _, random_actions = rollout(env, NonExpert(make_expert("push"), 1.0, seed=5), seed=20000)
    _, again = rollout(env, NonExpert(make_expert("push"), 1.0, seed=5), seed=20000)
    env.close()
    random_actions = np.stack(random_actions)
    assert np.all(np.abs(random_actions) <= 1.0)
    assert not np.allclose(random_actions, np.stack(expert_actions))
    # Uniform on [-1, 1]^4: spread over the whole box, every component used in both directions.
    assert random_actions.min(axis=0).max() < -0.5 and random_actions.max(axis=0).min() > 0.5
    np.testing.assert_array_equal(random_actions, np.stack(again))  # same seed, same noise


def test_non_expert_rejects_a_probability_outside_unit_interval():
    with pytest.raises(ValueError, match="random_action_prob"):
        NonExpert(make_expert("reach"), 1.5)


def test_make_expert_rejects_unknown_task_naming_the_valid_ones():
    with pytest.raises(ValueError, match=r"'stack'.*reach, push, pick_and_place"):
        make_expert("stack")


def test_make_expert_rejects_unknown_mode_naming_the_valid_ones():
    with pytest.raises(ValueError, match=r"'noisy'.*expert, non_expert"):
        make_expert("push", mode="noisy")
