"""Helpers the policy tests share: state-mode features, random feature batches, a lerobot-eval run."""

import subprocess
import sys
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
    """``lerobot-eval`` of a saved policy on o2o_fetch Reach (CPU, one env) in a subprocess; asserts that it
    ran ``episodes`` episodes."""
    cmd = [
        str(Path(sys.executable).parent / "lerobot-eval"),
        f"--policy.path={policy_path}",
        "--env.type=o2o_fetch",
        "--env.task=reach",
        *env_flags,
        f"--eval.n_episodes={episodes}",
        "--eval.batch_size=1",
        "--policy.device=cpu",
        f"--output_dir={output_dir}",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"'n_episodes': {episodes}" in proc.stdout + proc.stderr
