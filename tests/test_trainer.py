"""The offline → online trainer's lifecycle: the eval log and outputs, checkpoints, resume, extend, branch,
the clock of the schedule, the refusals before any work (state observations: fast)."""

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from policy_helpers import state_config
from trainer_helpers import small_config, train_killed_at_update

import lerobot_policy_o2o  # noqa: F401  (registers o2o_td3)
from lerobot_o2o.policies.o2o_td3.configuration_o2o_td3 import O2OTD3Config
from lerobot_o2o.policies.o2o_td3.modeling_o2o_td3 import O2OTD3Policy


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
def test_killed_run_resumes_and_the_schedule_continues(smoke_run, tmp_path, monkeypatch):
    # killed inside the transition, after a checkpoint taken mid-episode (env step 30 of a 50-step
    # episode), and resumed: every evaluation equals the uninterrupted run's (smoke_run, the same config)
    from lerobot_o2o.rl import trainer as trainer_module

    cfg = small_config(tmp_path / "run")
    # after the checkpoint at env step 30, before the one at 60
    train_killed_at_update(cfg, monkeypatch, 20 + 45)
    cfg.resume = True
    out = trainer_module.train(cfg)
    rows = [json.loads(line) for line in (out / "eval.jsonl").read_text().splitlines()]
    assert [r["env_step"] for r in rows] == [0, 30, 60]
    assert rows[-1]["update"] == 80  # resumed at update 50 (env step 30), not from scratch
    assert int(O2OTD3Policy.from_pretrained(out / "policy").num_updates) == 80
    uninterrupted = [json.loads(line) for line in (smoke_run / "eval.jsonl").read_text().splitlines()]
    assert rows[1]["phase"] == "transition" and rows == uninterrupted


@pytest.mark.slow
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


@pytest.mark.slow
def test_resume_with_a_changed_config_is_refused(tmp_path):
    from lerobot_o2o.rl.trainer import train

    cfg = small_config(tmp_path / "run")
    train(cfg)
    cfg.resume, cfg.batch_size, cfg.policy.alpha = True, 64, 1.0
    with pytest.raises(ValueError, match=r"the config changed \(batch_size, policy\.alpha\)"):
        train(cfg)
    assert json.loads((tmp_path / "run" / "train_config.json").read_text())["batch_size"] == 32  # kept


def test_torch_threads_auto_follows_omp_num_threads_else_the_idle_cores_from_state_and_one_from_pixels(
    smoke_run, tmp_path, monkeypatch
):
    import os

    from lerobot_o2o.rl.config import torch_threads
    from lerobot_o2o.utils import threads

    summary = json.loads((smoke_run / "summary.json").read_text())
    assert 1 <= summary["torch_threads"] <= len(os.sched_getaffinity(0))  # the smoke run: torch_threads 0
    assert 0.0 < threads._own_load() <= len(os.sched_getaffinity(0)) + 0.5  # this test run has been busy
    state = small_config(tmp_path / "state")
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)  # (the suite sets it: tests/conftest.py)
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    # (load average, this process's own load, other processes' busy cores now) -> threads on 2 cores:
    # only the other processes' load counts, and the lower of the average and the instant
    for load, own, now, expected in (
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
        monkeypatch.setattr(threads, "_own_load", lambda own=own: own)
        monkeypatch.setattr(threads, "_busy_now", lambda now=now: now)
        assert torch_threads(state) == expected, (load, own, now)
    monkeypatch.undo()
    assert 0.0 <= threads._busy_now(0.05) <= (os.cpu_count() or 1) + 0.5  # /proc/stat: all of them
    pixels = small_config(tmp_path / "run")
    pixels.policy.encoder_path = "outputs/encoders/reach_expert"
    assert torch_threads(pixels) == 1
    pixels.torch_threads = 3
    assert torch_threads(pixels) == 3
    # a thread count the user set in OMP_NUM_THREADS is what auto takes (as torch's own default does)
    monkeypatch.setenv("OMP_NUM_THREADS", "2")
    pixels.torch_threads = 0
    assert torch_threads(state) == torch_threads(pixels) == 2
    monkeypatch.setenv("OMP_NUM_THREADS", "two")  # not a count: ignored
    assert torch_threads(pixels) == 1


@pytest.mark.slow
def test_extend_continues_a_finished_run_to_a_larger_budget_and_only_grows_it(smoke_run, tmp_path):
    from lerobot_o2o.rl.trainer import train

    shutil.copytree(smoke_run, tmp_path / "run")  # a finished 60-step run of small_config
    cfg = small_config(tmp_path / "run")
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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
def test_updates_per_step_keeps_the_schedule_on_env_steps(tmp_path):
    from lerobot_o2o.rl.trainer import train

    out = train(small_config(tmp_path / "run", updates_per_step=2))
    rows = [json.loads(line) for line in (out / "eval.jsonl").read_text().splitlines()]
    assert rows[1]["bc_weight"] == pytest.approx(0.25)  # t = 20 offline + 30 env steps, as with 1 update
    assert rows[-1]["update"] == 20 + 2 * 60


@pytest.mark.slow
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


@pytest.mark.slow
def test_pixel_mode_trains_on_frozen_encoder_features_and_reloads_without_the_encoder(tmp_path):
    from lerobot_o2o.encoders.checkpoint import save_encoder
    from lerobot_o2o.encoders.config import CurlConfig
    from lerobot_o2o.encoders.model import PixelEncoder
    from lerobot_o2o.rl.trainer import train

    curl = CurlConfig(num_filters=4, feature_dim=16, updates=0)  # tiny and untrained: this tests plumbing
    save_encoder(PixelEncoder(curl), curl, tmp_path / "encoder")
    cfg = small_config(tmp_path / "run", num_crops=2, env_process=False)  # child processes: their own tests
    cfg.eval.background = False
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
