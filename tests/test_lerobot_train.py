"""LeRobot's own CLIs on O2O-TD3: lerobot-train runs the offline phase, a run goes online from its
checkpoint, lerobot-eval evaluates a trained policy."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from policy_helpers import run_lerobot_eval
from trainer_helpers import REACH, small_config

import lerobot_policy_o2o  # noqa: F401  (registers o2o_td3)
from lerobot_o2o.policies.o2o_td3.modeling_o2o_td3 import O2OTD3Policy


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
        "--batch_size=8",  # LeRobot's default 4 loader workers: the plugin loads in process instead
        "--save_freq=3",
        "--policy.push_to_hub=false",
        "--policy.device=cpu",
        f"--output_dir={out}",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "frames are held in memory, so they load in the training process" in proc.stdout + proc.stderr
    return out / "checkpoints" / "000003" / "pretrained_model"


@pytest.mark.slow
def test_lerobot_train_runs_the_offline_phase_without_a_discovery_flag(lerobot_train_model):
    loaded = O2OTD3Policy.from_pretrained(lerobot_train_model)
    assert int(loaded.num_updates) == 3  # update() ran after every optimizer step
    # a state policy's inputs are the states: lerobot-train loaded no camera column for it
    assert list(loaded.config.input_features) == ["observation.state", "observation.environment_state"]
    # the in-memory frames loaded in the training process, and the saved config says so
    assert json.loads((lerobot_train_model / "train_config.json").read_text())["num_workers"] == 0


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


@pytest.mark.slow
def test_lerobot_eval_evaluates_the_trained_policy(smoke_run, tmp_path):
    run_lerobot_eval(smoke_run / "policy", tmp_path / "eval", 2, "--env.obs_type=state")
