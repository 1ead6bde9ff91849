"""The demo-driven recipe's pieces: BC on the demos alone, the actors at recorded goals, the separate BC
actor and IBRL's actor selection with its margin, the anchor, the Q-filter."""

import json

import numpy as np
import pytest
import torch
from policy_helpers import at, feature_batch, loss_batch, state_policy
from trainer_helpers import small_config

import lerobot_policy_o2o  # noqa: F401  (registers o2o_td3)
from lerobot_o2o.policies.o2o_td3.configuration_o2o_td3 import O2OTrials
from lerobot_o2o.policies.o2o_td3.modeling_o2o_td3 import O2OTD3Policy


def test_bc_term_uses_only_demo_transitions_when_asked():
    policy = state_policy(trials=O2OTrials(bc_on_demos_only=True))
    b = feature_batch()
    is_demo = torch.zeros(32, dtype=torch.bool)
    is_demo[:8] = True
    scrambled = {**b, "action": torch.cat([b["action"][:8], -b["action"][8:]])}  # online actions changed
    _, first = policy.td3_loss(loss_batch(b, is_demo=is_demo), 1)
    _, second = policy.td3_loss(loss_batch(scrambled, is_demo=is_demo), 1)
    assert first["bc_mse"] == pytest.approx(second["bc_mse"])


def test_actor_recorded_goals_trains_the_actor_at_the_recorded_goals_and_the_critics_at_hindsight_ones():
    policy = state_policy(bc_q_filter=True, policy_delay=1, trials=O2OTrials(actor_recorded_goals=True))
    b = feature_batch()
    recorded = b["obs"].clone()
    recorded[:, -3:] = torch.randn(32, 3)  # the stored goals, where hindsight put others into obs
    is_demo = torch.ones(32, dtype=torch.bool)

    def loss(batch, **fields):
        torch.manual_seed(1)  # the same target-smoothing noise in every call
        return policy.td3_loss(loss_batch(batch, is_demo=is_demo, **fields), at(policy, "online"))[1]

    hindsight, split = loss(b), loss(b, recorded_obs=recorded)
    plain = loss({**b, "obs": recorded})  # every input at the recorded goals
    assert split["critic_loss"] == pytest.approx(hindsight["critic_loss"])  # the critics: hindsight goals
    for key in ("actor_loss", "bc_mse", "bc_kept", "lambda"):  # the actor and its Q filter: recorded ones
        assert split[key] == pytest.approx(plain[key], rel=1e-5)
    assert split["bc_mse"] != pytest.approx(hindsight["bc_mse"])


@pytest.mark.slow
def test_separate_bc_actor_clones_the_demos_at_their_recorded_goals_offline_then_freezes():
    from lerobot_o2o.policies.batch import Batch

    policy = state_policy(best_of_actors=True, separate_bc_actor=True, policy_delay=1, offline_steps=50)
    assert policy.needs_recorded_goals(1) and not policy.needs_recorded_goals(51)
    f = feature_batch()
    recorded = f["obs"].clone()
    recorded[:, -3:] = torch.randn(32, 3)  # the demos' own goals, where hindsight put others into obs
    b = Batch(**f, is_demo=torch.ones(32, dtype=torch.bool), recorded_obs=recorded)
    with torch.no_grad():
        start = policy.actor_offline(policy.stored_features(recorded))
    loss, info = policy.rl_loss(b, t=1)
    assert info["bc_actor_mse"] == pytest.approx(((start - f["action"]) ** 2).mean().item(), rel=1e-5)
    # its loss trains the BC actor alone: the TD3+BC actor's gradient is the one without it
    loss.backward()
    grads = [p.grad.clone() for p in policy.actor.parameters()]
    policy.zero_grad()
    b_no_bc = Batch(**f, is_demo=torch.ones(32, dtype=torch.bool), recorded_obs=recorded)
    policy.config.separate_bc_actor = False
    policy.rl_loss(b_no_bc, t=1)[0].backward()
    policy.config.separate_bc_actor = True
    assert all(torch.allclose(g, p.grad) for g, p in zip(grads, policy.actor.parameters(), strict=True))
    opt = policy.make_optimizer()
    for _ in range(100):
        loss, info = policy.rl_loss(b, t=1)
        opt.zero_grad()
        loss.backward()
        opt.step()
        policy.update()
    assert info["bc_actor_mse"] < 0.2 * ((start - f["action"]) ** 2).mean().item()
    # it acts beside the TD3+BC actor from the end of offline on, before any online step ...
    assert policy.uses_best_of_actors and not policy.anchor_set
    # ... and online it is frozen as trained, not replaced by a copy of the TD3+BC actor
    trained = {k: v.clone() for k, v in policy.actor_offline.state_dict().items()}
    policy.explore(torch.randn(3, 16), t=51, rng=np.random.default_rng(0))
    assert policy.anchor_set and not any(p.requires_grad for p in policy.actor_offline.parameters())
    for k, v in policy.actor_offline.state_dict().items():
        assert torch.equal(v, trained[k])
    with pytest.raises(ValueError, match="set best_of_actors=true"):
        state_policy(separate_bc_actor=True)


def test_anchor_targets_the_end_of_offline_actor_at_online_states_and_stays_frozen(tmp_path):
    policy = state_policy(anchor_offline_actor=True, policy_delay=1)
    b = feature_batch()
    is_demo = torch.zeros(32, dtype=torch.bool)
    is_demo[:8] = True
    # offline: the anchor plays no part (BC on the demos' actions as without it)
    _, offline = policy.td3_loss(loss_batch(b, is_demo=is_demo), at(policy, "offline"))
    assert not policy.anchor_set
    with torch.no_grad():
        pi_end_of_offline = policy.actor(b["obs"]).clone()
    demo_bc = ((pi_end_of_offline[:8] - b["action"][:8]) ** 2).mean()
    assert offline["bc_mse"] == pytest.approx(demo_bc.item(), rel=1e-5)
    # the first online update freezes the current actor as the anchor ...
    loss, online = policy.td3_loss(loss_batch(b, is_demo=is_demo), at(policy, "transition"))
    assert policy.anchor_set
    expected = ((pi_end_of_offline[:8] - b["action"][:8]) ** 2).mean(-1).sum() / 32  # online rows: 0
    assert online["bc_mse"] == pytest.approx(expected.item(), rel=1e-5)
    # ... online actions in the batch do not matter (their target is the anchor), demo actions do
    scrambled = {**b, "action": torch.cat([b["action"][:8], -b["action"][8:]])}
    _, same = policy.td3_loss(loss_batch(scrambled, is_demo=is_demo), at(policy, "transition"))
    assert same["bc_mse"] == pytest.approx(online["bc_mse"], rel=1e-5)
    # training moves the actor, not the anchor; the anchor survives save / load
    opt = policy.make_optimizer()
    for _ in range(20):
        loss, _ = policy.td3_loss(loss_batch(b, is_demo=is_demo), at(policy, "transition", f=0.5))
        opt.zero_grad()
        loss.backward()
        opt.step()
        policy.update()
    with torch.no_grad():
        assert torch.allclose(policy.actor_offline(b["obs"]), pi_end_of_offline)
        assert not torch.allclose(policy.actor(b["obs"]), pi_end_of_offline)
    policy.save_pretrained(tmp_path / "p")
    loaded = O2OTD3Policy.from_pretrained(tmp_path / "p")
    assert loaded.anchor_set
    with torch.no_grad():
        assert torch.allclose(loaded.actor_offline(b["obs"]), pi_end_of_offline)


def test_q_filter_keeps_the_bc_term_only_where_the_critic_prefers_the_demo_action_after_the_handover():
    policy = state_policy(bc_q_filter=True)
    b = feature_batch(n=64)
    demo = torch.ones(64, dtype=torch.bool)
    with torch.no_grad():
        pi = policy.actor(b["obs"])
        prefers_demo = policy.actor_value(policy.critic(b["obs"], b["action"])) > policy.actor_value(
            policy.critic(b["obs"], pi)
        )
        sq = ((pi - b["action"]) ** 2).mean(-1)
    assert 0 < prefers_demo.sum() < 64  # a random critic prefers some demo actions, not all
    _, online = policy.td3_loss(loss_batch(b, is_demo=demo), at(policy, "online"))
    assert online["bc_mse"] == pytest.approx((sq * prefers_demo).mean().item(), rel=1e-5)
    assert online["bc_kept"] == pytest.approx(prefers_demo.float().mean().item())  # all 64 are demos
    policy.num_updates.zero_()
    _, offline = policy.td3_loss(loss_batch(b, is_demo=demo), at(policy, "offline"))
    assert offline["bc_mse"] == pytest.approx(sq.mean().item(), rel=1e-5)  # offline: no filter
    policy.num_updates.zero_()
    _, transition = policy.td3_loss(loss_batch(b, is_demo=demo), at(policy, "transition", f=0.5))
    assert transition["bc_mse"] == pytest.approx(sq.mean().item(), rel=1e-5)  # in the hand-over: none
    assert (
        policy.schedule_values(policy.config.offline_steps + policy.config.transition_steps)["phase"]
        == "online"
    )


def test_best_of_actors_acts_and_bootstraps_with_the_action_the_critic_values_more():
    policy = state_policy(best_of_actors=True, anchor_offline_actor=False)
    b = feature_batch(n=16)
    rng = np.random.default_rng(0)
    assert not policy.uses_best_of_actors  # the end of offline: one actor
    policy.explore(b["obs"][:1], t=policy.config.offline_steps + 1, rng=rng)  # online: freezes it
    assert policy.uses_best_of_actors
    with torch.no_grad():
        for p in policy.actor.parameters():
            p.add_(0.3 * torch.randn_like(p))  # the RL actor moves on; the offline one stays
        rl, offline = policy.actor(b["obs"]), policy.actor_offline(b["obs"])
        q_rl = policy.actor_value(policy.critic(b["obs"], rl))
        q_off = policy.actor_value(policy.critic(b["obs"], offline))
    chosen = policy.act(b["obs"])
    expected = torch.where((q_off > q_rl).unsqueeze(-1), offline, rl)
    torch.testing.assert_close(chosen, expected)
    assert 0 < (q_off > q_rl).sum() < 16  # both actors win somewhere
    explored = policy.explore(b["obs"], t=policy.config.offline_steps + 100, rng=rng)
    assert explored.shape == (16, 4) and np.abs(explored).max() <= 1.0
    # without noise the behaviour proposals are the two deterministic actions: it reports how often the
    # RL actor acted, and the TD target how often the RL actor's next action bootstrapped
    policy.config.exploration_noise = 0.0
    policy.explore(b["obs"], t=policy.config.offline_steps + 100, rng=rng)
    assert policy.explore_info == {"rl_share": pytest.approx((q_off <= q_rl).float().mean().item())}
    _, info = policy.td3_loss(loss_batch(b), at(policy, "online"))
    assert 0.0 < info["target_rl_share"] < 1.0


def test_the_margin_acts_with_the_rl_action_only_where_the_critics_lower_bound_on_its_advantage_is_positive():
    policy = state_policy(
        best_of_actors=True, separate_bc_actor=True, best_of_actors_margin=1.0, num_critics=4
    )
    b = feature_batch(n=64)
    with torch.no_grad():
        for p in policy.actor.parameters():
            p.add_(0.3 * torch.randn_like(p))  # the two actors differ
        rl, bc = policy.actor(b["obs"]), policy.actor_offline(b["obs"])
        advantage = policy.critic(b["obs"], rl) - policy.critic(b["obs"], bc)  # (4, 64)
    chosen = policy.act(b["obs"])
    mean, std = advantage.mean(0), advantage.std(0)
    torch.testing.assert_close(chosen, torch.where((mean > std).unsqueeze(-1), rl, bc))
    # where the point estimate prefers the RL action but the critics disagree, the BC action acts
    doubtful = (mean > 0) & (mean <= std)
    assert doubtful.any() and torch.equal(chosen[doubtful], bc[doubtful])
    assert (mean > std).any()  # and the RL action still acts where they agree
    with pytest.raises(ValueError, match="best_of_actors_margin"):
        state_policy(best_of_actors_margin=1.0)
    with pytest.raises(ValueError, match="best_of_actors_margin"):
        state_policy(best_of_actors=True, best_of_actors_margin=-1.0)


@pytest.mark.slow
def test_with_two_actors_the_eval_log_says_how_often_the_rl_actor_acted_and_bootstrapped(tmp_path):
    from lerobot_o2o.rl.trainer import train

    cfg = small_config(tmp_path / "run")
    cfg.online_steps, cfg.eval.every, cfg.policy.best_of_actors = 30, 30, True
    rows = [json.loads(line) for line in (train(cfg) / "eval.jsonl").read_text().splitlines()]
    assert "explore_rl_share" not in rows[0] and "train_target_rl_share" not in rows[0]  # offline: one actor
    assert 0.0 <= rows[1]["explore_rl_share"] <= 1.0 and 0.0 <= rows[1]["train_target_rl_share"] <= 1.0
