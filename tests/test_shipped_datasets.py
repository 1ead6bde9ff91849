"""The datasets shipped under datasets/ load offline with plain LeRobot and are what the README says."""

import json
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_o2o.data.record import RECORDING_INFO

DATASETS = Path(__file__).resolve().parents[1] / "datasets"
NAMES = [
    f"{task}_{mode}" for task in ("reach", "push", "pick_and_place") for mode in ("expert", "non_expert")
]


@pytest.mark.parametrize("name", NAMES)
def test_shipped_dataset_loads_offline_with_ten_three_camera_episodes(name):
    ds = LeRobotDataset(f"lerobot_o2o/{name}", root=DATASETS / name, video_backend="pyav")
    assert ds.num_episodes == 10 and ds.num_frames == 500
    assert ds.meta.camera_keys == [f"observation.images.{c}" for c in ("global", "wrist", "goal")]
    assert ds[0]["observation.images.goal"].shape == (3, 100, 100)
    success = list(ds.meta.episodes["success"])
    if name.endswith("_non_expert"):
        assert sum(success) == 2  # ~20%, as the non-expert's measured rate (experiments/non_expert_seeds.py)
    else:
        assert all(success)
    info = json.loads((DATASETS / name / RECORDING_INFO).read_text())
    assert info["spec"]["image_size"] == 100 and info["episodes"] == 10


@pytest.mark.slow
def test_shipped_frames_match_this_simulator():
    # Same-seed renders differ between MuJoCo versions: the pinned version must reproduce the shipped pixels.
    from lerobot_o2o.envs import O2OFetchEnv

    ds = LeRobotDataset("lerobot_o2o/push_expert", root=DATASETS / "push_expert", video_backend="pyav")
    seed = int(ds.meta.episodes["seed"][0])
    env = O2OFetchEnv("push", image_size=100)
    obs, _ = env.reset(seed=seed)
    env.close()
    for camera in ("global", "wrist", "goal"):
        stored = (
            (ds[0][f"observation.images.{camera}"].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
        )
        np.testing.assert_array_equal(stored, obs["pixels"][camera])
