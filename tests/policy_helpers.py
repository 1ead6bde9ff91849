"""Helpers the policy tests share: state-mode features and policies, random feature batches, a lerobot-eval run."""

from pathlib import Path

import torch
from lerobot.configs import FeatureType, PolicyFeature

STATE_INPUTS = {
    "observation.state": PolicyFeature(FeatureType.STATE, (10,)),
    "observation.environment_state": PolicyFeature(FeatureType.ENV, (6,)),
}
ACTION_OUTPUT = {"action": PolicyFeature(FeatureType.ACTION, (4,))}


def state_config(config_class, **kwargs):
    """A state-mode policy config (16-d observation features, 4-d actions) on the CPU."""
    return config_class(
        device="cpu", push_to_hub=False, input_features=STATE_INPUTS, output_features=ACTION_OUTPUT, **kwargs
    )


def feature_batch(n=32, seed=0):
    """Random transitions on 16-d features, all rewards -1, no terminals."""
    g = torch.Generator().manual_seed(seed)
    return {
        "obs": torch.randn(n, 16, generator=g),
        "action": torch.rand(n, 4, generator=g) * 2 - 1,
        "reward": -torch.ones(n),
        "next_obs": torch.randn(n, 16, generator=g),
        "terminal": torch.zeros(n),
    }


def run_lerobot_eval(policy_path: Path, output_dir: Path, episodes: int, *env_flags: str) -> None:
    """``lerobot-eval`` of a saved policy on o2o_fetch Reach (CPU, one env); asserts that it ran ``episodes``
    episodes (its eval_info.json)."""
    from lerobot_o2o.rl.evaluate import run_lerobot_eval as lerobot_eval

    overall = lerobot_eval(policy_path, "reach", output_dir, episodes, extra_args=env_flags)
    assert overall["n_episodes"] == episodes


def lerobot_eval_in_process(policy_path: Path, task: str, output_dir: Path, episodes: int, seed: int, *flags):
    """LeRobot's ``lerobot-eval`` (its ``eval_main``, parsing the command's flags) in this process, CPU, one
    env: the ``overall`` of its eval_info.json. Skips a LeRobot start-up per call (~8 s); the tests of the
    command itself (a damaged folder, a trained policy) still start it."""
    import json
    import sys
    from unittest import mock

    from lerobot.scripts import lerobot_eval

    import lerobot_policy_o2o  # noqa: F401  (what lerobot-eval's plugin discovery imports)
    from lerobot_o2o.rl.evaluate import lerobot_eval_flags

    argv = lerobot_eval_flags(policy_path, task, output_dir, episodes, seed, flags)
    with mock.patch.object(sys, "argv", ["lerobot-eval", *argv]):
        lerobot_eval.eval_main()  # its path arguments are read from sys.argv, as the command gives them
    return json.loads((Path(output_dir) / "eval_info.json").read_text())["overall"]


def state_policy(**kwargs):
    """A freshly initialised (seed 0) state-mode O2O-TD3 policy with ``kwargs`` as config fields."""
    from lerobot_o2o.policies.o2o_td3.configuration_o2o_td3 import O2OTD3Config
    from lerobot_o2o.policies.o2o_td3.modeling_o2o_td3 import O2OTD3Policy

    torch.manual_seed(0)
    return O2OTD3Policy(state_config(O2OTD3Config, **kwargs))


def at(policy, phase: str, f: float | None = None) -> int:
    """A schedule time of ``policy`` in ``phase``: "offline" (t = 1), "transition" (where f(t) = ``f``; by
    default its first step) or "online" (f(t) = 0)."""
    n, d = policy.config.offline_steps, policy.config.transition_steps
    if phase == "offline":
        return 1
    if phase == "online":
        return n + d
    return n + 1 if f is None else n + round((1.0 - f) * d)


def loss_batch(b, **fields):
    """A feature batch (``policies.batch.Batch``) from :func:`feature_batch`'s dict and further fields."""
    from lerobot_o2o.policies.batch import Batch

    return Batch(**b, **fields)
