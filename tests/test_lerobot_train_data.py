"""lerobot-train's data for this package's policies: only the columns the policy reads, decoded once, with
LeRobot's own sample layout and values."""

import pickle

import pytest
import torch
from trainer_helpers import REACH

import lerobot_policy_o2o  # noqa: F401  (registers o2o_td3)
from lerobot_o2o.errors import ConfigError
from lerobot_o2o.policies.lerobot_train_data import PolicyFrames, for_policy, read_keys
from lerobot_o2o.policies.o2o_td3.configuration_o2o_td3 import O2OTD3Config

CAMERAS = [f"observation.images.{c}" for c in ("global", "wrist", "goal")]
STATE = ["observation.state", "observation.environment_state"]


@pytest.fixture(scope="module")
def lerobot_dataset():
    from lerobot.datasets import LeRobotDataset

    # what lerobot-train's make_dataset builds for the policy: every observation column at deltas [0, 1]
    return LeRobotDataset(
        "lerobot_o2o/reach_expert", root=REACH, delta_timestamps={k: [0, 1 / 25] for k in CAMERAS + STATE}
    )


def encoder_at(path, cameras):
    from lerobot_o2o.encoders.checkpoint import save_encoder
    from lerobot_o2o.encoders.config import CurlConfig
    from lerobot_o2o.encoders.model import PixelEncoder

    curl = CurlConfig(cameras=cameras, num_filters=4, feature_dim=16, updates=0)
    save_encoder(PixelEncoder(curl), curl, path)
    return str(path)


def test_a_state_policy_reads_the_states_and_a_pixel_policy_its_encoders_cameras(tmp_path, lerobot_dataset):
    features = lerobot_dataset.meta.features
    assert read_keys(O2OTD3Config(), features) == STATE
    pixels = O2OTD3Config(encoder_path=encoder_at(tmp_path / "enc", ["global", "goal"]))
    assert read_keys(pixels, features) == [CAMERAS[0], CAMERAS[2], "observation.state"]  # use_agent_pos
    no_goal_view = {k: ft for k, ft in features.items() if k != CAMERAS[2]}
    with pytest.raises(ConfigError, match=r"reads \['observation.images.goal'\], which the dataset lacks"):
        read_keys(pixels, no_goal_view)


def test_policy_frames_give_lerobots_samples_of_the_columns_read(lerobot_dataset):
    keys = [CAMERAS[0], *STATE]
    frames = PolicyFrames(lerobot_dataset, keys)
    assert len(frames) == len(lerobot_dataset) == 500
    for idx in (0, 7, 49, 50, 499):  # episode starts and ends: the successor of a last frame is padded
        ours, theirs = frames[idx], lerobot_dataset[idx]
        assert set(theirs) - set(ours) == {k for k in CAMERAS[1:] for k in (k, f"{k}_is_pad")}
        for key, value in ours.items():
            if isinstance(value, str):
                assert value == theirs[key]
                continue
            assert value.dtype == theirs[key].dtype and torch.equal(value, theirs[key]), (idx, key)
    assert frames[49]["observation.state_is_pad"].tolist() == [False, True]
    assert frames[48]["observation.state_is_pad"].tolist() == [False, False]
    # the metadata lists only what the policy reads, so its input features are those
    assert frames.meta.camera_keys == [CAMERAS[0]]
    assert [k for k in frames.meta.features if k.startswith("observation.")] == keys
    assert lerobot_dataset.meta.camera_keys == CAMERAS  # the dataset itself is left as it was
    # lerobot-train's loader workers are spawned: each gets a pickled copy
    copy = pickle.loads(pickle.dumps(frames))
    assert all(torch.equal(copy[3][k], frames[3][k]) for k in keys)


def test_only_this_packages_policies_get_the_frames(lerobot_dataset):
    from lerobot.policies.act.configuration_act import ACTConfig

    assert isinstance(for_policy(lerobot_dataset, O2OTD3Config()), PolicyFrames)
    assert for_policy(lerobot_dataset, ACTConfig()) is lerobot_dataset
