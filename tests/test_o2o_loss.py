"""The O2O-TD3 policy: its LeRobot contract, the TD3+BC loss with the schedule's f(t) and g(t), the critics
and the state input (unit tests on small batches: fast)."""

import itertools

import numpy as np
import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature
from policy_helpers import at, feature_batch, loss_batch, state_config, state_policy

import lerobot_policy_o2o  # noqa: F401  (registers o2o_td3)
from lerobot_o2o.policies.o2o_td3.configuration_o2o_td3 import O2OTD3Config, O2OTrials
from lerobot_o2o.policies.o2o_td3.modeling_o2o_td3 import O2OTD3Policy


def test_select_action_shape_and_range():
    policy = state_policy()
    batch = {
        "observation.state": torch.randn(5, 10) * 10,
        "observation.environment_state": torch.randn(5, 6) * 10,
    }
    action = policy.select_action(batch)
    assert action.shape == (5, 4) and action.abs().max() <= 1.0
    assert policy.predict_action_chunk(batch).shape == (5, 1, 4)


def test_bc_term_vanishes_after_the_transition_and_dominates_before():
    policy = state_policy()
    b = feature_batch()
    other_actions = {**b, "action": -b["action"]}
    # f(t) = 0 (online): the actor loss does not depend on the dataset's actions
    _, online = policy.td3_loss(loss_batch(b), at(policy, "online"))
    _, online_other = policy.td3_loss(loss_batch(other_actions), at(policy, "online"))
    assert online["bc_weight"] == 0.0
    assert online["actor_loss"] == pytest.approx(online_other["actor_loss"])
    # f(t) = 1 (offline): it does, by exactly the BC term
    _, offline = policy.td3_loss(loss_batch(b), at(policy, "offline"))
    assert offline["bc_weight"] == 1.0
    assert offline["actor_loss"] == pytest.approx(online["actor_loss"] + offline["bc_mse"], rel=1e-5)


def test_lambda_is_alpha_over_mean_abs_q_with_the_floor():
    policy = state_policy(alpha=2.5, q_scale_floor=0.0)  # the paper: no floor
    b = feature_batch()
    with torch.no_grad():
        q = policy.critic(b["obs"], policy.actor(b["obs"]))[0]
    _, info = policy.td3_loss(loss_batch(b), 1)
    assert info["lambda"] == pytest.approx(2.5 / q.abs().mean().item(), rel=1e-5)
    floored = state_policy(alpha=2.5, q_scale_floor=50.0)
    _, info = floored.td3_loss(loss_batch(b), 1)
    assert info["lambda"] == pytest.approx(2.5 / 50.0)


def test_offline_alpha_replaces_alpha_offline_only_and_zero_leaves_pure_bc_beside_learning_critics():
    policy = state_policy(alpha=2.5, q_scale_floor=0.0, trials=O2OTrials(offline_alpha=0.0))
    b = loss_batch(feature_batch())
    _, offline = policy.td3_loss(b, at(policy, "offline"))
    assert offline["lambda"] == 0.0 and "critic_loss" in offline  # the critics still learn offline
    assert offline["actor_loss"] == pytest.approx(offline["bc_mse"], rel=1e-5)  # the actor: BC alone
    _, online = policy.td3_loss(b, at(policy, "transition"))
    _, paper = state_policy(alpha=2.5, q_scale_floor=0.0).td3_loss(b, at(policy, "transition"))
    assert online["lambda"] > 0 and online["lambda"] == pytest.approx(paper["lambda"])  # then alpha
    with pytest.raises(ValueError, match="offline_alpha=-1"):
        state_policy(trials=O2OTrials(offline_alpha=-1.0))


def test_actor_loss_does_not_move_the_critics_and_targets_follow_softly():
    policy = state_policy(tau=0.1)
    b = feature_batch()
    pi = policy.actor(b["obs"])
    frozen = {k: v.detach() for k, v in policy.critic.named_parameters()}
    q = torch.func.functional_call(policy.critic, frozen, (b["obs"], pi))[0]
    (-q.mean()).backward()
    assert all(p.grad is None for p in policy.critic.parameters())
    assert any(p.grad is not None for p in policy.actor.parameters())
    before = [p.clone() for p in policy.actor_target.parameters()]
    with torch.no_grad():
        for p in policy.actor.parameters():
            p.add_(1.0)
    policy.update()  # num_updates 0 -> targets updated (policy_delay 2 counts from 0)
    for b0, p, t in zip(before, policy.actor.parameters(), policy.actor_target.parameters(), strict=True):
        torch.testing.assert_close(t, b0 + 0.1 * (p - b0))
    assert int(policy.num_updates) == 1


def test_td_targets_are_clipped_to_the_reward_range():
    policy = state_policy(discount=0.9)
    with torch.no_grad():
        for p in policy.critic_target.parameters():
            p.fill_(0.0)
        policy.critic_target.biases[-1].fill_(+5.0)  # critics that believe in positive returns
    b = feature_batch()
    b["reward"] = torch.zeros_like(b["reward"])
    with torch.no_grad():
        q = policy.critic(b["obs"], b["action"])
    _, info = policy.td3_loss(loss_batch(b), 1)
    # y = clip(0 + 0.9 * 5, -10, 0) = 0: the critic loss is the squared Q, not (Q - 4.5)^2
    expected = (q**2).mean(1).sum()
    assert info["critic_loss"] == pytest.approx(expected.item(), rel=1e-4)


def test_save_and_load_give_identical_actions(tmp_path):
    policy = state_policy()
    policy.save_pretrained(tmp_path / "p")
    loaded = O2OTD3Policy.from_pretrained(tmp_path / "p")
    batch = {"observation.state": torch.randn(7, 10), "observation.environment_state": torch.randn(7, 6)}
    torch.testing.assert_close(policy.select_action(batch), loaded.select_action(batch), rtol=0, atol=0)


def test_config_rejects_bad_features():
    with pytest.raises(ValueError, match="expects a \\(4,\\) 'action' feature"):
        state_policy().config.__class__(
            input_features={"observation.state": PolicyFeature(FeatureType.STATE, (10,))},
            output_features={"action": PolicyFeature(FeatureType.ACTION, (7,))},
        ).validate_features()


def test_exploration_is_exactly_the_policy_offline_and_random_actions_follow_the_schedule():
    policy = state_policy(random_action_prob=0.5, offline_steps=100, transition_steps=100)
    features = torch.randn(4000, 16)
    greedy = policy.act(features).numpy()
    rng = np.random.default_rng(0)
    assert np.array_equal(policy.explore(features, 100, rng), greedy)  # g(t) = 0: no noise, no random action
    # a uniform action lands > 0.6 from pi(s) in some dimension with this probability (the Gaussian noise,
    # std <= 0.1, never does)
    near = (np.minimum(greedy + 0.6, 1.0) - np.maximum(greedy - 0.6, -1.0)) / 2.0
    p_far = (1.0 - near.prod(-1)).mean()
    for t, scale in ((150, 0.5), (200, 1.0)):
        far = np.abs(policy.explore(features, t, rng) - greedy).max(-1) > 0.6
        assert far.mean() == pytest.approx(scale * 0.5 * p_far, abs=0.03)


@pytest.mark.slow
def test_conservative_gap_is_logsumexp_over_candidates_minus_q_on_the_data_and_pushes_unseen_q_down():
    b = feature_batch()
    policy = state_policy(trials=O2OTrials(conservative_weight=1.0, conservative_actions=0))  # pi(s) alone
    with torch.no_grad():
        q_pi = policy.critic(b["obs"], policy.actor(b["obs"]))
        q_data = policy.critic(b["obs"], b["action"])
        gap = policy.conservative_gap(loss_batch(b), {})
    expected = sum((qp - qd).mean() for qp, qd in zip(q_pi, q_data, strict=True))
    assert gap.item() == pytest.approx(expected.item(), rel=1e-5)

    def unseen_minus_data(weight: float) -> float:
        policy = state_policy(trials=O2OTrials(conservative_weight=weight))
        opt = policy.make_optimizer()
        for _ in range(100):
            loss, _ = policy.td3_loss(loss_batch(b), 1)
            opt.zero_grad()
            loss.backward()
            opt.step()
            policy.update()
        with torch.no_grad():
            uniform = torch.rand(32, 4, generator=torch.Generator().manual_seed(1)) * 2 - 1
            return (
                (policy.critic(b["obs"], uniform)[0] - policy.critic(b["obs"], b["action"])[0]).mean().item()
            )

    assert unseen_minus_data(1.0) < unseen_minus_data(0.0) - 0.1


def test_critic_only_update_leaves_actor_and_targets_alone():
    policy = state_policy()
    b = feature_batch()
    loss, info = policy.td3_loss(loss_batch(b), 1, update_actor=False)
    assert "actor_loss" not in info
    loss.backward()
    assert all(p.grad is None for p in policy.actor.parameters())
    before = [p.clone() for p in policy.critic_target.parameters()]
    policy.update()
    assert all(torch.equal(a, p) for a, p in zip(before, policy.critic_target.parameters(), strict=True))
    assert int(policy.num_updates) == 1


def test_bc_offline_objective_trains_only_the_actor_and_syncs_its_target():
    policy = state_policy(offline_objective="bc", offline_steps=10)
    b = feature_batch()
    critic_before = [p.clone() for p in policy.critic.parameters()]
    optim = policy.make_optimizer()
    loss, info = policy.loss(loss_batch(b), at(policy, "offline"))
    optim.zero_grad()
    loss.backward()
    optim.step()
    policy.update()
    assert set(info) == {"bc_mse", "bc_weight"}
    assert all(torch.equal(a, p) for a, p in zip(critic_before, policy.critic.parameters(), strict=True))
    assert all(
        torch.equal(a, p)
        for a, p in zip(policy.actor.parameters(), policy.actor_target.parameters(), strict=True)
    )
    _, online = policy.loss(loss_batch(b), at(policy, "online"))  # online: plain TD3 again
    assert "critic_loss" in online


def test_td3_offline_objective_has_no_bc_term_at_any_time():
    policy = state_policy(offline_objective="td3", offline_steps=100, transition_steps=0)
    assert policy.bc_weight(1) == 0.0 and policy.bc_weight(100) == 0.0 and policy.bc_weight(101) == 0.0
    assert policy.schedule_values(50)["phase"] == "offline"
    assert state_policy().bc_weight(1) == 1.0  # the paper's f(t)
    with pytest.raises(ValueError, match="offline_objective='cql'"):
        state_policy(offline_objective="cql")


def test_bc_weight_floor_keeps_the_bc_term_online_and_leaves_exploration_to_the_schedule():
    policy = state_policy(bc_weight_floor=0.5, offline_steps=10, transition_steps=10)
    assert [policy.bc_weight(t) for t in (5, 15, 30)] == [1.0, 0.5, 0.5]
    assert policy.schedule.exploration_scale(30) == 1.0
    with pytest.raises(ValueError, match="bc_weight_floor"):
        state_policy(bc_weight_floor=2.0)


def test_state_std_is_floored_and_normalised_states_are_clipped():
    stats = {
        "observation.state": {"mean": np.zeros(10), "std": np.array([0.08] * 3 + [1e-4, 0.0] + [0.005] * 5)},
        "observation.environment_state": {"mean": np.ones(6), "std": np.full(6, 0.2)},
        "action": {"mean": np.zeros(4), "std": np.zeros(4)},
    }
    policy = O2OTD3Policy(
        state_config(O2OTD3Config, state_std_floor=0.01, state_clip=10.0), dataset_stats=stats
    )
    std = policy.state_input.std
    assert std.min().item() == pytest.approx(0.01)
    assert std[0].item() == pytest.approx(0.08) and std[10].item() == pytest.approx(0.2)  # real spreads kept
    assert stats["observation.state"]["std"][4] == 0.0  # the caller's stats are not modified
    batch = {
        "observation.state": torch.full((2, 10), 500.0),
        "observation.environment_state": torch.ones(2, 6),
    }
    features = policy.observation_features(batch)
    assert features.max().item() == 10.0 and features[:, 10:].abs().max().item() == 0.0


def test_relative_positions_are_derived_in_metres_then_normalised():
    stats = {
        "observation.state": {"mean": np.zeros(10), "std": np.full(10, 0.1)},
        "observation.environment_state": {"mean": np.zeros(6), "std": np.full(6, 0.1)},
    }
    policy = O2OTD3Policy(state_config(O2OTD3Config, relative_positions=True), dataset_stats=stats)
    assert policy.obs_dim == 16 + 6 and policy.actor_obs_dim == 16 + 6
    state, env_state = torch.zeros(1, 10), torch.zeros(1, 6)
    state[0, :3] = torch.tensor([1.0, 1.0, 0.5])  # gripper
    env_state[0] = torch.tensor([1.1, 1.0, 0.5, 1.1, 1.2, 0.5])  # block, goal
    features = policy.observation_features(
        {"observation.state": state, "observation.environment_state": env_state}
    )
    std = np.sqrt(0.02)  # a relative position's scale: sqrt(var_a + var_b)
    np.testing.assert_allclose(
        features[0, 16:19], np.array([0.1, 0.0, 0.0]) / std, atol=1e-5
    )  # block - gripper
    np.testing.assert_allclose(features[0, 19:22], np.array([0.0, 0.2, 0.0]) / std, atol=1e-5)  # goal - block
    reach = O2OTD3Policy(
        state_config(O2OTD3Config, relative_positions=True, achieved_goal="gripper"), dataset_stats=stats
    )
    assert reach.obs_dim == 16 + 3  # goal - gripper only: Reach has no block


def test_train_and_act_read_the_same_state_features():
    # One function (StateInput) turns raw states into what the networks read, whether the policy acts on
    # an env observation or learns from the replay buffer: out-of-range values are clipped in both.
    from lerobot_o2o.rl.buffer import ReplayBuffer
    from lerobot_o2o.rl.observations import Featurizer

    stats = {
        "observation.state": {"mean": np.zeros(10), "std": np.full(10, 0.05)},
        "observation.environment_state": {"mean": np.ones(6), "std": np.full(6, 0.1)},
    }
    policy = O2OTD3Policy(state_config(O2OTD3Config, relative_positions=True), dataset_stats=stats)
    g = torch.Generator().manual_seed(0)
    batch = {
        "observation.state": torch.randn(6, 10, generator=g),  # up to ~40 std: clipped
        "observation.environment_state": 1 + torch.randn(6, 6, generator=g) * 0.1,
    }
    featurizer = Featurizer(policy, preprocessor=None, num_crops=1, seed=0)
    buffer = ReplayBuffer(10, 1, featurizer.feature_dim, featurizer.state_dim, 4)
    frames = buffer.add_frames(*featurizer.frames(batch))
    for a, b in itertools.pairwise(frames):
        buffer.add_transition(a, np.zeros(4, np.float32), -1.0, b, False)
    sampled = buffer.sample(64, np.random.default_rng(0))
    obs, next_obs = policy.replay_observations(sampled)
    acting = policy.observation_features(batch)
    assert acting.abs().max().item() == policy.config.state_clip  # the clip is reached
    # the stored raw gripper x identifies the frame each sample came from
    by_x = {round(float(x), 4): i for i, x in enumerate(batch["observation.state"][:, 0])}
    for stored, read in ((sampled.obs, obs), (sampled.next_obs, next_obs)):
        rows = torch.tensor([by_x[round(float(x), 4)] for x in stored[:, 0]])
        torch.testing.assert_close(read, acting[rows])
    assert policy.select_action(batch).shape == (6, 4)


def test_critic_ensemble_is_independent_networks_in_one_module():
    from lerobot_o2o.policies.networks import CriticEnsemble

    torch.manual_seed(0)
    critic = CriticEnsemble(5, 2, [8, 8], num_critics=4, layer_norm=True)
    obs, action = torch.randn(3, 5), torch.randn(3, 2)
    q = critic(obs, action)
    assert q.shape == (4, 3)
    for e in range(4):  # critic e by hand: Linear -> LayerNorm -> ReLU, twice, then Linear
        h = torch.cat([obs, action], -1)
        for i in range(2):
            h = torch.relu(
                torch.nn.functional.layer_norm(h @ critic.weights[i][e] + critic.biases[i][e], (8,))
            )
        torch.testing.assert_close(q[e], (h @ critic.weights[2][e] + critic.biases[2][e]).squeeze(-1))
    assert not torch.allclose(q[0], q[1])  # initialised independently
    assert critic(obs[None].expand(2, 3, 5), action[None].expand(2, 3, 2)).shape == (4, 2, 3)


def test_target_is_the_min_of_the_twins_or_of_a_random_pair_and_the_actor_follows_q1_or_the_mean():
    twins, ensemble = state_policy(), state_policy(num_critics=5)
    q = torch.tensor([[1.0, -2.0], [0.0, 3.0]])
    torch.testing.assert_close(twins.target_value(q), torch.tensor([0.0, -2.0]))
    torch.testing.assert_close(twins.actor_value(q), q[0])
    q5 = torch.arange(5.0)[:, None].expand(5, 3)
    pair_min = ensemble.target_value(q5)
    assert pair_min.shape == (3,) and pair_min[0].item() in {0.0, 1.0, 2.0, 3.0}
    torch.testing.assert_close(ensemble.actor_value(q5), torch.full((3,), 2.0))
    with pytest.raises(ValueError, match="num_critics=1"):
        state_policy(num_critics=1)
