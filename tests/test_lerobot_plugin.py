"""LeRobot finds the package by itself and builds its envs (``--env.type=o2o_fetch``)."""

import subprocess
import sys

import numpy as np
import pytest


@pytest.mark.slow
def test_plugin_discovery_registers_the_env_type_without_flags():
    # A fresh interpreter, exactly what lerobot-train / lerobot-eval do at start-up: no discover flag.
    code = (
        "from lerobot.utils.import_utils import register_third_party_plugins\n"
        "from lerobot.envs.configs import EnvConfig\n"
        "assert 'o2o_fetch' not in EnvConfig.get_known_choices()\n"
        "register_third_party_plugins()\n"
        "print(sorted(EnvConfig.get_known_choices()))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "'o2o_fetch'" in proc.stdout


def test_distribution_name_matches_lerobot_prefix_and_is_importable():
    import importlib
    import importlib.metadata

    names = {d.metadata["Name"] for d in importlib.metadata.distributions()}
    assert "lerobot_policy_o2o" in names
    importlib.import_module("lerobot_policy_o2o")


def test_lerobot_make_env_builds_three_camera_observations():
    from lerobot.envs.factory import make_env
    from lerobot.envs.utils import env_to_policy_features, preprocess_observation

    import lerobot_policy_o2o  # noqa: F401  (as discovery would)
    from lerobot_o2o.envs.configs import O2OFetchEnvConfig

    cfg = O2OFetchEnvConfig(task="push", image_size=64)
    assert cfg.gym_id == "lerobot_o2o/FetchPush-v4"
    features = env_to_policy_features(cfg)
    assert features["observation.images.goal"].shape == (3, 64, 64)
    assert features["observation.state"].shape == (10,)
    vec = make_env(cfg, n_envs=1)["o2o_fetch"][0]
    obs, _ = vec.reset(seed=0)
    batch = preprocess_observation(obs)
    assert set(batch) == {f"observation.images.{c}" for c in ("global", "wrist", "goal")} | {
        "observation.state"
    }
    assert batch["observation.images.wrist"].shape == (1, 3, 64, 64)
    _, reward, _, _, info = vec.step(np.zeros((1, 4), dtype=np.float32))
    assert reward.shape == (1,) and "is_success" in info
    assert vec.call("task_description")[0].startswith("Push the block")
    vec.close()


def test_env_config_state_mode_and_camera_subset():
    from lerobot_o2o.envs.configs import O2OFetchEnvConfig

    state = O2OFetchEnvConfig(task="reach", obs_type="state")
    assert set(state.features) == {"action", "agent_pos", "environment_state"}
    no_gsi = O2OFetchEnvConfig(task="reach", cameras=["global", "wrist"])
    assert "pixels/goal" not in no_gsi.features and "pixels/wrist" in no_gsi.features
    assert no_gsi.gym_kwargs["cameras"] == ("global", "wrist")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({"task": "slide"}, "unknown task 'slide'"), ({"cameras": ["side"]}, "invalid cameras")],
)
def test_env_config_rejects_bad_input(kwargs, message):
    from lerobot_o2o.envs.configs import O2OFetchEnvConfig

    with pytest.raises(ValueError, match=message):
        O2OFetchEnvConfig(**kwargs)


def test_a_policy_that_cannot_work_with_its_inputs_is_bad_input(tmp_path, monkeypatch):
    """What a policy built from a dataset's features refuses is an O2OError (one line in the CLIs, no
    traceback), and a missing encoder folder is reported as such without asking the Hub."""
    import huggingface_hub
    from lerobot.configs import FeatureType, PolicyFeature
    from policy_helpers import STATE_INPUTS, state_config

    from lerobot_o2o.errors import ConfigError, InputNotFoundError
    from lerobot_o2o.policies.o2o_td3 import O2OTD3Config
    from lerobot_o2o.policies.o2o_td3.modeling_o2o_td3 import O2OTD3Policy

    three_d = {"action": PolicyFeature(FeatureType.ACTION, (3,))}
    config = O2OTD3Config(
        device="cpu", push_to_hub=False, input_features=STATE_INPUTS, output_features=three_d
    )
    with pytest.raises(ConfigError, match=r"expects a \(4,\) 'action' feature"):
        O2OTD3Policy(config)
    agent_pos_only = state_config(O2OTD3Config, her_ratio=0.5)
    agent_pos_only.input_features = {"observation.state": STATE_INPUTS["observation.state"]}
    with pytest.raises(ConfigError, match="her_ratio relabels the goal"):
        O2OTD3Policy(agent_pos_only)
    with pytest.raises(ConfigError, match=r"the dataset statistics have no mean of observation\.state"):
        O2OTD3Policy(state_config(O2OTD3Config), dataset_stats={"observation.environment_state": {}})

    def no_hub(*args, **kwargs):
        raise AssertionError("asked the Hub")

    monkeypatch.setattr(huggingface_hub, "snapshot_download", no_hub)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "outputs").mkdir()
    pixels = O2OTD3Config(
        device="cpu",
        push_to_hub=False,
        encoder_path="outputs/encoders/nope",
        input_features={"observation.images.global": PolicyFeature(FeatureType.VISUAL, (3, 100, 100))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (4,))},
    )
    with pytest.raises(InputNotFoundError, match="no encoder folder 'outputs/encoders/nope'"):
        O2OTD3Policy(pixels)
