"""A policy folder that cannot work is refused in one line naming the file, or the input, and what differs:
a truncated or mismatched ``model.safetensors``, a tensor missing from it (LeRobot's strict=False loading
would keep its random initialisation), an env of another task or image size, under ``lerobot-eval`` too."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import lerobot_policy_o2o  # noqa: F401  (registers the LeRobot configs)
from lerobot_o2o.errors import ConfigError
from lerobot_o2o.policies.o2o_td3.modeling_o2o_td3 import O2OTD3Policy

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"


def _copy(name: str, tmp_path: Path) -> Path:
    return Path(shutil.copytree(MODELS / name, tmp_path / name))


def _refused(folder: Path, message: str) -> str:
    with pytest.raises(ConfigError) as error:
        O2OTD3Policy.from_pretrained(folder)
    text = str(error.value)
    assert message in text and "\n" not in text, text
    return text


def test_a_truncated_weights_file_is_named(tmp_path):
    folder = _copy("reach_state", tmp_path)
    weights = folder / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[: weights.stat().st_size // 2])
    _refused(folder, f"{weights} cannot be read (")


def test_weights_of_another_policy_are_refused_with_the_shapes_that_differ(tmp_path):
    folder = _copy("reach_state", tmp_path)
    shutil.copy(MODELS / "pick_and_place_state" / "model.safetensors", folder / "model.safetensors")
    text = _refused(
        folder, f"{folder / 'model.safetensors'} does not fit the policy its config.json describes"
    )
    assert "in the file" in text and "by config.json" in text


def test_a_tensor_missing_from_the_weights_is_refused_not_left_at_its_random_init(tmp_path):
    from safetensors.torch import load_file, save_file

    folder = _copy("reach_state", tmp_path)
    weights = load_file(folder / "model.safetensors")
    dropped = sorted(weights)[0]
    save_file({k: v for k, v in weights.items() if k != dropped}, folder / "model.safetensors")
    _refused(folder, f"missing ['{dropped}']")


def test_every_shipped_policy_loads_strictly():
    for folder in sorted(MODELS.iterdir()):
        if (folder / "model.safetensors").is_file():
            policy = O2OTD3Policy.from_pretrained(folder)
            assert int(policy.num_updates) > 0, folder


def test_an_env_of_another_task_or_image_size_is_named_when_acting():
    state = O2OTD3Policy.from_pretrained(MODELS / "pick_and_place_state")
    reach_obs = {"observation.state": torch.zeros(1, 10), "observation.environment_state": torch.zeros(1, 6)}
    with pytest.raises(
        ConfigError, match=r"has 6 values, this policy was trained on 15 .*--env\.task=pick_and_place"
    ):
        state.select_action(reach_obs)
    pixels = O2OTD3Policy.from_pretrained(MODELS / "reach_pixels")
    obs = {k: torch.zeros(1, 3, 100, 100) for k in pixels.config.camera_keys}
    obs["observation.state"] = torch.zeros(1, 10)
    with pytest.raises(
        ConfigError, match=r"is 100x100 px, this policy's encoder reads 64x64: .*--env\.image_size=64"
    ):
        pixels.select_action(obs)
    obs = {k: torch.zeros(1, 3, 64, 64) for k in pixels.config.camera_keys}
    obs["observation.state"] = torch.zeros(1, 10)
    assert np.isfinite(pixels.select_action(obs).numpy()).all()  # its own inputs act
    # the goal as a command: an env without the goal columns is named with the flags that give them
    command = O2OTD3Policy.from_pretrained(MODELS / "pick_and_place_pixels")
    obs = {k: torch.zeros(1, 3, 64, 64) for k in command.config.camera_keys}
    obs["observation.state"] = torch.zeros(1, 10)
    with pytest.raises(
        ConfigError,
        match=r"no observation.environment_state, which this policy reads .*--env\.obs_type=pixels_agent_pos_env_state",
    ):
        command.select_action(obs)


@pytest.mark.slow
def test_lerobot_eval_on_a_damaged_policy_folder_says_so_in_one_line(tmp_path):
    folder = _copy("reach_state", tmp_path)
    weights = folder / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:100])
    lerobot_eval = Path(sys.executable).with_name("lerobot-eval")
    result = subprocess.run(
        [
            str(lerobot_eval),
            f"--policy.path={folder}",
            "--env.type=o2o_fetch",
            "--env.task=reach",
            "--env.obs_type=state",
            "--eval.n_episodes=1",
            "--eval.batch_size=1",
            "--policy.device=cpu",
            f"--output_dir={tmp_path / 'eval'}",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 1
    assert "Traceback" not in result.stderr
    errors = [line for line in result.stderr.splitlines() if "error:" in line]
    assert errors == [errors[0]] and errors[0].startswith(f"lerobot-eval: error: {weights} cannot be read"), (
        errors
    )


def _as_saved_before_trials(folder: Path) -> dict:
    """Rewrite ``folder``'s config.json in the layout before the ``trials`` sub-config (the experimental
    switches at the top level, and ``reward_range``); returns the current layout's dict."""
    import json

    current = json.loads((folder / "config.json").read_text())
    old = {k: v for k, v in current.items() if k != "trials"} | current["trials"]
    (folder / "config.json").write_text(json.dumps(old | {"reward_range": [-1.0, 0.0]}))
    return current


def test_a_policy_folder_saved_before_the_trials_sub_config_loads_and_migrates_to_the_same_policy(tmp_path):
    import json

    from lerobot_o2o.policies.migrate import main as migrate

    folder = _copy("pick_and_place_state", tmp_path)
    current = _as_saved_before_trials(folder)
    shipped = O2OTD3Policy.from_pretrained(MODELS / "pick_and_place_state")
    loaded = O2OTD3Policy.from_pretrained(folder)  # upgraded in memory, the file left as it was
    assert loaded.config == shipped.config and "reward_range" in (folder / "config.json").read_text()
    for (name, a), (_, b) in zip(shipped.state_dict().items(), loaded.state_dict().items(), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0, msg=name)
    migrate([str(folder)])  # for lerobot-eval, whose parser is LeRobot's: the file rewritten in place
    assert json.loads((folder / "config.json").read_text()) == current
    migrate([str(folder)])  # a current folder is left as it is


def test_a_policy_folder_with_another_reward_range_is_refused_in_one_line(tmp_path):
    import json

    from lerobot_o2o.policies.migrate import migrate_folder

    folder = _copy("reach_state", tmp_path)
    _as_saved_before_trials(folder)
    config = json.loads((folder / "config.json").read_text())
    (folder / "config.json").write_text(json.dumps(config | {"reward_range": [0.0, 1.0]}))
    before = (folder / "config.json").read_text()
    with pytest.raises(ConfigError, match=r"reward_range=\[0.0, 1.0\], which O2O-TD3 no longer takes"):
        migrate_folder(folder)
    assert (folder / "config.json").read_text() == before  # nothing written
    _refused(folder, "no longer takes")
