"""O2O-TD3: the policy contract, the loss, and the offline → online trainer (state observations: fast)."""

import itertools
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature
from policy_helpers import feature_batch, run_lerobot_eval, state_config

import lerobot_policy_o2o  # noqa: F401  (registers o2o_td3)
from lerobot_o2o.policies.o2o_td3.configuration_o2o_td3 import O2OTD3Config
from lerobot_o2o.policies.o2o_td3.modeling_o2o_td3 import O2OTD3Policy

ROOT = Path(__file__).resolve().parents[1]
REACH = ROOT / "datasets" / "reach_expert"


def state_policy(**kwargs) -> O2OTD3Policy:
    torch.manual_seed(0)
    return O2OTD3Policy(state_config(O2OTD3Config, **kwargs))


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
    # bc_weight 0 (online): the actor loss does not depend on the dataset's actions
    _, online = policy.td3_loss(**b, bc_weight=0.0)
    _, online_other = policy.td3_loss(**other_actions, bc_weight=0.0)
    assert online["actor_loss"] == pytest.approx(online_other["actor_loss"])
    # bc_weight 1 (offline): it does, by exactly the BC term
    _, offline = policy.td3_loss(**b, bc_weight=1.0)
    assert offline["actor_loss"] == pytest.approx(online["actor_loss"] + offline["bc_mse"], rel=1e-5)


def test_lambda_is_alpha_over_mean_abs_q_with_the_floor():
    policy = state_policy(alpha=2.5, q_scale_floor=0.0)  # the paper: no floor
    b = feature_batch()
    with torch.no_grad():
        q = policy.critic(b["obs"], policy.actor(b["obs"]))[0]
    _, info = policy.td3_loss(**b, bc_weight=1.0)
    assert info["lambda"] == pytest.approx(2.5 / q.abs().mean().item(), rel=1e-5)
    floored = state_policy(alpha=2.5, q_scale_floor=50.0)
    _, info = floored.td3_loss(**b, bc_weight=1.0)
    assert info["lambda"] == pytest.approx(2.5 / 50.0)


def test_offline_alpha_replaces_alpha_offline_only_and_zero_leaves_pure_bc_beside_learning_critics():
    policy = state_policy(alpha=2.5, q_scale_floor=0.0, offline_alpha=0.0)
    b = feature_batch()
    _, offline = policy.td3_loss(**b, bc_weight=1.0, offline=True)
    assert offline["lambda"] == 0.0 and "critic_loss" in offline  # the critics still learn offline
    assert offline["actor_loss"] == pytest.approx(offline["bc_mse"], rel=1e-5)  # the actor: BC alone
    _, online = policy.td3_loss(**b, bc_weight=1.0, offline=False)
    _, paper = state_policy(alpha=2.5, q_scale_floor=0.0).td3_loss(**b, bc_weight=1.0, offline=False)
    assert online["lambda"] > 0 and online["lambda"] == pytest.approx(paper["lambda"])  # then alpha
    with pytest.raises(ValueError, match="offline_alpha=-1"):
        state_policy(offline_alpha=-1.0)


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
    _, info = policy.td3_loss(**b, bc_weight=1.0)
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


@pytest.fixture(scope="module")
def lerobot_train_model(tmp_path_factory) -> Path:
    """LeRobot's own lerobot-train on the Reach demos, 3 offline updates: its saved pretrained_model."""
    out = tmp_path_factory.mktemp("lerobot_train") / "lt"
    cmd = [
        str(Path(sys.executable).parent / "lerobot-train"),
        "--policy.type=o2o_td3",
        "--dataset.repo_id=lerobot_o2o/reach_expert",
        f"--dataset.root={REACH}",
        "--steps=3",
        "--batch_size=8",
        "--num_workers=0",
        "--save_freq=3",
        "--policy.push_to_hub=false",
        "--policy.device=cpu",
        f"--output_dir={out}",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out / "checkpoints" / "000003" / "pretrained_model"


@pytest.mark.slow
def test_lerobot_train_runs_the_offline_phase_without_a_discovery_flag(lerobot_train_model):
    loaded = O2OTD3Policy.from_pretrained(lerobot_train_model)
    assert int(loaded.num_updates) == 3  # update() ran after every optimizer step


@pytest.mark.slow
def test_a_run_goes_online_from_a_lerobot_train_checkpoint_without_redoing_its_offline_phase(
    lerobot_train_model, tmp_path
):
    from lerobot_o2o.rl.trainer import train

    cfg = small_config(tmp_path / "run", init_from=str(lerobot_train_model))
    cfg.policy.offline_steps = 3  # lerobot-train's --steps: the offline phase is already done
    out = train(cfg)
    rows = [json.loads(line) for line in (out / "eval.jsonl").read_text().splitlines()]
    assert [(r["env_step"], r["update"], r["phase"]) for r in rows] == [
        (0, 3, "offline"),
        (30, 33, "transition"),
        (60, 63, "online"),
    ]
    # the end of offline is lerobot-train's policy itself: same weights, same state statistics
    start = O2OTD3Policy.from_pretrained(out / "offline_checkpoint" / "policy")
    trained = O2OTD3Policy.from_pretrained(lerobot_train_model)
    for name, value in trained.state_dict().items():
        torch.testing.assert_close(start.state_dict()[name], value, msg=name)
    assert int(O2OTD3Policy.from_pretrained(out / "policy").num_updates) == 63


@pytest.mark.slow
def test_a_lerobot_train_checkpoint_that_does_not_fit_the_runs_policy_is_bad_input(
    lerobot_train_model, tmp_path
):
    from lerobot_o2o.errors import ConfigError, InputNotFoundError
    from lerobot_o2o.rl.trainer import train

    cfg = small_config(tmp_path / "run", init_from=str(lerobot_train_model))
    cfg.policy.hidden_dims = [64, 64]
    with pytest.raises(ConfigError, match=r"do not fit this run's policy settings \(hidden_dims: \[256, 256"):
        train(cfg)
    with pytest.raises(InputNotFoundError, match="no policy there"):
        train(small_config(tmp_path / "run2", init_from=str(tmp_path / "nothing")))
    assert not (tmp_path / "run").exists() and not (tmp_path / "run2").exists()  # nothing half-written


# -- the trainer --------------------------------------------------------------------------------------
def small_config(out: Path, **overrides):
    from lerobot_o2o.rl.trainer import DatasetConfig, EvalConfig, TrainConfig

    cfg = TrainConfig(
        task="reach",
        dataset=DatasetConfig(root=str(REACH)),
        online_steps=60,
        batch_size=32,
        eval=EvalConfig(every=30, episodes=2),
        checkpoint_every=30,
        output_dir=str(out),
        **overrides,
    )
    cfg.policy.offline_steps = 20
    cfg.policy.transition_steps = 40
    cfg.policy.device = "cpu"
    return cfg


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    from lerobot_o2o.rl.trainer import train

    return train(small_config(tmp_path_factory.mktemp("smoke") / "run"))


def test_offline_to_online_smoke_run_writes_logs_curve_and_a_lerobot_policy(smoke_run):
    out = smoke_run
    rows = [json.loads(line) for line in (out / "eval.jsonl").read_text().splitlines()]
    assert [r["env_step"] for r in rows] == [0, 30, 60]
    assert [r["phase"] for r in rows] == ["offline", "transition", "online"]
    assert rows[0]["bc_weight"] == 1.0 and rows[0]["exploration_scale"] == 0.0
    # t = 20 offline + 30 online updates: 30 of the 40 transition steps done
    assert rows[1]["bc_weight"] == pytest.approx(0.25) and rows[2]["bc_weight"] == 0.0
    # what training did between rows: update-metric means and the behaviour policy's finished episodes
    for row in rows:
        assert math.isfinite(row["train_critic_loss"]) and math.isfinite(row["train_q_mean"])
        assert row["train_lambda"] > 0  # the actor was updated in every window (policy_delay 2)
    assert [r["explore_episodes"] for r in rows] == [0, 0, 1]  # Fetch's 50-step episodes: one ends at 50
    assert "explore_success" not in rows[1] and rows[2]["explore_success"] in (0.0, 1.0)
    header = (out / "eval.csv").read_text().splitlines()[0].split(",")
    assert {"train_critic_loss", "explore_episodes", "explore_success"} <= set(header)
    # the stages each episode reached (Reach has one), per episode in eval.jsonl, averaged in both files
    assert "stage_at_goal" in header and "per_episode" not in header
    for row in rows:
        assert len(row["per_episode"]) == 2 and set(row["per_episode"][0]) == {"success", "return", "at_goal"}
        assert row["success"] == np.mean([e["success"] for e in row["per_episode"]])
        assert row["stage_at_goal"] == row["success_any"]
    assert (out / "learning_curve.png").stat().st_size > 1000
    assert json.loads((out / "train_config.json").read_text())["policy"]["offline_steps"] == 20
    policy = O2OTD3Policy.from_pretrained(out / "policy")
    assert int(policy.num_updates) == 80  # 20 offline + 60 online
    assert (out / "policy" / "policy_preprocessor.json").exists()


@pytest.mark.slow
def test_with_two_actors_the_eval_log_says_how_often_the_rl_actor_acted_and_bootstrapped(tmp_path):
    from lerobot_o2o.rl.trainer import train

    cfg = small_config(tmp_path / "run")
    cfg.online_steps, cfg.eval.every, cfg.policy.best_of_actors = 30, 30, True
    rows = [json.loads(line) for line in (train(cfg) / "eval.jsonl").read_text().splitlines()]
    assert "explore_rl_share" not in rows[0] and "train_target_rl_share" not in rows[0]  # offline: one actor
    assert 0.0 <= rows[1]["explore_rl_share"] <= 1.0 and 0.0 <= rows[1]["train_target_rl_share"] <= 1.0


def test_lerobot_eval_evaluates_the_trained_policy(smoke_run, tmp_path):
    run_lerobot_eval(smoke_run / "policy", tmp_path / "eval", 2, "--env.obs_type=state")


def test_killed_run_resumes_and_the_schedule_continues(smoke_run, tmp_path, monkeypatch):
    # killed inside the transition, after a checkpoint taken mid-episode (env step 30 of a 50-step
    # episode), and resumed: every evaluation equals the uninterrupted run's (smoke_run, the same config)
    from lerobot_o2o.rl import trainer as trainer_module

    cfg = small_config(tmp_path / "run")
    real_update, calls = trainer_module.Trainer.update, {"n": 0}

    def dying_update(self, t):
        calls["n"] += 1
        if calls["n"] == 20 + 45:  # after the checkpoint at env step 30, before the one at 60
            raise KeyboardInterrupt
        return real_update(self, t)

    monkeypatch.setattr(trainer_module.Trainer, "update", dying_update)
    with pytest.raises(KeyboardInterrupt):
        trainer_module.train(cfg)
    monkeypatch.setattr(trainer_module.Trainer, "update", real_update)
    cfg.resume = True
    out = trainer_module.train(cfg)
    rows = [json.loads(line) for line in (out / "eval.jsonl").read_text().splitlines()]
    assert [r["env_step"] for r in rows] == [0, 30, 60]
    assert rows[-1]["update"] == 80  # resumed at update 50 (env step 30), not from scratch
    assert int(O2OTD3Policy.from_pretrained(out / "policy").num_updates) == 80
    uninterrupted = [json.loads(line) for line in (smoke_run / "eval.jsonl").read_text().splitlines()]
    assert rows[1]["phase"] == "transition" and rows == uninterrupted


def test_run_killed_in_the_offline_phase_resumes_from_its_offline_checkpoint(tmp_path, monkeypatch):
    from lerobot_o2o.rl import trainer as trainer_module

    cfg = small_config(tmp_path / "run")
    cfg.checkpoint_every = 10  # offline: a checkpoint at update 10
    real_update, calls = trainer_module.Trainer.update, {"n": 0}

    def counting_update(self, t, die_at=None):
        calls["n"] += 1
        if calls["n"] == die_at:
            raise KeyboardInterrupt
        return real_update(self, t)

    monkeypatch.setattr(trainer_module.Trainer, "update", lambda self, t: counting_update(self, t, 15))
    with pytest.raises(KeyboardInterrupt):
        trainer_module.train(cfg)
    state = torch.load(tmp_path / "run" / "checkpoint" / "trainer_state.pt", weights_only=False)
    assert state["env_steps"] == 0 and state["eval_rows"] == []
    calls["n"] = 0
    monkeypatch.setattr(trainer_module.Trainer, "update", lambda self, t: counting_update(self, t))
    cfg.resume = True
    out = trainer_module.train(cfg)
    assert calls["n"] == 70  # offline updates 11..20, then 60 online: none redone, none skipped
    rows = [json.loads(line) for line in (out / "eval.jsonl").read_text().splitlines()]
    assert [r["env_step"] for r in rows] == [0, 30, 60] and rows[0]["update"] == 20
    assert int(O2OTD3Policy.from_pretrained(out / "policy").num_updates) == 80


def test_resume_with_a_changed_config_is_refused(tmp_path):
    from lerobot_o2o.rl.trainer import train

    cfg = small_config(tmp_path / "run")
    train(cfg)
    cfg.resume, cfg.batch_size, cfg.policy.alpha = True, 64, 1.0
    with pytest.raises(ValueError, match=r"the config changed \(batch_size, policy\.alpha\)"):
        train(cfg)
    assert json.loads((tmp_path / "run" / "train_config.json").read_text())["batch_size"] == 32  # kept


def test_torch_threads_auto_uses_the_idle_cores_from_state_and_one_beside_the_renderer(
    smoke_run, tmp_path, monkeypatch
):
    import os

    from lerobot_o2o.rl import trainer
    from lerobot_o2o.rl.trainer import _torch_threads

    summary = json.loads((smoke_run / "summary.json").read_text())
    assert 1 <= summary["torch_threads"] <= len(os.sched_getaffinity(0))  # the smoke run: torch_threads 0
    assert 0.0 < trainer._own_load() <= len(os.sched_getaffinity(0)) + 0.5  # this test run has been busy
    state = small_config(tmp_path / "state")
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    # (load average, this process's own load, other processes' busy cores now) -> threads on 2 cores:
    # only the other processes' load counts, and the lower of the average and the instant
    for load, own, now, threads in (
        (0.2, 0.0, 2.0, 2),
        (0.9, 0.0, 2.0, 1),
        (1.6, 0.0, 2.0, 1),
        (5.0, 0.0, 2.0, 1),
        (1.0, 1.0, 2.0, 2),
        (2.0, 1.0, 2.0, 1),
        (1.6, 0.0, 0.1, 2),  # a job that ended seconds ago still weighs on the minute's average
        (0.3, 0.0, 1.0, 2),  # a burst now, idle over the minute
    ):
        monkeypatch.setattr(os, "getloadavg", lambda load=load: (load, load, load))
        monkeypatch.setattr(trainer, "_own_load", lambda own=own: own)
        monkeypatch.setattr(trainer, "_busy_now", lambda now=now: now)
        assert _torch_threads(state) == threads, (load, own, now)
    monkeypatch.undo()
    assert 0.0 <= trainer._busy_now(0.05) <= (os.cpu_count() or 1) + 0.5  # /proc/stat: all of them
    pixels = small_config(tmp_path / "run")
    pixels.policy.encoder_path = "outputs/encoders/reach_expert"
    assert _torch_threads(pixels) == 1
    pixels.torch_threads = 3
    assert _torch_threads(pixels) == 3


def test_extend_continues_a_finished_run_to_a_larger_budget_and_only_grows_it(tmp_path):
    from lerobot_o2o.rl.trainer import train

    cfg = small_config(tmp_path / "run")
    train(cfg)
    cfg.online_steps, cfg.extend = 90, True
    out = train(cfg)
    rows = [json.loads(line) for line in (out / "eval.jsonl").read_text().splitlines()]
    assert [r["env_step"] for r in rows] == [0, 30, 60, 90]  # the log goes on, nothing rerun
    assert rows[-1]["update"] == 20 + 90 and rows[-1]["bc_weight"] == 0.0
    assert json.loads((out / "train_config.json").read_text())["online_steps"] == 90
    assert json.loads((out / "summary.json").read_text())["started_at_env_step"] == 60
    assert int(O2OTD3Policy.from_pretrained(out / "policy").num_updates) == 110
    with np.load(out / "checkpoint" / "buffer.npz") as buffer:
        assert int((~buffer["is_demo"]).sum()) == 90  # every online transition kept, the buffer grew

    cfg.online_steps = 60
    with pytest.raises(ValueError, match="has run 90 online steps already"):
        train(cfg)
    shutil.copytree(out, tmp_path / "moved")  # a run moved to another folder continues there
    cfg.online_steps, cfg.output_dir = 120, str(tmp_path / "moved")
    rows = [json.loads(line) for line in (train(cfg) / "eval.jsonl").read_text().splitlines()]
    assert [r["env_step"] for r in rows] == [0, 30, 60, 90, 120]
    cfg.online_steps, cfg.batch_size = 120, 64
    with pytest.raises(ValueError, match="the config changed \\(batch_size\\)"):
        train(cfg)


def test_branch_starts_a_new_run_from_another_runs_checkpoint_with_changed_settings(smoke_run, tmp_path):
    from lerobot_o2o.rl.trainer import train

    source_rows = (smoke_run / "eval.jsonl").read_text()
    cfg = small_config(tmp_path / "branch", branch_from=str(smoke_run))
    cfg.online_steps, cfg.eval.every, cfg.policy.alpha, cfg.policy.lr = 90, 15, 1.0, 1e-4
    out = train(cfg)
    branch = json.loads((out / "branch.json").read_text())
    assert branch["from"] == str(smoke_run / "checkpoint") and branch["env_step"] == 60
    assert branch["changed"] == {
        "online_steps": [60, 90],
        "policy.lr": [3e-4, 1e-4],
        "policy.alpha": [1.5, 1.0],
        "eval.every": [30, 15],
    }
    state = torch.load(out / "checkpoint" / "trainer_state.pt", weights_only=False)
    assert state["optimizer"]["param_groups"][0]["lr"] == 1e-4  # the branch's lr, not the source's
    rows = [json.loads(line) for line in (out / "eval.jsonl").read_text().splitlines()]
    assert [r["env_step"] for r in rows] == [0, 30, 60, 75, 90]  # the source's log, then the branch's
    assert rows[-1]["update"] == 20 + 90  # the schedule and the networks continue from the source
    assert (smoke_run / "eval.jsonl").read_text() == source_rows  # the source run is left as it was

    cfg = small_config(tmp_path / "too_short", branch_from=str(smoke_run))
    with pytest.raises(ValueError, match="at online step 60: pass --online_steps above it"):
        train(cfg)
    cfg = small_config(tmp_path / "wider", branch_from=str(smoke_run))
    cfg.online_steps, cfg.policy.hidden_dims = 90, [64, 64]
    with pytest.raises(
        ValueError, match=r"do not fit this config \(changed: online_steps, policy\.hidden_dims\)"
    ):
        train(cfg)
    assert not (tmp_path / "wider" / "train_config.json").exists()  # a refused branch leaves nothing behind
    with pytest.raises(FileNotFoundError, match=r"no trainer_state\.pt"):
        train(small_config(tmp_path / "none", branch_from=str(tmp_path / "nowhere")))


def test_the_end_of_offline_checkpoint_is_kept_and_online_variants_branch_from_it(smoke_run, tmp_path):
    from lerobot_o2o.rl.trainer import train

    kept = smoke_run / "offline_checkpoint"
    state = torch.load(kept / "trainer_state.pt", weights_only=False)
    assert state["env_steps"] == 0 and [r["env_step"] for r in state["eval_rows"]] == [0]
    cfg = small_config(tmp_path / "variant", branch_from=str(kept))
    cfg.online_steps, cfg.policy.n_step = 30, 3
    out = train(cfg)
    branch = json.loads((out / "branch.json").read_text())
    assert branch["env_step"] == 0 and branch["update"] == 20
    assert branch["changed"] == {"online_steps": [60, 30], "policy.n_step": [1, 3]}
    rows = [json.loads(line) for line in (out / "eval.jsonl").read_text().splitlines()]
    assert [r["env_step"] for r in rows] == [0, 30]
    source = [json.loads(line) for line in (smoke_run / "eval.jsonl").read_text().splitlines()]
    assert rows[0] == source[0]  # the same offline phase, not a new one
    assert not (out / "offline_checkpoint").exists()  # a branch's offline phase is its source's


def test_a_run_killed_before_keeping_its_offline_checkpoint_keeps_it_on_resume(smoke_run, tmp_path):
    import shutil

    from lerobot_o2o.rl.trainer import train

    # the state of a run killed right after writing its end-of-offline checkpoint/, before the copy
    shutil.copytree(smoke_run / "offline_checkpoint", tmp_path / "killed" / "checkpoint")
    out = train(small_config(tmp_path / "killed", resume=True))
    kept = torch.load(out / "offline_checkpoint" / "trainer_state.pt", weights_only=False)
    assert kept["env_steps"] == 0
    rows = [json.loads(line) for line in (out / "eval.jsonl").read_text().splitlines()]
    assert [r["env_step"] for r in rows] == [0, 30, 60]  # the offline phase is not rerun


def test_existing_output_dir_needs_resume(tmp_path):
    from lerobot_o2o.rl.trainer import train

    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "x").write_text("")
    with pytest.raises(FileExistsError, match="pass --resume=true"):
        train(small_config(tmp_path / "run"))


def test_dataset_without_rewards_is_refused(tmp_path, tiny_lerobot_dataset):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_o2o.rl.trainer import DatasetConfig, train

    src_repo, src_root = tiny_lerobot_dataset
    src = LeRobotDataset(src_repo, root=src_root, video_backend="pyav")
    features = {k: v for k, v in src.meta.features.items() if k in ("observation.state", "action")}
    ds = LeRobotDataset.create(
        "t/no_reward", fps=10, features=features, root=tmp_path / "nr", use_videos=False
    )
    for _ in range(3):
        ds.add_frame(
            {"observation.state": np.zeros(10, np.float32), "action": np.zeros(4, np.float32), "task": "x"}
        )
    ds.save_episode()
    ds.finalize()
    cfg = small_config(tmp_path / "run")
    cfg.dataset = DatasetConfig(repo_id="t/no_reward", root=str(tmp_path / "nr"))
    with pytest.raises(ValueError, match=r"has no 'next\.reward' feature"):
        train(cfg)


def test_bc_term_uses_only_demo_transitions_when_asked():
    policy = state_policy(bc_on_demos_only=True)
    b = feature_batch()
    is_demo = torch.zeros(32, dtype=torch.bool)
    is_demo[:8] = True
    scrambled = {**b, "action": torch.cat([b["action"][:8], -b["action"][8:]])}  # online actions changed
    _, first = policy.td3_loss(**b, bc_weight=1.0, is_demo=is_demo)
    _, second = policy.td3_loss(**scrambled, bc_weight=1.0, is_demo=is_demo)
    assert first["bc_mse"] == pytest.approx(second["bc_mse"])


def test_actor_recorded_goals_trains_the_actor_at_the_recorded_goals_and_the_critics_at_hindsight_ones():
    policy = state_policy(bc_q_filter=True, policy_delay=1)
    b = feature_batch()
    recorded = b["obs"].clone()
    recorded[:, -3:] = torch.randn(32, 3)  # the stored goals, where hindsight put others into obs
    is_demo = torch.ones(32, dtype=torch.bool)
    kwargs = dict(bc_weight=1.0, is_demo=is_demo, after_handover=True)

    def loss(**batch):
        torch.manual_seed(1)  # the same target-smoothing noise in every call
        return policy.td3_loss(**batch, **kwargs)[1]

    hindsight, split = loss(**b), loss(**b, actor_obs=recorded)
    plain = loss(**{**b, "obs": recorded})  # every input at the recorded goals
    assert split["critic_loss"] == pytest.approx(hindsight["critic_loss"])  # the critics: hindsight goals
    for key in ("actor_loss", "bc_mse", "bc_kept", "lambda"):  # the actor and its Q filter: recorded ones
        assert split[key] == pytest.approx(plain[key], rel=1e-5)
    assert split["bc_mse"] != pytest.approx(hindsight["bc_mse"])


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
    _, offline = policy.td3_loss(**b, bc_weight=1.0, is_demo=is_demo, offline=True)
    assert not policy.anchor_set
    with torch.no_grad():
        pi_end_of_offline = policy.actor(b["obs"]).clone()
    demo_bc = ((pi_end_of_offline[:8] - b["action"][:8]) ** 2).mean()
    assert offline["bc_mse"] == pytest.approx(demo_bc.item(), rel=1e-5)
    # the first online update freezes the current actor as the anchor ...
    loss, online = policy.td3_loss(**b, bc_weight=1.0, is_demo=is_demo)
    assert policy.anchor_set
    expected = ((pi_end_of_offline[:8] - b["action"][:8]) ** 2).mean(-1).sum() / 32  # online rows: 0
    assert online["bc_mse"] == pytest.approx(expected.item(), rel=1e-5)
    # ... online actions in the batch do not matter (their target is the anchor), demo actions do
    scrambled = {**b, "action": torch.cat([b["action"][:8], -b["action"][8:]])}
    _, same = policy.td3_loss(**scrambled, bc_weight=1.0, is_demo=is_demo)
    assert same["bc_mse"] == pytest.approx(online["bc_mse"], rel=1e-5)
    # training moves the actor, not the anchor; the anchor survives save / load
    opt = policy.make_optimizer()
    for _ in range(20):
        loss, _ = policy.td3_loss(**b, bc_weight=0.5, is_demo=is_demo)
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


def test_conservative_gap_is_logsumexp_over_candidates_minus_q_on_the_data_and_pushes_unseen_q_down():
    b = feature_batch()
    policy = state_policy(conservative_weight=1.0, conservative_actions=0)  # the candidates: pi(s) alone
    with torch.no_grad():
        q_pi = policy.critic(b["obs"], policy.actor(b["obs"]))
        q_data = policy.critic(b["obs"], b["action"])
        gap = policy.conservative_gap(b["obs"], b["action"], None)
    expected = sum((qp - qd).mean() for qp, qd in zip(q_pi, q_data, strict=True))
    assert gap.item() == pytest.approx(expected.item(), rel=1e-5)

    def unseen_minus_data(weight: float) -> float:
        policy = state_policy(conservative_weight=weight)
        opt = policy.make_optimizer()
        for _ in range(100):
            loss, _ = policy.td3_loss(**b, bc_weight=1.0)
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


@pytest.mark.slow
def test_pixel_mode_trains_on_frozen_encoder_features_and_reloads_without_the_encoder(tmp_path):
    from lerobot_o2o.encoders.checkpoint import save_encoder
    from lerobot_o2o.encoders.config import CurlConfig
    from lerobot_o2o.encoders.model import PixelEncoder
    from lerobot_o2o.rl.trainer import train

    curl = CurlConfig(num_filters=4, feature_dim=16, updates=0)  # tiny and untrained: this tests plumbing
    save_encoder(PixelEncoder(curl), curl, tmp_path / "encoder")
    cfg = small_config(tmp_path / "run", num_crops=2)
    cfg.online_steps, cfg.checkpoint_every = 20, 20
    cfg.eval.every, cfg.eval.episodes = 20, 1
    cfg.policy.offline_steps, cfg.policy.transition_steps = 5, 10
    cfg.policy.encoder_path = str(tmp_path / "encoder")
    out = train(cfg)
    policy_dir = out / "policy"

    shutil.rmtree(tmp_path / "encoder")  # the saved policy carries the encoder's config and weights
    policy = O2OTD3Policy.from_pretrained(policy_dir)
    assert policy.obs_dim == 16 + 10  # CURL features + the robot's proprioception
    assert sorted(policy.config.input_features) == [
        "observation.images.global",
        "observation.images.goal",
        "observation.images.wrist",
        "observation.state",  # never the privileged environment_state in pixel mode
    ]
    images = {k: torch.rand(2, 3, 100, 100) for k in policy.config.camera_keys}
    action = policy.select_action({**images, "observation.state": torch.zeros(2, 10)})
    assert action.shape == (2, 4)


def test_critic_only_update_leaves_actor_and_targets_alone():
    policy = state_policy()
    b = feature_batch()
    loss, info = policy.td3_loss(**b, bc_weight=1.0, update_actor=False)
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
    loss, info = policy.td3_loss(**b, bc_weight=1.0, offline=True)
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
    _, online = policy.td3_loss(**b, bc_weight=0.0, offline=False)  # online: plain TD3 again
    assert "critic_loss" in online


def test_td3_offline_objective_has_no_bc_term_at_any_time():
    policy = state_policy(offline_objective="td3", offline_steps=100, transition_steps=0)
    assert policy.bc_weight(1) == 0.0 and policy.bc_weight(100) == 0.0 and policy.bc_weight(101) == 0.0
    assert policy.schedule_values(50)["phase"] == "offline"
    assert state_policy().bc_weight(1) == 1.0  # the paper's f(t)
    with pytest.raises(ValueError, match="offline_objective='cql'"):
        state_policy(offline_objective="cql")


def test_updates_per_step_keeps_the_schedule_on_env_steps(tmp_path):
    from lerobot_o2o.rl.trainer import train

    out = train(small_config(tmp_path / "run", updates_per_step=2))
    rows = [json.loads(line) for line in (out / "eval.jsonl").read_text().splitlines()]
    assert rows[1]["bc_weight"] == pytest.approx(0.25)  # t = 20 offline + 30 env steps, as with 1 update
    assert rows[-1]["update"] == 20 + 2 * 60


def test_demo_resets_start_that_share_of_episodes_from_demo_states_and_count_them_apart(tmp_path):
    from lerobot_o2o.rl.trainer import train

    out = train(small_config(tmp_path / "run", demo_reset_ratio=1.0))
    rows = [json.loads(line) for line in (out / "eval.jsonl").read_text().splitlines()]
    # the one episode that ended (at env step 50) started from a demo state; evaluations are unchanged
    assert rows[-1]["explore_episodes"] == 0 and rows[-1]["explore_demo_start_episodes"] == 1
    assert "explore_success" not in rows[-1] and rows[-1]["explore_demo_start_success"] in (0.0, 1.0)
    states = np.load(out / "checkpoint" / "buffer.npz")["states"]
    demos, first_online = states[:500], states[500]  # (the 10 demos' 500 frames come first)
    assert np.abs(demos - first_online).max(axis=1).min() < 2e-3  # it is one of the demos' frames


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


def test_online_episodes_end_at_fetchs_time_limit(smoke_run):
    # 60 online steps: one 50-step episode, then a new one (its own reset frame). The env is built
    # directly, which has no time limit of its own: without the trainer's TimeLimit it was one long episode.
    with np.load(smoke_run / "checkpoint" / "buffer.npz") as buffer:
        frames, demo_frames = len(buffer["states"]), 500  # 10 demo episodes x 50 frames
        online = ~buffer["is_demo"]
        starts = buffer["obs_idx"][online][1:] != buffer["next_idx"][online][:-1]
    assert frames == demo_frames + 1 + 60 + 1
    assert np.flatnonzero(starts).tolist() == [49]  # the 51st online transition starts a new episode


def test_a_checkpoint_from_before_a_field_existed_compares_equal():
    from dataclasses import asdict

    from lerobot_o2o.encoders import CurlConfig
    from lerobot_o2o.rl.checkpoint import current_defaults as _current_defaults
    from lerobot_o2o.rl.trainer import TrainConfig, resolved_config

    defaults = resolved_config(TrainConfig())
    today = {**defaults, "policy": {**defaults["policy"], "encoder_config": asdict(CurlConfig())}}
    older = json.loads(json.dumps(today))
    del older["extend"], older["policy"]["privileged_environment_state"]
    del older["policy"]["encoder_config"]["readout"], older["policy"]["encoder_config"]["action_weight"]
    assert _current_defaults(older, defaults) == _current_defaults(today, defaults) == today
    changed = json.loads(json.dumps(today))
    changed["policy"]["alpha"] = 0.5  # a real change still shows
    assert _current_defaults(changed, defaults)["policy"]["alpha"] == 0.5
    # the migration is said: the fields an older checkpoint lacks are listed (and logged on resume)
    from lerobot_o2o.rl.checkpoint import missing_fields as _missing_fields

    assert sorted(_missing_fields(older, defaults)) == ["extend", "policy.privileged_environment_state"]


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
    from lerobot_o2o.policies.feature_policy import CriticEnsemble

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
    _, online = policy.td3_loss(**b, bc_weight=1.0, is_demo=demo, after_handover=True)
    assert online["bc_mse"] == pytest.approx((sq * prefers_demo).mean().item(), rel=1e-5)
    assert online["bc_kept"] == pytest.approx(prefers_demo.float().mean().item())  # all 64 are demos
    policy.num_updates.zero_()
    _, offline = policy.td3_loss(**b, bc_weight=1.0, is_demo=demo, offline=True)
    assert offline["bc_mse"] == pytest.approx(sq.mean().item(), rel=1e-5)  # offline: no filter
    policy.num_updates.zero_()
    _, transition = policy.td3_loss(**b, bc_weight=0.5, is_demo=demo)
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
    _, info = policy.td3_loss(b["obs"], b["action"], b["reward"], b["next_obs"], b["terminal"], 0.0)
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


def test_bc_weight_floor_keeps_the_bc_term_online_and_leaves_exploration_to_the_schedule():
    policy = state_policy(bc_weight_floor=0.5, offline_steps=10, transition_steps=10)
    assert [policy.bc_weight(t) for t in (5, 15, 30)] == [1.0, 0.5, 0.5]
    assert policy.schedule.exploration_scale(30) == 1.0
    with pytest.raises(ValueError, match="bc_weight_floor"):
        state_policy(bc_weight_floor=2.0)


def test_state_statistics_are_fitted_to_the_demo_frames_relative_positions_included():
    policy = O2OTD3Policy(state_config(O2OTD3Config, relative_positions=True))
    g = torch.Generator().manual_seed(0)
    gripper = torch.rand(200, 3, generator=g)
    raw = torch.zeros(200, 16)
    raw[:, :3] = gripper
    raw[:, 10:13] = gripper + 0.02 * torch.randn(200, 3, generator=g)  # the block stays near the gripper
    raw[:, 13:16] = 1.0  # one goal
    policy.state_input.fit(raw)
    block_minus_gripper = raw[:, 10:13] - raw[:, :3]
    torch.testing.assert_close(policy.state_input.std[16:19], block_minus_gripper.std(0, correction=0))
    assert policy.state_input.std[16:19].max() < 0.03 < policy.state_input.std[10:13].min()
    assert policy.state_input.std[13:16].min() == pytest.approx(0.01)  # constant: the floor
    torch.testing.assert_close(policy.state_input.mean[:16], raw.mean(0))


def test_a_checkpoint_with_a_field_the_code_no_longer_has_resumes_and_says_so(caplog):
    from lerobot_o2o.rl.checkpoint import check_continuation
    from lerobot_o2o.rl.trainer import TrainConfig, resolved_config

    now = resolved_config(TrainConfig())
    saved = json.loads(json.dumps(now))
    saved["policy"]["a_removed_toggle"] = False
    assert check_continuation(Path("ckpt"), saved, now, now, 10, branching=False, extend=False) == {}
    assert "policy.a_removed_toggle" in caplog.text
    changed = json.loads(json.dumps(saved))
    changed["policy"]["alpha"] = 0.1
    with pytest.raises(ValueError, match=r"the config changed \(policy.alpha\)"):
        check_continuation(Path("ckpt"), changed, now, now, 10, branching=False, extend=False)


def test_the_env_in_its_own_process_gives_the_same_run_and_reports_the_collection_ceiling(
    smoke_run, tmp_path
):
    # the smoke run steps its env in this process (auto, from true state); here a child process steps it,
    # overlapped with the updates, and the mid-episode checkpoint (env step 30) snapshots it through the pipe
    from lerobot_o2o.rl.trainer import train

    cfg = small_config(tmp_path / "run", env_process=True)
    out = train(cfg)
    rows = [json.loads(line) for line in (out / "eval.jsonl").read_text().splitlines()]
    uninterrupted = [json.loads(line) for line in (smoke_run / "eval.jsonl").read_text().splitlines()]
    assert rows == uninterrupted
    summary = json.loads((out / "summary.json").read_text())
    local = json.loads((smoke_run / "summary.json").read_text())
    assert summary["env_process"] is True and local["env_process"] is False
    for s in (summary, local):  # render+physics alone is faster than the whole loop
        assert s["env_ceiling_steps_per_s"] > s["collection_env_steps_per_s"] >= s["online_env_steps_per_s"]
        assert 0 < s["collection_share"] < 1


def test_a_failing_env_process_says_what_failed():
    import functools

    from lerobot_o2o.rl.collector import EnvProcess
    from lerobot_o2o.rl.evaluate import make_policy_env

    cfg = state_config(O2OTD3Config)
    env = EnvProcess(functools.partial(make_policy_env, "reach", cfg))
    try:
        env.reset(seed=0)
        env.step_async(np.zeros(3))  # the env wants (4,) actions
        with pytest.raises(RuntimeError, match=r"(?s)failed in 'step'.*shape \(4,\)"):
            env.step_wait()
        env.step_async(np.zeros(4))  # and it still serves the next step
        assert env.step_wait()[0]["agent_pos"].shape == (10,)
    finally:
        env.close()


def test_evaluation_episodes_in_the_env_process_equal_those_in_this_one():
    import functools

    from lerobot_o2o.rl.collector import EnvProcess
    from lerobot_o2o.rl.evaluate import evaluate, make_policy_env

    make = functools.partial(make_policy_env, "push", state_config(O2OTD3Config))

    seen: list[np.ndarray] = []

    def act(obs):  # closed loop, toward the block and through it; records what the policy is shown
        seen.append(np.concatenate([obs["agent_pos"], obs["environment_state"]], axis=1))
        toward = obs["environment_state"][:, :3] - obs["agent_pos"][:, :3]
        return np.concatenate([np.clip(20 * toward, -1, 1), np.zeros((len(toward), 1))], axis=1)

    local = evaluate([make(), make(), make()], act, episodes=5, seed=3)
    local_seen, seen[:] = list(seen), []
    process = EnvProcess(make, num_eval_envs=2)
    try:
        split = evaluate([make(), *process.eval_envs()], act, episodes=5, seed=3)
    finally:
        process.close()
    assert split.per_episode == local.per_episode and split.stages == local.stages
    assert set(split.stages) == {"touched", "moved_to_goal", "at_goal"} and split.stages["touched"] > 0
    assert len(seen) == len(local_seen) == 100  # two waves (3 + 2 episodes) of 50 steps
    for a, b in zip(seen, local_seen, strict=True):  # the same observations, step by step, episode by episode
        np.testing.assert_array_equal(a, b)


def _rows_match(rows: list[dict], expected: list[dict]) -> None:
    """Eval rows equal: every episode's outcome exactly, the float means within rounding (the eval process
    acts on one torch thread, the run's may use two)."""
    assert [r.keys() for r in rows] == [r.keys() for r in expected]
    for row, other in zip(rows, expected, strict=True):
        assert row["per_episode"] == other["per_episode"]
        for key, value in row.items():
            if isinstance(value, float):
                assert value == pytest.approx(other[key], rel=1e-5, abs=1e-6), key
            elif key != "per_episode":
                assert value == other[key], key


def test_background_evaluations_give_the_same_eval_log_and_a_resume_re_runs_the_one_after_its_checkpoint(
    smoke_run, tmp_path, monkeypatch
):
    # evaluations in their own process while training goes on (auto from pixels; here from true state):
    # killed after the checkpoint at env step 30, which precedes that step's evaluation (then in flight),
    # and resumed: the resumed run evaluates step 30 with the checkpoint's weights, and the whole eval log
    # equals the uninterrupted run's, which evaluated in this process
    from lerobot_o2o.rl import checkpoint
    from lerobot_o2o.rl import trainer as trainer_module

    cfg = small_config(tmp_path / "run")
    cfg.eval.background = True
    real_update, calls = trainer_module.Trainer.update, {"n": 0}

    def dying_update(self, t):
        calls["n"] += 1
        if calls["n"] == 20 + 45:
            raise KeyboardInterrupt
        return real_update(self, t)

    monkeypatch.setattr(trainer_module.Trainer, "update", dying_update)
    with pytest.raises(KeyboardInterrupt):
        trainer_module.train(cfg)
    ckpt = checkpoint.read(tmp_path / "run" / "checkpoint")
    assert ckpt["env_steps"] == 30 and [r["env_step"] for r in ckpt["eval_rows"]] == [0]
    monkeypatch.setattr(trainer_module.Trainer, "update", real_update)
    cfg.resume = True
    out = trainer_module.train(cfg)
    rows = [json.loads(line) for line in (out / "eval.jsonl").read_text().splitlines()]
    uninterrupted = [json.loads(line) for line in (smoke_run / "eval.jsonl").read_text().splitlines()]
    assert [r["env_step"] for r in rows] == [0, 30, 60]
    _rows_match(rows, uninterrupted)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["eval_background"] is True and summary["final_success"] == rows[-1]["success"]


def test_a_failing_evaluation_process_says_what_failed():
    import functools

    from lerobot_o2o.rl.eval_process import EvalProcess
    from lerobot_o2o.rl.evaluate import make_policy_env

    policy = state_policy()
    process = EvalProcess(functools.partial(make_policy_env, "reach", policy.config), 1, policy.config, None)
    try:
        process.submit("step 7", {"actor.0.weight": torch.zeros(3, 3)}, episodes=1, seed=0)
        with pytest.raises(RuntimeError, match=r"(?s)failed at 'step 7'.*state_dict"):
            process.wait()
        process.submit("step 8", policy.state_dict(), episodes=1, seed=0)  # and it still serves the next
        tag, result, _ = process.wait()
        assert tag == "step 8" and result.episodes == 1
    finally:
        process.close()


@pytest.mark.parametrize("which", ["env", "eval"])
def test_a_child_process_that_dies_names_itself_and_the_flag_that_avoids_it(which):
    # the child cannot build its envs (no such task) and dies: the next request says which process exited,
    # with its exit code, and the flag that keeps its work in the trainer's process (not a bare EOFError)
    import functools

    from lerobot_o2o.rl.collector import EnvProcess
    from lerobot_o2o.rl.eval_process import EvalProcess
    from lerobot_o2o.rl.evaluate import make_policy_env

    policy = state_policy()
    make = functools.partial(make_policy_env, "no_such_task", policy.config)
    if which == "env":
        process = EnvProcess(make)
        request, expected = (
            (lambda: process.reset(seed=0)),
            r"env process exited before 'reset'.*--env_process=false",
        )
    else:
        process = EvalProcess(make, 1, policy.config, None)
        request = lambda: (process.submit("step 3", policy.state_dict(), episodes=1, seed=0), process.wait())  # noqa: E731
        expected = r"evaluation process exited (before|while) evaluating 'step 3'.*--eval.background=false"
    try:
        with pytest.raises(RuntimeError, match=rf"(?s){expected}") as error:
            request()
        assert "exit code 1" in str(error.value)
    finally:
        process.close()
