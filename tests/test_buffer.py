"""The replay buffer: frames shared by transitions, crop sampling, demo ratio, checkpoint round trip."""

import numpy as np
import pytest
import torch

from lerobot_o2o.rl.buffer import ReplayBuffer


def filled(demos=10, online=30, crops=3, feat=2, state=1):
    buf = ReplayBuffer(
        capacity=demos + online, num_crops=crops, feature_dim=feat, state_dim=state, action_dim=4
    )
    prev = buf.add_frame(np.zeros((crops, feat)), np.zeros(state))
    for i in range(demos + online):
        # frame i+1: crop k has features (i+1) * 10 + k, so samples reveal which frame and crop they came from
        feats = np.stack([np.full(feat, (i + 1) * 10 + k) for k in range(crops)])
        nxt = buf.add_frame(feats, np.full(state, i + 1))
        buf.add_transition(prev, np.full(4, i, np.float32), -1.0, nxt, False, demo=i < demos)
        prev = nxt
    return buf


def test_next_observation_is_the_following_frame_and_crops_are_drawn_independently():
    buf = filled()
    b = buf.sample(512, np.random.default_rng(0))
    frame_obs, frame_next = b.obs[:, -1], b.next_obs[:, -1]  # the state column holds the frame number
    assert (frame_next == frame_obs + 1).all()
    crop_obs = b.obs[:, 0] - 10 * frame_obs
    crop_next = b.next_obs[:, 0] - 10 * frame_next
    crop_obs, crop_next = crop_obs[frame_obs > 0], crop_next[frame_obs > 0]
    assert set(crop_obs.tolist()) == {0.0, 1.0, 2.0}
    assert (crop_obs != crop_next).float().mean() > 0.5  # independent: equal only ~1/3 of the time


def test_demo_ratio_fixes_the_share_of_demo_transitions():
    buf = filled(demos=10, online=90)
    b = buf.sample(200, np.random.default_rng(1), demo_ratio=0.5)
    assert b.is_demo.sum().item() == 100
    uniform = buf.sample(2000, np.random.default_rng(2))
    assert 0.05 < uniform.is_demo.float().mean().item() < 0.15  # ~10 of 100 transitions


def test_checkpoint_round_trip_and_mismatch():
    buf = filled()
    other = ReplayBuffer(capacity=40, num_crops=3, feature_dim=2, state_dim=1, action_dim=4)
    other.load_state_dict(buf.state_dict())
    rng_a, rng_b = np.random.default_rng(3), np.random.default_rng(3)
    a, b = buf.sample(16, rng_a), other.sample(16, rng_b)
    assert (a.obs == b.obs).all() and (a.action == b.action).all()
    wrong = ReplayBuffer(capacity=40, num_crops=2, feature_dim=2, state_dim=1, action_dim=4)
    with pytest.raises(ValueError, match="the config changed"):
        wrong.load_state_dict(buf.state_dict())


def test_full_buffer_says_so():
    buf = filled(demos=1, online=0)
    with pytest.raises(RuntimeError, match="replay buffer full"):
        buf.add_transition(0, np.zeros(4), 0.0, 1, False)


def test_n_step_returns_follow_the_episode_and_stop_at_its_end():
    # two episodes of 4 transitions: rewards 1, 2, 3, 4 then 10, 20, 30, 40 (a new frame starts episode 2)
    buf = ReplayBuffer(capacity=8, num_crops=1, feature_dim=0, state_dim=1, action_dim=4)
    for rewards in ([1.0, 2.0, 3.0, 4.0], [10.0, 20.0, 30.0, 40.0]):
        prev = buf.add_frame(np.zeros((1, 0)), np.array([buf.num_frames]))
        for r in rewards:
            nxt = buf.add_frame(np.zeros((1, 0)), np.array([buf.num_frames]))
            buf.add_transition(prev, np.zeros(4), r, nxt, False)
            prev = nxt
    reward, last, discount = buf._n_step(np.array([0, 2, 3, 4]), n=3, gamma=0.5)
    assert reward.tolist() == [1 + 0.5 * 2 + 0.25 * 3, 3 + 0.5 * 4, 4, 10 + 0.5 * 20 + 0.25 * 30]
    assert last.tolist() == [2, 3, 3, 6]  # transition 2/3 cannot look into episode 2
    assert discount.tolist() == [0.125, 0.25, 0.5, 0.125]
    b = buf.sample(64, np.random.default_rng(0), n_step=3, gamma=0.5)
    assert b.discount is not None and set(b.discount.tolist()) <= {0.125, 0.25, 0.5}
    assert (b.next_obs[:, 0] > b.obs[:, 0]).all()  # bootstraps from a later frame of the same episode
    assert buf.sample(8, np.random.default_rng(0)).discount is None  # 1-step: the config's gamma


def test_n_step_stops_at_a_terminal():
    buf = ReplayBuffer(capacity=3, num_crops=1, feature_dim=0, state_dim=1, action_dim=4)
    prev = buf.add_frame(np.zeros((1, 0)), np.zeros(1))
    for i, terminal in enumerate([False, True, False]):
        nxt = buf.add_frame(np.zeros((1, 0)), np.full(1, i + 1))
        buf.add_transition(prev, np.zeros(4), -1.0, nxt, terminal)
        prev = nxt
    reward, last, _ = buf._n_step(np.array([0]), n=3, gamma=1.0)
    assert reward.tolist() == [-2.0] and last.tolist() == [1]


def test_stored_encoder_inputs_follow_their_frames_and_must_match_on_resume():
    buf = ReplayBuffer(
        capacity=4, num_crops=1, feature_dim=0, state_dim=1, action_dim=4, frame_shape=(2, 3, 3)
    )
    prev = buf.add_frame(np.zeros((1, 0)), np.zeros(1), np.zeros((2, 3, 3)))
    for i in range(4):
        nxt = buf.add_frame(np.zeros((1, 0)), np.full(1, i + 1), np.full((2, 3, 3), i + 1))
        buf.add_transition(prev, np.zeros(4), -1.0, nxt, False)
        prev = nxt
    b = buf.sample(64, np.random.default_rng(0))
    assert b.obs_frames.dtype == torch.float16 and b.obs_frames.shape == (64, 2, 3, 3)
    assert (b.obs_frames[:, 0, 0, 0] == b.obs[:, 0]).all()  # the frame's state column is its number
    assert (b.next_frames[:, 0, 0, 0] == b.obs[:, 0] + 1).all()
    with pytest.raises(ValueError, match="exactly when the buffer was built with a frame_shape"):
        buf.add_frame(np.zeros((1, 0)), np.zeros(1))
    frozen = ReplayBuffer(capacity=4, num_crops=1, feature_dim=0, state_dim=1, action_dim=4)
    with pytest.raises(ValueError, match="encoder inputs"):
        frozen.load_state_dict(buf.state_dict())
    again = ReplayBuffer(
        capacity=4, num_crops=1, feature_dim=0, state_dim=1, action_dim=4, frame_shape=(2, 3, 3)
    )
    again.load_state_dict(buf.state_dict())
    assert (again.frames[:5] == buf.frames[:5]).all()


def test_a_fixed_function_of_each_stored_frame_is_computed_once_and_follows_its_frame_and_checkpoint():
    buf = ReplayBuffer(
        capacity=6, num_crops=1, feature_dim=0, state_dim=1, action_dim=4, frame_shape=(2, 3, 3)
    )
    seen = []

    def encode(frames):  # a frame's features: (its number, its number squared)
        seen.append(len(frames))
        number = frames[:, 0, 0, 0].float()
        return torch.stack([number, number**2], dim=-1)

    prev = buf.add_frame(np.zeros((1, 0)), np.zeros(1), np.zeros((2, 3, 3)))
    for i in range(6):
        if i == 3:  # the first call covers the frames stored so far, in chunks; nothing before it is kept
            assert buf.sample(8, np.random.default_rng(0)).obs_cached is None
            buf.cache_frames(None)  # (a policy with nothing to keep)
            assert buf.num_cached == 0
            buf.cache_frames(encode, chunk=3)
            assert seen == [3, 1] and buf.num_cached == 4
        nxt = buf.add_frame(np.zeros((1, 0)), np.full(1, i + 1), np.full((2, 3, 3), i + 1))
        buf.add_transition(prev, np.zeros(4), -1.0, nxt, False)
        prev = nxt
    assert buf.sample(8, np.random.default_rng(0)).obs_cached is None  # frames 4-6 have none yet
    buf.cache_frames(encode)
    buf.cache_frames(encode)  # each frame goes through once
    assert seen == [3, 1, 3]
    b = buf.sample(64, np.random.default_rng(0), n_step=2)
    assert b.obs_cached.dtype == torch.float32
    for cached, state in ((b.obs_cached, b.obs), (b.next_cached, b.next_obs)):  # next: the n-step frame
        torch.testing.assert_close(cached, torch.cat([state, state**2], dim=-1), rtol=0, atol=0)
    again = ReplayBuffer(
        capacity=6, num_crops=1, feature_dim=0, state_dim=1, action_dim=4, frame_shape=(2, 3, 3)
    )
    again.load_state_dict(buf.state_dict())  # the kept outputs resume as they were, not computed again
    assert again.num_cached == 7 and (again.cached[:7] == buf.cached[:7]).all()
    again.cache_frames(encode)
    assert seen == [3, 1, 3]
    state = buf.state_dict()
    del state["cached"]  # a checkpoint from before the cache: the next call computes every frame
    again.load_state_dict(state)
    assert again.num_cached == 0 and again.sample(8, np.random.default_rng(0)).obs_cached is None


def episodes_buffer(lengths=(5, 7, 4)):
    """Episodes of raw states [achieved xyz, goal xyz]: the achieved goal after step t of episode e is
    (e, t, 0), the goal (9, 9, 9); rewards -1. Frames are shared within an episode, not across."""
    buf = ReplayBuffer(capacity=sum(lengths), num_crops=1, feature_dim=0, state_dim=6, action_dim=4)
    for e, n in enumerate(lengths):
        prev = buf.add_frame(np.zeros((1, 0)), np.r_[e, -1, 0, 9, 9, 9])
        for t in range(n):
            nxt = buf.add_frame(np.zeros((1, 0)), np.r_[e, t, 0, 9, 9, 9])
            buf.add_transition(prev, np.zeros(4), -1.0, nxt, False, demo=e == 0)
            prev = nxt
    return buf


def test_hindsight_goals_come_from_later_in_the_same_episode_and_rewards_follow_them():
    from lerobot_o2o.rl.buffer import Hindsight

    def reward(achieved, goal):
        return -(np.linalg.norm(achieved - goal, axis=-1) > 0.05).astype(np.float32)

    buf = episodes_buffer()
    her = Hindsight(ratio=1.0, achieved=[0, 1, 2], desired=[3, 4, 5], reward=reward)
    b = buf.sample(2000, np.random.default_rng(0), hindsight=her)
    obs, nxt = b.obs.numpy(), b.next_obs.numpy()
    episode, step, goal = nxt[:, 0], nxt[:, 1], obs[:, 3:]
    np.testing.assert_array_equal(goal, nxt[:, 3:])  # the same goal in both observations
    assert (goal[:, 0] == episode).all()  # a goal this episode achieved ...
    assert (goal[:, 1] >= step).all()  # ... at this step or later
    lengths = np.array([5, 7, 4])[episode.astype(int)]
    assert (goal[:, 1] < lengths).all() and (goal[:, 1] > step).any()
    np.testing.assert_array_equal(b.reward.numpy(), np.where(goal[:, 1] == step, 0.0, -1.0))
    # none relabelled: the stored goals and rewards
    plain = buf.sample(100, np.random.default_rng(1), hindsight=Hindsight(0.0, [0, 1, 2], [3, 4, 5], reward))
    assert (plain.obs[:, 3:] == 9).all() and (plain.reward == -1).all()
    # a fraction: about that share relabelled
    half = buf.sample(
        4000,
        np.random.default_rng(2),
        hindsight=Hindsight(0.5, [0, 1, 2], [3, 4, 5], reward),
        keep_recorded_goals=True,
    )
    assert 0.45 < (half.obs[:, 3] != 9).float().mean().item() < 0.55
    # the batch keeps each observation with its recorded goal too (what actor_recorded_goals learns at)
    assert (half.recorded_obs[:, 3:] == 9).all()
    torch.testing.assert_close(half.recorded_obs[:, :3], half.obs[:, :3])
    assert buf.sample(8, np.random.default_rng(3)).recorded_obs is None  # no hindsight: nothing to keep
    assert b.recorded_obs is None  # hindsight, but not asked for: no second copy of the observations


def test_episodes_are_rebuilt_when_a_checkpoint_is_loaded():
    buf = episodes_buffer()
    other = ReplayBuffer(capacity=16, num_crops=1, feature_dim=0, state_dim=6, action_dim=4)
    other.load_state_dict(buf.state_dict())
    n = buf.size
    np.testing.assert_array_equal(other.episode[:n], buf.episode[:n])
    np.testing.assert_array_equal(other.episode_last[:3], buf.episode_last[:3])
    assert buf.episode_last[:3].tolist() == [4, 11, 15]
