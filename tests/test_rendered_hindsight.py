"""HER for a goal seen only through the cameras (``rendered_hindsight``): an episode re-rendered toward the
block's final position, stored a second time, kept across a mid-episode checkpoint, refused where no view
shows the goal."""

import numpy as np
import pytest
from trainer_helpers import small_config


@pytest.fixture(scope="module")
def push_episode():
    """Ten steps of Push on the workspace rig (the goal drawn, the goal camera aimed at it): the env, its
    snapshots and the observations it gave."""
    from lerobot_o2o.envs import O2OFetchEnv

    env = O2OFetchEnv("push", image_size=64, obs_type="pixels_agent_pos_env_state", camera_rig="workspace")
    obs, _ = env.reset(seed=3)
    snapshots, seen = [env.snapshot()], [obs]
    rng = np.random.default_rng(0)
    for _ in range(10):
        obs, *_ = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        snapshots.append(env.snapshot())
        seen.append(obs)
    yield env, snapshots, seen
    env.close()


def test_an_episode_re_rendered_with_its_own_goal_is_the_episode_it_was(push_episode):
    env, snapshots, seen = push_episode
    again, rewards = env.with_goal(snapshots, snapshots[0]["goal"])
    for a, b in zip(again, seen, strict=True):
        for camera in b["pixels"]:
            np.testing.assert_array_equal(a["pixels"][camera], b["pixels"][camera])
        np.testing.assert_allclose(a["environment_state"], b["environment_state"], atol=1e-12)
    goal = snapshots[0]["goal"]
    block = np.stack([o["environment_state"][:3] for o in seen[1:]])
    np.testing.assert_array_equal(rewards, env.compute_reward(block, np.broadcast_to(goal, block.shape)))


def test_the_final_goal_moves_every_goal_drawing_and_is_reached_at_the_last_step(push_episode):
    env, snapshots, seen = push_episode
    relabelled, rewards = env.with_goal(snapshots)  # the goal where the block ended
    final_block = seen[-1]["environment_state"][:3]
    assert not np.allclose(final_block, snapshots[0]["goal"])  # (a real move of the goal)
    for obs, before in zip(relabelled, seen, strict=True):
        np.testing.assert_allclose(obs["environment_state"][3:6], final_block)  # the goal columns
        for camera in ("global", "goal"):  # the marker and disc, and the goal camera's aim, moved
            assert not np.array_equal(obs["pixels"][camera], before["pixels"][camera]), camera
        np.testing.assert_array_equal(obs["agent_pos"], before["agent_pos"])  # the robot as it was
    assert rewards.shape == (10,) and rewards[-1] == 0.0  # the block is at its final position


def test_rendered_hindsight_is_refused_in_one_line_where_no_view_shows_the_goal(tmp_path):
    from lerobot_o2o.errors import ConfigError
    from lerobot_o2o.rl.trainer import Trainer

    cfg = small_config(tmp_path / "run", rendered_hindsight=True)  # from true state: no view at all
    with pytest.raises(
        ConfigError, match="rendered_hindsight relabels the goal the views show, but the policy"
    ):
        Trainer(cfg)
    assert not (tmp_path / "run").exists()

    from lerobot_o2o.envs.cameras import check_views_show_goal

    check_views_show_goal(["global", "wrist"], "workspace")  # the rig draws it
    check_views_show_goal(["global", "wrist", "goal"], "workspace_unmarked")  # the goal camera aims at it
    with pytest.raises(ConfigError, match="'workspace_unmarked' rig, which draws no goal"):
        check_views_show_goal(["global", "wrist"], "workspace_unmarked")


def test_the_trace_is_a_no_op_when_off_and_round_trips_when_on():
    from lerobot_o2o.rl.rendered_hindsight import EpisodeTrace

    off = EpisodeTrace(False)
    off.start(None), off.step(None, np.zeros(4), False), off.store(None, None, None)  # touches nothing
    assert off.state_dict() is None
    on = EpisodeTrace(True)

    class Env:
        def call(self, method):
            assert method == "snapshot"
            return {"physics": np.arange(3.0), "goal": np.ones(3)}

    on.start(Env())
    on.step(Env(), np.ones(4), False)
    copy = EpisodeTrace(True)
    copy.load_state_dict(on.state_dict())
    assert len(copy.snapshots) == 2 and copy.actions[0].tolist() == [1, 1, 1, 1] and copy.terminals == [False]


@pytest.mark.slow
def test_a_pixel_run_stores_each_online_episode_again_toward_its_final_goal(tmp_path):
    from lerobot_o2o.encoders.checkpoint import save_encoder
    from lerobot_o2o.encoders.config import CurlConfig
    from lerobot_o2o.encoders.model import PixelEncoder
    from lerobot_o2o.rl import checkpoint
    from lerobot_o2o.rl.trainer import Trainer

    curl = CurlConfig(num_filters=4, feature_dim=16, updates=0)  # tiny and untrained: this tests plumbing
    save_encoder(PixelEncoder(curl), curl, tmp_path / "encoder")
    cfg = small_config(tmp_path / "run", num_crops=1, env_process=False, rendered_hindsight=True)
    cfg.eval.background, cfg.eval.every, cfg.eval.episodes = False, 55, 1
    cfg.online_steps, cfg.checkpoint_every = 55, 55  # one whole episode, then 5 steps of the next
    cfg.policy.offline_steps, cfg.policy.transition_steps = 5, 10
    cfg.policy.encoder_path = str(tmp_path / "encoder")
    trainer = Trainer(cfg)
    try:
        trainer.load_demos()
        demos = trainer.buffer.size
        trainer.run_offline()
        trainer.run_online()
        buffer = trainer.buffer
        assert buffer.size == demos + 55 + 50  # the 50-step episode twice, the unfinished one once
        first, copy = slice(demos, demos + 50), slice(demos + 50, demos + 100)
        np.testing.assert_array_equal(buffer.actions[copy], buffer.actions[first])
        assert buffer.rewards[demos + 99] == 0.0  # the copy's last step reaches its goal, the gripper's end
        assert (
            len(set(buffer.episode[copy])) == 1 and buffer.episode[demos + 50] != buffer.episode[demos + 49]
        )
        assert not buffer.is_demo[copy].any()
        # the checkpoint at env step 55 (mid-episode) holds the next episode's trace: 6 observations so far
        trace = checkpoint.read(tmp_path / "run" / "checkpoint")["episode"]["trace"]
        assert len(trace["snapshots"]) == 6 and len(trace["actions"]) == 5
    finally:
        trainer.close()
