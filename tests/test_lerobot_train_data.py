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


def test_a_frozen_pixel_policy_gets_each_frames_crop_features_made_once_and_trains_on_them(
    tmp_path, lerobot_dataset
):
    from lerobot_o2o.encoders.checkpoint import save_encoder
    from lerobot_o2o.encoders.config import CurlConfig
    from lerobot_o2o.encoders.features import FrozenEncoder
    from lerobot_o2o.encoders.model import PixelEncoder
    from lerobot_o2o.policies.lerobot_train_data import FEATURES, NUM_CROPS
    from lerobot_o2o.policies.o2o_td3.modeling_o2o_td3 import O2OTD3Policy

    # max_shift 0: every "random" crop is the centre one, so a served feature is the frame's centre-crop feature
    curl = CurlConfig(cameras=["global", "goal"], num_filters=4, feature_dim=16, updates=0, max_shift=0)
    save_encoder(PixelEncoder(curl), curl, tmp_path / "enc")
    config = O2OTD3Config(encoder_path=str(tmp_path / "enc"), hidden_dims=[32, 32])
    frames = for_policy(lerobot_dataset, config)
    encoder = FrozenEncoder.from_pretrained(tmp_path / "enc")
    assert frames.features.shape == (500, NUM_CROPS, 16)
    item, theirs = frames[48], lerobot_dataset[48]
    assert not any(k.startswith("observation.images.") for k in item)  # features served, not frames
    expected = encoder({k: theirs[k] for k in (CAMERAS[0], CAMERAS[2])})  # centre crops of o_t, o_t+1
    assert torch.allclose(item[FEATURES], expected, atol=1e-5)
    assert item[f"{FEATURES}_is_pad"].tolist() == [False, False] and frames[49][f"{FEATURES}_is_pad"][1]
    # the policy's lerobot-train step reads them in place of encoding the frames: the same features
    config.input_features, config.output_features = None, None
    from lerobot.utils.feature_utils import dataset_to_policy_features

    features = dataset_to_policy_features(frames.meta.features)
    config.output_features = {k: f for k, f in features.items() if k == "action"}
    config.input_features = {k: f for k, f in features.items() if k != "action"}
    policy = O2OTD3Policy(config, frames.meta.stats)
    batch = torch.utils.data.default_collate([frames[i] for i in (3, 48, 49)])
    b = policy.lerobot_train_batch(batch)
    images = {k: torch.stack([lerobot_dataset[i][k] for i in (3, 48, 49)]) for k in (CAMERAS[0], CAMERAS[2])}
    direct = policy.observation_features(
        {**images, "observation.state": batch["observation.state"]}
    )  # (3, 2, D) through the policy's own encoder, centre crops
    assert torch.allclose(b.obs, direct[:, 0], atol=1e-5) and torch.allclose(
        b.next_obs, direct[:, 1], atol=1e-5
    )
    assert b.valid.tolist() == [True, True, False]
    loss, _ = policy.forward(batch)
    assert torch.isfinite(loss)


def test_lerobot_trains_loader_gets_a_batch_made_at_once_equal_to_collated_samples(lerobot_dataset):
    from lerobot.utils.collate import lerobot_collate_fn
    from torch.utils.data import default_collate

    frames = PolicyFrames(lerobot_dataset, [CAMERAS[0], *STATE])

    def assert_same(batch, order):
        expected = default_collate([frames[i] for i in order])
        assert set(batch) == set(expected)
        for key, value in expected.items():
            assert value == batch[key] if key == "task" else torch.equal(value, batch[key]), key

    indices = [49, 3, 450, 50, 7]
    rows = frames.__getitems__(indices)
    batch = default_collate(rows)
    assert batch["action"] is rows[0].batch["action"]  # returned as made, not restacked
    assert_same(batch, indices)
    assert_same(default_collate(rows[1:] + rows[:1]), indices[1:] + indices[:1])  # reordered: per key
    assert_same(lerobot_collate_fn(rows), indices)  # LeRobot's collate for datasets with language columns
    # through a DataLoader as lerobot-train builds it (its fetcher calls __getitems__)
    assert_same(next(iter(torch.utils.data.DataLoader(frames, batch_size=5, sampler=indices))), indices)
