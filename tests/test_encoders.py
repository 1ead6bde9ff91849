"""The CURL encoder: crops, the momentum update, learning, save/load, the pretraining CLI, errors, Hub round trip.

Everything runs on tiny configs (8 filters, 32-d features, batch 16) and a synthetic dataset of 88 px frames,
so the whole file stays well under a minute on 2 CPU cores.
"""

import json
import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from lerobot_o2o.encoders import CurlConfig, CurlModel, FrozenEncoder
from lerobot_o2o.encoders.augment import center_crop, random_crop
from lerobot_o2o.encoders.checkpoint import push_encoder
from lerobot_o2o.encoders.dataset import load_frames
from lerobot_o2o.encoders.model import CameraEncoder, PixelEncoder, SpatialSoftmax
from lerobot_o2o.encoders.pretrain import pretrain, write_output
from lerobot_o2o.scripts import pretrain as pretrain_cli

SIZE, CROP = 88, 84
CAMERAS = ["global", "wrist", "goal"]
TINY = {"image_size": SIZE, "crop_size": CROP, "feature_dim": 32, "num_filters": 8, "batch_size": 16}
TINY_ARGS = [f"--curl.{k}={v}" for k, v in TINY.items()]


def tiny_config(**overrides) -> CurlConfig:
    return CurlConfig(**{**TINY, "updates": 40, **overrides})


def synthetic_views(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, SIZE, SIZE, 3) uint8: 8x8 blocks of random colours, so two crops of a frame share most content."""
    blocks = rng.integers(0, 256, (n, 8, 8, 3), dtype=np.uint8)
    return np.kron(blocks, np.ones((1, 11, 11, 1), dtype=np.uint8))


def write_dataset(root, cameras=CAMERAS, episodes=2, frames=12, size=SIZE):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    image = {"dtype": "image", "shape": (size, size, 3), "names": ["height", "width", "channels"]}
    features = {
        **{f"observation.images.{c}": dict(image) for c in cameras},
        "observation.state": {"dtype": "float32", "shape": (10,), "names": None},
        "observation.environment_state": {"dtype": "float32", "shape": (6,), "names": None},
        "action": {"dtype": "float32", "shape": (4,), "names": None},
        "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
    }
    dataset = LeRobotDataset.create("o2o-tests/curl", fps=25, features=features, root=root, use_videos=False)
    rng = np.random.default_rng(0)
    for _ in range(episodes):
        views = {c: synthetic_views(rng, frames) for c in cameras}
        for t in range(frames):
            frame = {f"observation.images.{c}": views[c][t] for c in cameras}
            frame["observation.state"] = rng.standard_normal(10).astype(np.float32)
            frame["observation.environment_state"] = rng.standard_normal(6).astype(np.float32)
            frame["action"] = np.zeros(4, dtype=np.float32)
            frame["action"][3] = -float(t >= frames // 2 - 1)  # a close that holds a block from halfway
            if t >= frames // 2:
                frame["observation.state"][3:5] = 0.024
            # success from halfway
            frame["next.reward"] = np.array([-float(t < frames // 2)], dtype=np.float32)
            dataset.add_frame({**frame, "task": "test"})
        dataset.save_episode()
    dataset.finalize()
    return root


@pytest.fixture(scope="module")
def dataset_root(tmp_path_factory):
    return write_dataset(tmp_path_factory.mktemp("curl") / "synthetic")


@pytest.fixture(scope="module")
def frames(dataset_root):
    return load_frames(dataset_root, CAMERAS, SIZE)


@pytest.fixture(scope="module")
def trained(frames):
    return pretrain(tiny_config(), frames.stacked(CAMERAS), log_every=10, progress=False)


@pytest.fixture(scope="module")
def checkpoint(trained, tmp_path_factory):
    return write_output(trained, tmp_path_factory.mktemp("ckpt") / "encoder", data={"source": "synthetic"})


def _one_line(error: pytest.ExceptionInfo) -> str:
    message = str(error.value)
    assert "\n" not in message
    return message


# -- crops -------------------------------------------------------------------------------------------
def test_random_crop_takes_one_window_per_image_across_all_channels():
    images = torch.randint(0, 256, (2, 3, 9, 100, 100), dtype=torch.uint8)  # any leading shape
    crops = random_crop(images, CROP, torch.Generator().manual_seed(0))
    assert crops.shape == (2, 3, 9, CROP, CROP) and crops.dtype == torch.uint8
    for image, crop in zip(images.reshape(-1, 9, 100, 100), crops.reshape(-1, 9, CROP, CROP), strict=True):
        windows = image.unfold(1, CROP, 1).unfold(2, CROP, 1)  # (9, 17, 17, CROP, CROP)
        hits = (windows == crop[:, None, None]).flatten(3).all(-1).all(0).nonzero()
        assert len(hits) == 1  # the crop is exactly one window, the same for every channel


def test_query_and_key_crops_differ_and_are_reproducible():
    images = torch.randint(0, 256, (16, 9, 100, 100), dtype=torch.uint8)
    generator = torch.Generator().manual_seed(0)
    query, key = random_crop(images, CROP, generator), random_crop(images, CROP, generator)
    differs = (query != key).flatten(1).any(1)
    assert differs.float().mean() > 0.9  # 289 possible windows: an identical pair is rare
    again = torch.Generator().manual_seed(0)
    assert torch.equal(random_crop(images, CROP, again), query)


def test_center_crop_is_the_centred_window_every_time():
    images = torch.randint(0, 256, (4, 6, 100, 100), dtype=torch.uint8)
    crop = center_crop(images, CROP)
    assert torch.equal(crop, images[..., 8:92, 8:92]) and torch.equal(center_crop(images, CROP), crop)


def test_crop_larger_than_the_image_is_refused():
    with pytest.raises(ValueError, match="cannot crop 84x84 out of 80x80") as error:
        random_crop(torch.zeros(1, 3, 80, 80, dtype=torch.uint8), CROP)
    _one_line(error)


def test_max_shift_keeps_random_crops_near_the_centre_and_reaches_both_ends():
    # each pixel holds its own row * 100 + column, so a crop's first pixel tells where its window starts
    images = torch.arange(100 * 100).reshape(1, 1, 100, 100).repeat(400, 1, 1, 1)
    crops = random_crop(images, CROP, torch.Generator().manual_seed(0), max_shift=2)
    top, left = crops[:, 0, 0, 0] // 100, crops[:, 0, 0, 0] % 100
    assert set(top.tolist()) == set(left.tolist()) == {6, 7, 8, 9, 10}  # centre 8 +- 2, all reached
    assert torch.equal(random_crop(images, CROP, max_shift=0), center_crop(images, CROP))
    with pytest.raises(ValueError, match="max_shift=-1 must be >= 0"):
        CurlConfig(max_shift=-1)


def test_encoder_random_crops_follow_its_configured_max_shift():
    images = {
        c: torch.randint(0, 256, (8, 3, 100, 100), dtype=torch.uint8) for c in ("global", "wrist", "goal")
    }
    encoder = CameraEncoder(CurlConfig(max_shift=0))
    generator = torch.Generator().manual_seed(0)
    assert torch.equal(encoder(images, random_crop=True, generator=generator), encoder(images))


# -- the CURL model ------------------------------------------------------------------------------------
def test_default_encoder_is_the_ferm_architecture():
    config = CurlConfig()
    encoder = CurlModel(config).query_encoder
    assert [(c.in_channels, c.out_channels, c.kernel_size, c.stride) for c in encoder.convs] == [
        (9, 32, (3, 3), (2, 2)),
        *[(32, 32, (3, 3), (1, 1))] * 3,
    ]
    assert encoder.fc.in_features == 32 * 35 * 35 and encoder.fc.out_features == 256
    out = encoder(torch.zeros(2, 9, 84, 84, dtype=torch.uint8))
    assert out.shape == (2, 256)


@pytest.mark.parametrize("readout", ["flatten", "spatial_softmax"])
def test_channels_last_convs_compute_the_same_features_and_gradients(readout):
    torch.manual_seed(0)
    standard = PixelEncoder(tiny_config(readout=readout, strided_layers=2))
    nhwc = PixelEncoder(tiny_config(readout=readout, strided_layers=2, channels_last=True))
    nhwc.load_state_dict(standard.state_dict())
    crops = torch.randint(
        0, 256, (6, 9, CROP, CROP), dtype=torch.uint8, generator=torch.Generator().manual_seed(0)
    )
    out_standard, out_nhwc = standard(crops), nhwc(crops)
    # other kernels: the last bits differ
    torch.testing.assert_close(out_nhwc, out_standard, rtol=1e-4, atol=1e-5)
    out_standard.square().sum().backward()
    out_nhwc.square().sum().backward()
    for a, b in zip(standard.parameters(), nhwc.parameters(), strict=True):
        torch.testing.assert_close(b.grad, a.grad, rtol=1e-3, atol=1e-4 * a.grad.abs().max().item())


def test_spatial_softmax_reads_the_position_of_what_a_map_lights_up():
    readout = SpatialSoftmax(channels=1, side=5, num_keypoints=1)
    with torch.no_grad():
        readout.keypoints.weight.fill_(1.0)
        readout.log_temperature.fill_(math.log(0.01))  # sharp: the expectation sits on the brightest pixel
    maps = torch.zeros(2, 1, 5, 5)
    maps[0, 0, 1, 4] = 1.0  # row 1 (y = -0.5), column 4 (x = 1)
    maps[1, 0, 2, 2] = 1.0  # the centre
    assert torch.allclose(readout(maps), torch.tensor([[1.0, -0.5], [0.0, 0.0]]), atol=1e-4)


def test_spatial_softmax_equals_the_conv_softmax_it_computes_and_loads_a_saved_bias():
    torch.manual_seed(0)
    readout = SpatialSoftmax(channels=16, side=9, num_keypoints=8)
    with torch.no_grad():
        readout.log_temperature.fill_(0.3)
    bias = torch.randn(8)  # what encoders saved before the bias went: it shifts a whole map
    x = torch.relu(torch.randn(4, 16, 9, 9)).requires_grad_(True)
    maps = F.conv2d(x, readout.keypoints.weight, bias).flatten(2) / readout.log_temperature.exp()
    expected = (torch.softmax(maps, dim=-1) @ readout.grid).flatten(1)
    saved = {**readout.state_dict(), "keypoints.bias": bias}
    loaded = SpatialSoftmax(channels=16, side=9, num_keypoints=8)
    loaded.load_state_dict(saved)  # strict: the old key is taken, not reported unexpected
    out = loaded(x)
    torch.testing.assert_close(out, expected, rtol=1e-5, atol=1e-6)
    g = torch.randn_like(out)
    got = torch.autograd.grad((out * g).sum(), [x, loaded.keypoints.weight, loaded.log_temperature])
    want = torch.autograd.grad((expected * g).sum(), [x, readout.keypoints.weight, readout.log_temperature])
    for a, b in zip(got, want, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-6)


@pytest.mark.slow
def test_keypoint_encoder_has_its_readout_and_reloads_with_identical_features(frames, tmp_path):
    config = tiny_config(readout="spatial_softmax", num_keypoints=6, updates=4)
    result = pretrain(config, frames.stacked(CAMERAS), log_every=2, progress=False)
    encoder = result.model.query_encoder
    assert encoder.spatial_softmax is not None and encoder.fc.in_features == 2 * 6
    folder = write_output(result, tmp_path / "keypoints", data={"source": "synthetic"})
    assert "6 spatial-softmax keypoints, Linear + LayerNorm" in (folder / "README.md").read_text()
    loaded = FrozenEncoder.from_pretrained(folder)
    with torch.no_grad():
        expected = encoder(center_crop(frames.stacked(CAMERAS)[:4], CROP))
    assert torch.equal(loaded.encode({c: frames.images[c][:4] for c in CAMERAS}), expected)
    with pytest.raises(ValueError, match="readout='keypoints': choose one of flatten, spatial_softmax"):
        CurlConfig(readout="keypoints")


@pytest.mark.parametrize("name", ["action", "environment_state", "hindsight_goal"])
@pytest.mark.slow
def test_an_auxiliary_head_learns_its_per_frame_target_and_needs_it(frames, name):
    stacked = frames.stacked(CAMERAS)
    # A target the image determines: each view's mean brightness, so the head can learn it; the
    # environment-state head regresses z-scores, so its target gets metre-like scale and an offset.
    brightness = stacked.float().mean(dim=(2, 3)).reshape(len(stacked), 3, 3).mean(-1) / 255.0 - 0.5
    target = brightness * 4 if name == "action" else 1.3 + 0.05 * brightness
    config = tiny_config(**{f"{name}_weight": 10.0, "updates": 60})
    result = pretrain(config, stacked, log_every=20, progress=False, **{_ARG[name]: target})
    mse = [row[f"{name}_mse"] for row in result.history]
    assert mse[-1] < 0.5 * mse[0]
    plain = pretrain(tiny_config(updates=20), stacked, log_every=20, progress=False)
    assert f"{name}_mse" not in plain.history[-1]
    with pytest.raises(ValueError, match=rf"{name}_weight=10\.0 needs each frame's {name}"):
        pretrain(config, stacked, progress=False)
    with pytest.raises(ValueError, match="one per frame"):
        pretrain(config, stacked, progress=False, **{_ARG[name]: target[:5]})
    with pytest.raises(ValueError, match=rf"{name}_weight=-1\.0 must be >= 0"):
        CurlConfig(**{f"{name}_weight": -1.0})


_ARG = {"action": "actions", "environment_state": "environment_state", "hindsight_goal": "hindsight_goal"}


@pytest.mark.slow
def test_the_hindsight_head_learns_from_the_labelled_frames_and_ignores_the_rest(frames):
    stacked = frames.stacked(CAMERAS)
    brightness = stacked.float().mean(dim=(2, 3)).reshape(len(stacked), 3, 3).mean(-1) / 255.0 - 0.5
    target = 1.3 + 0.05 * brightness
    target[::3] = float("nan")  # the frames of episodes that never succeed
    config = tiny_config(hindsight_goal_weight=10.0, updates=60)
    result = pretrain(config, stacked, log_every=20, progress=False, hindsight_goal=target)
    mse = [row["hindsight_goal_mse"] for row in result.history]
    assert all(math.isfinite(m) for m in mse) and mse[-1] < 0.5 * mse[0]
    with pytest.raises(ValueError, match="no frame of the dataset has a hindsight_goal label"):
        pretrain(config, stacked, progress=False, hindsight_goal=torch.full_like(target, float("nan")))


def test_a_constant_environment_state_column_is_a_zero_target_not_noise():
    from lerobot_o2o.encoders.pretrain import _auxiliary

    # Reach has no block: its three block columns are constant (up to float jitter) and must not be divided
    # by a ~0 std; the goal columns (metres, a few cm of spread) become z-scores.
    generator = torch.Generator().manual_seed(0)
    state = torch.zeros(50, 6)
    state[:, :3] = 1e-7 * torch.randn(50, 3, generator=generator)
    state[:, 3:] = torch.tensor([1.3, 0.7, 0.5]) + 0.05 * torch.randn(50, 3, generator=generator)
    aux = _auxiliary("environment_state", state, 50, tiny_config(environment_state_weight=1.0))
    assert aux.metric == "environment_state_mse" and aux.head.out_features == 6
    assert aux.targets[:, :3].abs().max() < 1e-4
    torch.testing.assert_close(aux.targets[:, 3:].std(0), torch.ones(3))
    torch.testing.assert_close(aux.targets[:, 3:].mean(0), torch.zeros(3), atol=1e-5, rtol=0)


def test_key_encoder_moves_towards_the_query_encoder_by_exactly_tau():
    model = CurlModel(tiny_config(key_encoder_tau=0.05))
    with torch.no_grad():
        for p in model.query_encoder.parameters():
            p.add_(torch.randn_like(p))  # make query and key differ
    before = [k.clone() for k in model.key_encoder.parameters()]
    model.update_key_encoder()
    pairs = zip(before, model.query_encoder.parameters(), model.key_encoder.parameters(), strict=True)
    for k, q, k_new in pairs:
        torch.testing.assert_close(k_new, 0.95 * k + 0.05 * q, rtol=0, atol=1e-6)
        assert not k_new.requires_grad


def test_logits_put_each_anchor_against_every_key_of_the_batch():
    model = CurlModel(tiny_config())
    z_query, z_key = torch.randn(5, 32), torch.randn(5, 32)
    logits = model.compute_logits(z_query, z_key)
    raw = z_query @ model.W @ z_key.T
    torch.testing.assert_close(logits, raw - raw.max(1, keepdim=True).values)
    assert torch.all(logits.max(1).values == 0)


@pytest.mark.slow
def test_contrastive_loss_falls_below_chance_on_a_tiny_dataset(trained):
    history = trained.history
    chance = math.log(TINY["batch_size"])
    assert history[0]["loss"] > history[-1]["loss"]
    assert history[-1]["loss"] < 0.8 * chance  # better than guessing the positive
    assert history[-1]["accuracy"] > 3 / TINY["batch_size"]


def test_pretraining_is_deterministic_for_a_seed(frames):
    stacked = frames.stacked(CAMERAS)
    runs = [pretrain(tiny_config(updates=3), stacked, progress=False) for _ in range(2)]
    first, second = (r.model.state_dict() for r in runs)
    assert all(torch.equal(first[k], second[k]) for k in first)
    other = pretrain(tiny_config(updates=3, seed=1), stacked, progress=False).model.state_dict()
    assert not torch.equal(first["W"], other["W"])


# -- features -----------------------------------------------------------------------------------------
def test_saved_encoder_reloads_with_identical_features(trained, checkpoint, frames):
    encoder = FrozenEncoder.from_pretrained(checkpoint)
    assert encoder.feature_dim == 32 and encoder.cameras == CAMERAS
    chw = {c: frames.images[c][:6] for c in CAMERAS}
    features = encoder.encode(chw)
    with torch.no_grad():
        expected = trained.model.query_encoder(center_crop(frames.stacked(CAMERAS)[:6], CROP))
    assert features.dtype == torch.float32 and features.shape == (6, 32)
    assert torch.equal(features, expected)
    assert not features.requires_grad and torch.is_inference(features)


def test_encode_accepts_channels_last_numpy_floats_and_any_leading_shape(checkpoint, frames):
    encoder = FrozenEncoder.from_pretrained(checkpoint)
    chw = {c: frames.images[c][:6] for c in CAMERAS}
    expected = encoder.encode(chw)
    hwc_numpy = {c: v.permute(0, 2, 3, 1).numpy() for c, v in chw.items()}
    lerobot_floats = {c: v.float() / 255 for c, v in chw.items()}  # what LeRobotDataset[i] returns
    # the same numbers up to float rounding: other memory layouts and batch shapes may take other
    # kernels, whose last bits differ between CPU models
    torch.testing.assert_close(encoder.encode(hwc_numpy), expected, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(encoder.encode(lerobot_floats), expected, rtol=1e-5, atol=1e-5)
    grid = encoder.encode({c: v.reshape(2, 3, 3, SIZE, SIZE) for c, v in chw.items()})
    assert grid.shape == (2, 3, 32)
    torch.testing.assert_close(grid.reshape(6, 32), expected, rtol=1e-5, atol=1e-5)
    single = encoder.encode({c: v[0] for c, v in hwc_numpy.items()})  # one env observation
    assert single.shape == (32,) and torch.allclose(single, expected[0], atol=1e-5)
    with_extra = encoder.encode({**chw, "unused": torch.zeros(6, 3, 5, 5)})  # extra cameras ignored
    assert torch.equal(with_extra, expected)
    batch = {f"observation.images.{c}": v for c, v in lerobot_floats.items()}  # a LeRobot batch's keys
    assert torch.equal(encoder.encode({**batch, "observation.state": torch.zeros(6, 10)}), expected)


def test_random_crop_features_vary_centre_crop_features_do_not(checkpoint, frames):
    encoder = FrozenEncoder.from_pretrained(checkpoint)
    chw = {c: frames.images[c][:6] for c in CAMERAS}
    assert torch.equal(encoder.encode(chw), encoder.encode(chw))
    generator = torch.Generator().manual_seed(0)
    a, b = (encoder.encode(chw, random_crop=True, generator=generator) for _ in range(2))
    assert not torch.equal(a, b)


def test_trainable_module_is_a_separate_copy_with_gradients(checkpoint, frames):
    encoder = FrozenEncoder.from_pretrained(checkpoint)
    chw = {c: frames.images[c][:4] for c in CAMERAS}
    before = encoder.encode(chw)
    module = encoder.module(trainable=True)
    module(chw, random_crop=True).sum().backward()
    assert all(p.grad is not None for p in module.parameters())
    with torch.no_grad():
        for p in module.parameters():
            p.add_(1.0)
    assert torch.equal(encoder.encode(chw), before)  # the frozen encoder did not move
    assert not any(p.requires_grad for p in encoder.module(trainable=False).parameters())


def test_freezing_a_live_encoder_leaves_it_trainable():
    model = CurlModel(tiny_config())
    frozen = FrozenEncoder(model.query_encoder, model.config)
    assert all(p.requires_grad for p in model.query_encoder.parameters())
    images = {c: torch.randint(0, 256, (2, 3, SIZE, SIZE), dtype=torch.uint8) for c in CAMERAS}
    before = frozen.encode(images)
    with torch.no_grad():
        model.query_encoder.fc.weight.add_(1.0)
    assert torch.equal(frozen.encode(images), before)  # a snapshot, not a view of the live weights


# -- bad input ---------------------------------------------------------------------------------------
def test_dataset_lacking_a_camera_lists_its_camera_keys(tmp_path):
    root = write_dataset(tmp_path / "two_cams", cameras=["global", "wrist"], episodes=1, frames=2)
    with pytest.raises(ValueError, match=r"has no camera\(s\) \['goal'\]") as error:
        load_frames(root, CAMERAS, SIZE)
    assert "'observation.images.global', 'observation.images.wrist'" in _one_line(error)


def test_images_of_the_wrong_size_say_expected_and_found(dataset_root, checkpoint):
    with pytest.raises(ValueError, match=r"expected 100x100 images.*found 88x88") as error:
        load_frames(dataset_root, CAMERAS, 100)
    _one_line(error)
    encoder = FrozenEncoder.from_pretrained(checkpoint)
    small = {c: np.zeros((84, 84, 3), np.uint8) for c in CAMERAS}
    with pytest.raises(ValueError, match=r"camera 'global': expected 88x88 images.*found 84x84") as error:
        encoder.encode(small)
    _one_line(error)
    with pytest.raises(ValueError, match=r"images lack camera\(s\) \['goal'\]"):
        encoder.encode({c: small[c] for c in ("global", "wrist")})


def test_checkpoint_that_does_not_match_the_request_is_refused(checkpoint):
    with pytest.raises(ValueError, match="outputs 32-d features, but 256-d were asked for") as error:
        FrozenEncoder.from_pretrained(checkpoint, feature_dim=256)
    _one_line(error)
    with pytest.raises(
        ValueError, match=r"trained on cameras \['global', 'wrist', 'goal'\], but cameras"
    ) as error:
        FrozenEncoder.from_pretrained(checkpoint, cameras=["global", "wrist"])
    _one_line(error)
    assert FrozenEncoder.from_pretrained(checkpoint, feature_dim=32, cameras=CAMERAS).feature_dim == 32


def test_weights_that_do_not_match_their_config_are_refused(checkpoint, tmp_path):
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(checkpoint, broken)
    config = json.loads((broken / "config.json").read_text())
    (broken / "config.json").write_text(json.dumps({**config, "feature_dim": 64}))
    with pytest.raises(ValueError, match=r"does not match its config\.json") as error:
        FrozenEncoder.from_pretrained(broken)
    _one_line(error)


def test_missing_checkpoint_is_a_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError, match="no encoder folder"):
        FrozenEncoder.from_pretrained(tmp_path / "nothing" / "here" / "at_all")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match=r"lacks model\.safetensors, config\.json"):
        FrozenEncoder.from_pretrained(tmp_path / "empty")


def test_image_size_below_crop_size_is_refused():
    with pytest.raises(ValueError, match="image_size=80 is smaller than crop_size=84") as error:
        CurlConfig(image_size=80)
    _one_line(error)


# -- the CLI -------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_cli_pretrains_and_writes_the_output_folder(dataset_root, tmp_path, capsys):
    out = tmp_path / "encoder"
    args = [f"--dataset.root={dataset_root}", f"--output_dir={out}", "--curl.updates=4", "--log_every=2"]
    pretrain_cli.main(args + TINY_ARGS)
    assert "4 updates" in capsys.readouterr().out
    names = {p.name for p in out.iterdir()}
    assert names == {
        "model.safetensors",
        "config.json",
        "README.md",
        "metrics.json",
        "train_config.json",
        "provenance.json",
    }
    origin = json.loads((out / "provenance.json").read_text())
    assert origin["package_version"] and origin["libraries"]["torch"]  # (git_commit: None outside a checkout)
    assert not list(tmp_path.glob(".*partial"))  # the temporary folder was renamed into place
    train_config = json.loads((out / "train_config.json").read_text())
    assert train_config["curl"]["updates"] == 4 and train_config["dataset"]["root"] == str(dataset_root)
    metrics = json.loads((out / "metrics.json").read_text())
    assert [row["update"] for row in metrics["history"]] == [2, 4] and metrics["data"]["frames"] == 24
    assert "4 updates" in (out / "README.md").read_text()
    assert FrozenEncoder.from_pretrained(out).config.updates == 4

    # The saved train_config reruns the same thing; an existing folder needs --overwrite.
    with pytest.raises(SystemExit) as exit_info:
        pretrain_cli.main([f"--config_path={out / 'train_config.json'}"])
    assert exit_info.value.code == 2 and "already exists" in capsys.readouterr().err
    pretrain_cli.main([f"--config_path={out / 'train_config.json'}", "--overwrite=true"])
    assert FrozenEncoder.from_pretrained(out).config.updates == 4


@pytest.mark.parametrize(
    ("name", "card"),
    [
        ("action", "predicted each frame's recorded action"),
        ("environment_state", "auxiliary, **sim only**"),
        ("hindsight_goal", "predicted each frame's hindsight goal"),
        ("hindsight_block", "where the gripper's grasp puts the block"),
    ],
)
def test_cli_feeds_the_datasets_columns_to_the_auxiliaries(dataset_root, tmp_path, name, card):
    out = tmp_path / "encoder"
    args = [f"--dataset.root={dataset_root}", f"--output_dir={out}", "--curl.updates=2", "--log_every=2"]
    pretrain_cli.main([*args, *TINY_ARGS, f"--curl.{name}_weight=1.0"])
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["history"][-1][f"{name}_mse"] >= 0.0
    assert card in (out / "README.md").read_text()
    assert getattr(FrozenEncoder.from_pretrained(out).config, f"{name}_weight") == 1.0


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--curl.image_size=80"], "image_size=80 is smaller than crop_size=84"),
        (["--curl.image_size=100"], "expected 100x100 images (image_size), found 88x88"),
        (["--curl.cameras=[global,top]"], "invalid cameras ['global', 'top']"),
        (["--push_to_hub=true"], "--push_to_hub=true needs the model repo"),
        (["--curl.batch_size=64"], "24 frames, fewer than batch_size=64"),
        (["--curl.scene_block_weight=1"], "the dataset has 2 episodes: use one with >= 5"),
        (["--push_to_hub=true", "--repo_id=no-namespace"], "invalid --repo_id='no-namespace'"),
    ],
)
def test_cli_rejects_bad_input_with_one_line(dataset_root, tmp_path, extra, message, capsys):
    args = [f"--dataset.root={dataset_root}", f"--output_dir={tmp_path / 'out'}", "--curl.updates=1"]
    with pytest.raises(SystemExit) as exit_info:
        pretrain_cli.main(args + TINY_ARGS + extra)  # later flags win
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("lerobot-o2o-pretrain: error:") and message in err and "\n" not in err
    assert not (tmp_path / "out").exists()


def test_cli_rejects_a_missing_dataset_folder(tmp_path, capsys):
    # (the message is lerobot_o2o.data.load's: "dataset folder ... does not exist", once "no LeRobot dataset in")
    missing = tmp_path / "missing"
    with pytest.raises(SystemExit) as exit_info:
        pretrain_cli.main([f"--dataset.root={missing}", f"--output_dir={tmp_path / 'out'}"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"lerobot-o2o-pretrain: error: dataset folder {str(missing)!r} does not exist")
    assert "--dataset.root" in err[0]  # ... and how to fix it
    assert not list(tmp_path.iterdir())  # no --output_dir, no partial folder


def test_cli_keeps_the_traceback_of_an_internal_error(dataset_root, tmp_path, monkeypatch, capsys):
    import importlib

    def broken(*args, **kwargs):
        raise RuntimeError("bug")

    monkeypatch.setattr(importlib.import_module("lerobot_o2o.encoders.pretrain"), "pretrain", broken)
    with pytest.raises(RuntimeError, match="bug"):
        pretrain_cli.main([f"--dataset.root={dataset_root}", f"--output_dir={tmp_path / 'out'}", *TINY_ARGS])
    assert "error:" not in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


class _HubCalled(Exception):
    pass


@pytest.fixture
def no_hub(monkeypatch):
    """snapshot_download replaced: each call is recorded and raises _HubCalled."""
    import huggingface_hub

    calls = []

    def snapshot_download(repo_id, **kwargs):
        calls.append(repo_id)
        raise _HubCalled(repo_id)

    monkeypatch.setattr(huggingface_hub, "snapshot_download", snapshot_download)
    return calls


@pytest.mark.parametrize(
    "name",
    [
        "outputs/encoders/nope",  # not a <namespace>/<name> repo id
        "outputs/nope",  # a repo id in form, but outputs/ is a local folder
        "./nope",
        "./outputs/nope",
        "../nope",
        "~/lerobot-o2o-no-such-encoder",
        "/no/such/encoder",
        "nope",  # no namespace
        "me/bad..name",  # huggingface_hub refuses the name
    ],
)
def test_a_missing_local_encoder_path_is_a_missing_folder_without_asking_the_hub(
    name, tmp_path, monkeypatch, no_hub
):
    from lerobot_o2o.errors import InputNotFoundError

    monkeypatch.chdir(tmp_path)
    (tmp_path / "outputs" / "encoders").mkdir(parents=True)
    with pytest.raises(InputNotFoundError, match="no encoder folder") as error:
        FrozenEncoder.from_pretrained(name)
    message = _one_line(error)
    assert "output folder of lerobot-o2o-pretrain" in message
    if name == "outputs/nope":
        assert "read as a path, not a Hub repo id, since 'outputs' is a local folder" in message
    assert no_hub == []


def test_an_encoder_repo_id_is_asked_of_the_hub(tmp_path, monkeypatch, no_hub):
    monkeypatch.chdir(tmp_path)  # no local folder "me"
    with pytest.raises(_HubCalled):
        FrozenEncoder.from_pretrained("me/curl_reach")
    assert no_hub == ["me/curl_reach"]


def test_bad_encoder_input_is_an_o2o_error(checkpoint, dataset_root, tmp_path):
    from lerobot_o2o.encoders.checkpoint import resolve_checkpoint
    from lerobot_o2o.errors import ConfigError, InputNotFoundError, OutputExistsError

    with pytest.raises(InputNotFoundError):
        FrozenEncoder.from_pretrained(tmp_path / "nothing")
    with pytest.raises(ConfigError, match="is for Hub repo ids"):
        resolve_checkpoint(checkpoint, revision="main")
    with pytest.raises(ConfigError, match="outputs 32-d features"):
        FrozenEncoder.from_pretrained(checkpoint, feature_dim=256)
    with pytest.raises(ConfigError, match="has no camera"):
        load_frames(dataset_root, ["global", "side"], SIZE)
    with pytest.raises(ConfigError, match="expected 100x100 images"):
        load_frames(dataset_root, CAMERAS, 100)
    with pytest.raises(OutputExistsError, match="already exists"):
        write_output(None, checkpoint)
    (tmp_path / "not_curl").mkdir()
    (tmp_path / "not_curl" / "model.safetensors").write_bytes(b"")
    (tmp_path / "not_curl" / "config.json").write_text('{"type": "o2o_td3"}')
    with pytest.raises(ConfigError, match="is not a CURL encoder config") as error:
        FrozenEncoder.from_pretrained(tmp_path / "not_curl")
    _one_line(error)
    (tmp_path / "not_curl" / "config.json").write_text("{not json")
    with pytest.raises(ConfigError, match="is not valid JSON") as error:
        FrozenEncoder.from_pretrained(tmp_path / "not_curl")
    _one_line(error)


# -- the Hub -------------------------------------------------------------------------------------------
def test_encoder_push_then_pull_by_repo_id_gives_identical_features(local_hub, checkpoint, frames):
    repo_id = "o2o-tests/curl-encoder"
    commit = push_encoder(checkpoint, repo_id)
    pulled = FrozenEncoder.from_pretrained(repo_id)
    by_commit = FrozenEncoder.from_pretrained(repo_id, revision=commit)
    chw = {c: frames.images[c][:4] for c in CAMERAS}
    expected = FrozenEncoder.from_pretrained(checkpoint).encode(chw)
    assert torch.equal(pulled.encode(chw), expected) and torch.equal(by_commit.encode(chw), expected)
    with pytest.raises(FileNotFoundError, match="no model repo 'o2o-tests/never-pushed'"):
        FrozenEncoder.from_pretrained("o2o-tests/never-pushed")


@pytest.mark.slow
def test_cli_pushes_to_the_hub(local_hub, dataset_root, tmp_path, capsys):
    out = tmp_path / "pushed"
    args = [f"--dataset.root={dataset_root}", f"--output_dir={out}", "--curl.updates=1"]
    pretrain_cli.main([*args, *TINY_ARGS, "--push_to_hub=true", "--repo_id=o2o-tests/curl-cli"])
    assert "pushed" in capsys.readouterr().out
    pulled = FrozenEncoder.from_pretrained("o2o-tests/curl-cli")
    assert pulled.config.updates == 1 and pulled.cameras == CAMERAS


@pytest.mark.slow
def test_the_reconstruction_auxiliary_targets_the_pooled_global_view_and_learns_it():
    from lerobot_o2o.encoders.pretrain import global_view_targets

    # the global view sits second here, so the targets must be read from channels 3-5, not the first view's;
    # it shows one bright square at a random place per frame (what moves), the other view random blocks
    config = tiny_config(cameras=["wrist", "global"], reconstruction_weight=10.0, updates=40, lr=3e-3)
    rng = np.random.default_rng(0)
    square = np.full((32, SIZE, SIZE, 3), 60, dtype=np.uint8)
    for frame, (y, x) in zip(square, rng.integers(0, SIZE - 16, (32, 2)), strict=True):
        frame[y : y + 16, x : x + 16] = 250
    stacked = torch.from_numpy(np.concatenate([synthetic_views(rng, 32), square], axis=-1))
    stacked = stacked.permute(0, 3, 1, 2).contiguous()
    targets = global_view_targets(stacked, config)
    assert targets.shape == (32, 3 * (SIZE // 2) ** 2)
    expected = stacked[:, 3:6].float().div(255.0).reshape(32, 3, SIZE // 2, 2, SIZE // 2, 2).mean((3, 5))
    torch.testing.assert_close(targets, expected.flatten(1))
    result = pretrain(config, stacked, progress=False, log_every=10)
    mse = [row["reconstruction_mse"] for row in result.history]
    assert mse[-1] < 0.8 * mse[0]
    with pytest.raises(ValueError, match=r"reconstruction_weight=1\.0 reads the global view"):
        CurlConfig(cameras=["wrist", "goal"], reconstruction_weight=1.0)
