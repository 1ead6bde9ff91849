"""Where the block rests, found in a fixed camera's frames (encoders/scene.py): on synthetic episodes, and on
rendered Push episodes against where the simulator's camera projects the block, which the labels never read."""

import numpy as np
import pytest


def _episodes(corners: list[tuple[int, int] | None], frames: int = 4, size: int = 32) -> np.ndarray:
    """A bright scene with a fixed grey 'robot' and, per episode, a dark 4x4 block at ``corners`` (None: hidden)."""
    view = np.full((len(corners) * frames, 3, size, size), 230, np.uint8)
    view[:, :, :6, 10:20] = 120  # the robot, in the same pose at every episode's start
    for e, corner in enumerate(corners):
        if corner is not None:
            r, c = corner
            view[e * frames : (e + 1) * frames, :, r : r + 4, c : c + 4] = 40
    return view


def test_scene_blocks_label_each_episode_where_its_block_rests_until_it_is_covered():
    from lerobot_o2o.encoders.scene import scene_blocks

    corners = [(20, 4), (10, 24), (24, 24), (14, 8), (26, 14), None]
    view = _episodes(corners)
    episode = np.repeat(np.arange(len(corners)), 4)
    view[3, :, 18:26, 2:10] = 120  # episode 0's last frame: the gripper covers the block
    labels = scene_blocks(view, episode)
    for e, (r, c) in enumerate(corners[:-1]):
        frames = range(4 * e, 4 * e + (3 if e == 0 else 4))
        np.testing.assert_allclose(
            labels[list(frames)], np.tile([(c + 1.5) / 32, (r + 1.5) / 32], (len(frames), 1))
        )
    assert np.isnan(labels[3]).all(), "a covered block is not where it rested"
    assert np.isnan(labels[20:]).all(), "a hidden block has no label"


def test_scene_blocks_needs_enough_episodes_for_the_empty_scene():
    from lerobot_o2o.encoders.scene import scene_blocks

    with pytest.raises(ValueError, match="2 episodes are too few, use >= 5"):
        scene_blocks(_episodes([(2, 2), (20, 20)]), np.repeat([0, 1], 4))


def _projected(env, point: np.ndarray) -> np.ndarray:
    """Where the global camera draws a world point, as (column, row) / image size (pixel centres at i + 0.5)."""
    from lerobot_o2o.envs import cameras

    model, data = env.sim.model, env.sim.data
    cam = cameras.camera_id(model, "global")
    local = data.cam_xmat[cam].reshape(3, 3).T @ (point - data.cam_xpos[cam])  # camera looks along -z
    focal = 0.5 / np.tan(np.radians(model.cam_fovy[cam]) / 2)
    return np.array([0.5 + focal * local[0] / -local[2], 0.5 - focal * local[1] / -local[2]])


@pytest.mark.slow
def test_scene_blocks_of_rendered_push_episodes_are_where_the_camera_sees_the_block():
    from lerobot_o2o.encoders.scene import scene_blocks
    from lerobot_o2o.envs.fetch import O2OFetchEnv

    env = O2OFetchEnv("push", cameras=("global",), image_size=64, camera_rig="workspace_unmarked")
    views, episode, truth = [], [], []
    for seed in range(8):
        obs, _ = env.reset(seed=seed)
        block = env.state.object_pos.copy()
        for _ in range(3):  # the gripper rises, away from the block
            views.append(obs["pixels"]["global"].transpose(2, 0, 1))
            episode.append(seed)
            truth.append(_projected(env, block))
            obs, *_ = env.step(np.array([0.0, 0.0, 1.0, 0.0], np.float32))
    env.close()
    labels = scene_blocks(np.stack(views), np.array(episode))
    seen = ~np.isnan(labels[:, 0])
    assert seen.sum() >= 18, f"only {seen.sum()} of 24 frames labelled"
    # The centroid of the block's visible faces and shadow, not its centre: within 1.5 px at 64 px.
    error_px = 64 * np.abs(labels[seen] - np.array(truth)[seen])
    assert error_px.max() < 1.5, error_px.max()


@pytest.mark.slow
def test_pretraining_learns_where_the_block_rests_from_the_frames_alone():
    import torch

    from lerobot_o2o.encoders.config import CurlConfig
    from lerobot_o2o.encoders.pretrain import pretrain

    corners = [(20, 4), (10, 24), (24, 24), (14, 8), (26, 14), (4, 2), (18, 18), (8, 12)]
    view = _episodes(corners, frames=6)
    episode = np.repeat(np.arange(len(corners)), 6)
    config = CurlConfig(
        cameras=["global"],
        image_size=32,
        crop_size=28,
        max_shift=0,
        num_filters=8,
        feature_dim=16,
        batch_size=16,
        updates=200,
        scene_block_weight=10.0,
        readout="spatial_softmax",
        num_keypoints=8,
    )
    result = pretrain(config, torch.from_numpy(view), episode_index=episode, log_every=50, progress=False)
    mse = [row["scene_block_mse"] for row in result.history]
    assert mse[-1] < 0.5 * mse[0], mse


@pytest.mark.slow
def test_pretraining_refuses_a_rig_that_draws_the_goal(tmp_path, capsys):
    from pathlib import Path

    from lerobot_o2o.scripts import pretrain as pretrain_cli

    # The shipped demos are rendered with the 'workspace' rig, which draws a goal disc.
    shipped = Path(__file__).resolve().parents[1] / "datasets" / "push_expert"
    args = [f"--dataset.root={shipped}", f"--output_dir={tmp_path / 'out'}", "--curl.scene_block_weight=1"]
    with pytest.raises(SystemExit) as exit_info:
        pretrain_cli.main(args)
    err = capsys.readouterr().err.strip()
    assert exit_info.value.code == 2 and "\n" not in err
    assert "rendered with the 'workspace' rig, whose goal marker differs too" in err
    assert "--camera_rig=workspace_unmarked" in err
