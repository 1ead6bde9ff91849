"""LeRobot finds the package by itself and builds its envs (``--env.type=o2o_fetch``)."""

import subprocess
import sys

import numpy as np
import pytest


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
