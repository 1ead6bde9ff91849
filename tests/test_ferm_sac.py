"""FERM-SAC: the second policy type, on the same features, buffer and trainer as O2O-TD3."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from policy_helpers import feature_batch, state_config

import lerobot_policy_o2o  # noqa: F401  (registers ferm_sac)
from lerobot_o2o.policies.ferm_sac.configuration_ferm_sac import FermSACConfig
from lerobot_o2o.policies.ferm_sac.modeling_ferm_sac import FermSACPolicy, SquashedGaussianActor

ROOT = Path(__file__).resolve().parents[1]
REACH = ROOT / "datasets" / "reach_expert"


def sac_policy(**kwargs) -> FermSACPolicy:
    torch.manual_seed(0)
    return FermSACPolicy(state_config(FermSACConfig, hidden_dims=[64, 64], **kwargs))


def test_squashed_gaussian_log_prob_matches_torch_distributions():
    actor = SquashedGaussianActor(5, 3, [16], -10.0, 2.0)
    obs, eps = torch.randn(64, 5), torch.randn(64, 3)
    action, log_prob, _ = actor(obs, eps)
    mu, log_std = actor.net(obs).chunk(2, dim=-1)
    log_std = -10.0 + 0.5 * 12.0 * (torch.tanh(log_std) + 1)
    u = mu + log_std.exp() * eps
    dist = torch.distributions.TransformedDistribution(
        torch.distributions.Independent(torch.distributions.Normal(mu, log_std.exp()), 1),
        [torch.distributions.TanhTransform()],
    )
    assert torch.allclose(action, torch.tanh(u))
    assert torch.allclose(log_prob, dist.log_prob(torch.tanh(u)), atol=1e-3)


def test_select_action_is_the_squashed_mean_and_explore_samples_reproducibly():
    policy = sac_policy()
    batch = {"observation.state": torch.randn(5, 10) * 10, "observation.environment_state": torch.randn(5, 6)}
    action = policy.select_action(batch)
    assert action.shape == (5, 4) and action.abs().max() <= 1.0
    assert torch.equal(action, policy.select_action(batch))  # deterministic at evaluation
    features = policy.observation_features(batch)
    a = policy.explore(features, 1, np.random.default_rng(0))
    b = policy.explore(features, 1, np.random.default_rng(0))
    c = policy.explore(features, 1, np.random.default_rng(1))
    assert np.array_equal(a, b) and not np.array_equal(a, c) and np.abs(a).max() <= 1.0


def test_actor_and_temperature_losses_do_not_move_the_critics():
    policy = sac_policy()
    optim = policy.make_optimizer()
    critic_before = [p.clone() for p in policy.critic.parameters()]
    alpha_before = policy.alpha.item()
    b = feature_batch()
    policy.num_updates.fill_(0)  # an actor update
    # the critic's gradient is the same with and without the actor and temperature terms
    torch.manual_seed(1)  # the same sampled next actions in both calls
    loss, info = policy.sac_loss(**b)
    optim.zero_grad()
    loss.backward()
    grad_full = [p.grad.clone() for p in policy.critic.parameters()]
    policy.num_updates.fill_(1)  # a critic-only update
    torch.manual_seed(1)
    loss_c, info_c = policy.sac_loss(**b)
    optim.zero_grad()
    loss_c.backward()
    assert all(torch.allclose(g, p.grad) for g, p in zip(grad_full, policy.critic.parameters(), strict=True))
    assert "actor_loss" in info and "actor_loss" not in info_c
    policy.num_updates.fill_(0)
    optim.zero_grad()
    policy.sac_loss(**b)[0].backward()
    optim.step()
    assert policy.alpha.item() != alpha_before  # the temperature learns
    assert all(
        torch.equal(a, p) for a, p in zip(critic_before, policy.critic_target.parameters(), strict=True)
    )


def test_td_targets_are_clipped_to_the_reward_range():
    policy = sac_policy()
    with torch.no_grad():
        for p in policy.critic_target.parameters():
            p.zero_()
        policy.critic_target.biases[-1].fill_(500.0)
        for p in policy.critic.parameters():
            p.zero_()
    b = feature_batch()
    _, info = policy.sac_loss(**b)
    # Q predicts 0; the target (~500 plus the entropy bonus) is clipped to 0, the largest possible return
    assert info["critic_loss"] == pytest.approx(0.0, abs=1e-6)


def test_save_and_load_give_identical_actions(tmp_path):
    policy = sac_policy()
    policy.save_pretrained(tmp_path / "p")
    loaded = FermSACPolicy.from_pretrained(tmp_path / "p")
    batch = {"observation.state": torch.randn(3, 10), "observation.environment_state": torch.randn(3, 6)}
    assert torch.equal(policy.select_action(batch), loaded.select_action(batch))
    assert loaded.log_alpha.item() == pytest.approx(policy.log_alpha.item())


@pytest.mark.slow
def test_trainer_runs_ferm_sac_end_to_end(tmp_path):
    from lerobot_o2o.rl.trainer import DatasetConfig, EvalConfig, TrainConfig, train

    cfg = TrainConfig(
        task="reach",
        dataset=DatasetConfig(root=str(REACH)),
        policy=FermSACConfig(device="cpu", hidden_dims=[64, 64]),
        online_steps=40,
        batch_size=32,
        eval=EvalConfig(every=20, episodes=2),
        checkpoint_every=20,
        output_dir=str(tmp_path / "run"),
    )
    out = train(cfg)
    rows = [json.loads(line) for line in (out / "eval.jsonl").read_text().splitlines()]
    assert [r["env_step"] for r in rows] == [0, 20, 40]
    assert rows[0]["phase"] == "offline" and rows[-1]["phase"] == "online"
    assert all(r["exploration_scale"] == 1.0 for r in rows)
    saved = json.loads((out / "train_config.json").read_text())
    assert saved["policy"]["type"] == "ferm_sac"
    policy = FermSACPolicy.from_pretrained(out / "policy")
    assert int(policy.num_updates) == 40  # no offline updates (FERM), one per env step
