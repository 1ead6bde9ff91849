"""The three-camera Fetch tasks: spaces, views that respond to the scene, determinism, gym/LeRobot plumbing."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import lerobot_o2o  # noqa: F401  (registers the gym ids)
from lerobot_o2o.envs import CAMERA_NAMES, TASKS, O2OFetchEnv, gym_id

SIZE = 64  # small renders keep the suite fast; the views are the same at any size


@pytest.fixture(scope="module")
def envs():
    made = {task: O2OFetchEnv(task, image_size=SIZE) for task in TASKS}
    yield made
    for env in made.values():
        env.close()


@pytest.mark.parametrize("task", list(TASKS))
def test_observation_has_three_uint8_views_and_proprioception_only(envs, task):
    obs, info = envs[task].reset(seed=0)
    assert set(obs) == {"pixels", "agent_pos"}
    assert set(obs["pixels"]) == set(CAMERA_NAMES)
    for img in obs["pixels"].values():
        assert img.shape == (SIZE, SIZE, 3) and img.dtype == np.uint8
    assert obs["agent_pos"].shape == (10,) and obs["agent_pos"].dtype == np.float32
    # agent_pos is the robot alone: gripper xyz and fingers, never the goal or the block
    np.testing.assert_allclose(obs["agent_pos"][:3], info["gripper_pos"], atol=1e-6)
    assert not np.allclose(obs["agent_pos"][:3], info["goal_pos"])
    assert envs[task].observation_space.contains(obs)
    assert {"is_success", "gripper_pos", "finger_pos", "object_pos", "goal_pos"} <= set(info)
    assert (info["object_pos"] == 0).all() == (task == "reach")


def test_the_three_views_differ(envs):
    obs, _ = envs["push"].reset(seed=1)
    views = [obs["pixels"][c].astype(int) for c in CAMERA_NAMES]
    for i in range(3):
        for j in range(i + 1, 3):
            assert np.abs(views[i] - views[j]).mean() > 10, (CAMERA_NAMES[i], CAMERA_NAMES[j])


def test_goal_view_follows_the_goal(envs):
    env = envs["reach"]
    a, info_a = env.reset(seed=0)
    b, info_b = env.reset(seed=5)
    assert np.linalg.norm(info_a["goal_pos"] - info_b["goal_pos"]) > 0.05
    goal_change = np.abs(a["pixels"]["goal"].astype(int) - b["pixels"]["goal"].astype(int)).mean()
    # the robot starts in the same pose: the fixed global view changes only by the small goal marker
    global_change = np.abs(a["pixels"]["global"].astype(int) - b["pixels"]["global"].astype(int)).mean()
    assert goal_change > 5 * global_change


def test_goal_marker_is_red_in_the_goal_view(envs):
    # The goal camera is aimed at the goal: the red marker must be visible near the image centre.
    for seed in range(5):
        obs, _ = envs["reach"].reset(seed=seed)
        img = obs["pixels"]["goal"].astype(int)
        centre = img[SIZE // 4 : 3 * SIZE // 4, SIZE // 4 : 3 * SIZE // 4]
        red = (centre[..., 0] > 150) & (centre[..., 1] < 80) & (centre[..., 2] < 80)
        assert red.sum() >= 3, f"goal marker not visible at seed {seed}"


def test_wrist_view_moves_with_the_gripper_and_sees_the_fingers_close(envs):
    env = envs["pick_and_place"]
    obs0, info0 = env.reset(seed=2)
    for _ in range(
        8
    ):  # move sideways: the world slides past the wrist camera, the global view barely changes
        obs, *_, info = env.step(np.array([0.0, 1.0, 0.0, 1.0], dtype=np.float32))
    assert np.linalg.norm(info["gripper_pos"] - info0["gripper_pos"]) > 0.1
    wrist_change = np.abs(obs["pixels"]["wrist"].astype(int) - obs0["pixels"]["wrist"].astype(int)).mean()
    global_change = np.abs(obs["pixels"]["global"].astype(int) - obs0["pixels"]["global"].astype(int)).mean()
    assert wrist_change > 2 * global_change
    opened = obs["pixels"]["wrist"].astype(int)
    for _ in range(5):
        obs, *_, info = env.step(np.array([0.0, 0.0, 0.0, -1.0], dtype=np.float32))
    assert info["finger_pos"].sum() < 0.01
    assert np.abs(obs["pixels"]["wrist"].astype(int) - opened).mean() > 1.0  # the fingers moved in view


@pytest.mark.slow
def test_same_seed_gives_identical_observations():
    a, b = O2OFetchEnv("push", image_size=SIZE), O2OFetchEnv("push", image_size=SIZE)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (5, 4)).astype(np.float32)
    for env in (a, b):
        env.reset(seed=123)
    for action in actions:
        oa, ra, *_ = a.step(action)
        ob, rb, *_ = b.step(action)
        assert ra == rb
        for c in CAMERA_NAMES:
            np.testing.assert_array_equal(oa["pixels"][c], ob["pixels"][c])
        np.testing.assert_array_equal(oa["agent_pos"], ob["agent_pos"])
    a.close()
    b.close()


def test_camera_subset_and_state_mode():
    env = O2OFetchEnv("push", cameras=("global", "wrist"), image_size=SIZE)
    obs, _ = env.reset(seed=0)
    assert set(obs["pixels"]) == {"global", "wrist"}
    env.close()
    env = O2OFetchEnv("push", obs_type="state")
    obs, info = env.reset(seed=0)
    assert set(obs) == {"agent_pos", "environment_state"}
    assert obs["environment_state"].shape == (15,)
    np.testing.assert_allclose(
        obs["environment_state"][:6], np.r_[info["object_pos"], info["goal_pos"]], atol=1e-6
    )
    env.close()
    env = O2OFetchEnv("reach", obs_type="pixels_agent_pos_env_state", image_size=SIZE)  # the diagnostic
    obs, info = env.reset(seed=0)
    assert set(obs) == {"pixels", "agent_pos", "environment_state"}
    assert set(obs["pixels"]) == set(CAMERA_NAMES)
    assert env.observation_space.contains(obs)
    np.testing.assert_allclose(obs["environment_state"][3:], info["goal_pos"], atol=1e-6)
    env.close()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"task": "stack"}, "unknown task 'stack': choose one of reach, push, pick_and_place"),
        ({"cameras": ("global", "top")}, "invalid cameras"),
        ({"image_size": 8}, "image_size=8 is too small"),
        ({"obs_type": "depth"}, "unknown obs_type"),
    ],
)
def test_bad_options_fail_early_with_the_fix(kwargs, message):
    with pytest.raises(ValueError, match=message):
        O2OFetchEnv(**kwargs)


@pytest.mark.slow
def test_registered_gym_ids_pass_the_env_checker_and_time_limit():
    env = gym.make(gym_id("reach"), image_size=SIZE)
    check_env(env.unwrapped)
    assert env.spec.max_episode_steps == 50
    assert env.unwrapped.metadata["render_fps"] == 25
    assert env.unwrapped.task_description and env.unwrapped.task == "reach"
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (SIZE, SIZE, 3) and frame.dtype == np.uint8
    steps, truncated = 0, False
    while not truncated:
        *_, terminated, truncated, _ = env.step(env.action_space.sample())
        assert not terminated
        steps += 1
    assert steps == 50
    env.close()


@pytest.mark.slow
def test_envs_rendering_in_one_shared_gl_context_draw_what_their_own_contexts_draw():
    import mujoco

    from lerobot_o2o.envs import rendering

    envs = [O2OFetchEnv(task, image_size=SIZE) for task in ("reach", "push", "pick_and_place")]
    for seed, env in enumerate(envs):
        env.reset(seed=seed)
    # interleaved across envs (each draws into its own buffer in the one context) ...
    shared = [[env.render_camera(c) for env in envs] for c in CAMERA_NAMES]
    assert all(env._renderer._gl_context is rendering._context[1] for env in envs)
    # ... as mujoco.Renderer draws them, each in a GL context of its own
    for k, env in enumerate(envs):
        with mujoco.Renderer(env.sim.model, SIZE, SIZE) as own:
            for c, row in zip(CAMERA_NAMES, shared, strict=True):
                own.update_scene(env.sim.data, camera=env._camera_ids[c])
                np.testing.assert_array_equal(own.render(), row[k])
    envs[0].close()  # closing one env leaves the others drawing
    np.testing.assert_array_equal(envs[1].render_camera("global"), shared[0][1])
    for env in envs[1:]:
        env.close()


def _make_reach():
    # a module-level function: picklable for the spawned worker, which imports this module (and so
    # lerobot_o2o, registering the gym id) to unpickle it
    return gym.make("lerobot_o2o/FetchReach-v4", image_size=SIZE)


@pytest.mark.slow
def test_async_vector_env_with_two_workers():
    vec = gym.vector.AsyncVectorEnv([_make_reach, _make_reach], context="spawn")
    obs, _ = vec.reset(seed=[0, 1])
    assert obs["pixels"]["goal"].shape == (2, SIZE, SIZE, 3)
    obs, reward, *_ = vec.step(np.zeros((2, 4), dtype=np.float32))
    assert reward.shape == (2,)
    # different seeds, different goals: the goal views differ between the workers
    assert np.abs(obs["pixels"]["goal"][0].astype(int) - obs["pixels"]["goal"][1].astype(int)).mean() > 1
    vec.close()


@pytest.mark.parametrize("task", ["push", "pick_and_place"])
def test_state_mode_carries_the_stock_fetch_observation(task):
    # agent_pos + environment_state hold everything in gymnasium-robotics' 25-d observation (what HER and
    # its successors learn from), with the block's velocity in the world frame instead of the gripper's
    env = O2OFetchEnv(task, obs_type="state")
    env.reset(seed=3)
    for _ in range(5):
        obs, *_ = env.step(np.array([0.5, -0.3, 0.2, 1.0], dtype=np.float32))
    stock = env.sim._get_obs()["observation"]
    env_state, agent_pos = obs["environment_state"], obs["agent_pos"]
    np.testing.assert_allclose(agent_pos[:3], stock[0:3], atol=1e-6)  # gripper xyz
    np.testing.assert_allclose(env_state[0:3], stock[3:6], atol=1e-6)  # block xyz
    np.testing.assert_allclose(env_state[6:9], stock[11:14], atol=1e-6)  # block rotation
    np.testing.assert_allclose(env_state[9:12], stock[14:17] + stock[20:23], atol=1e-6)  # block velocity
    np.testing.assert_allclose(env_state[12:15], stock[17:20], atol=1e-6)  # block angular velocity
    assert env.observation_space.contains(obs)
    env.close()


def test_compute_reward_is_the_stock_sparse_reward():
    env = O2OFetchEnv("push", obs_type="state")
    goal = np.zeros((3, 3))
    achieved = np.array([[0.0, 0.0, 0.04], [0.0, 0.06, 0.0], [0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(env.compute_reward(achieved, goal), [0.0, -1.0, 0.0])
    env.close()


def _stages(task, act, seed):
    from lerobot_o2o.envs.stages import StageTracker

    env = O2OFetchEnv(task, obs_type="state")
    tracker = StageTracker(env)
    _, info = env.reset(seed=seed)
    tracker.reset(info["is_success"])
    for _ in range(50):
        _, _, _, _, info = env.step(np.asarray(act(env.state), dtype=np.float32))
        tracker.step(info["is_success"])
    env.close()
    return tracker.result()


def test_stage_metrics_follow_an_expert_through_the_task_and_a_still_arm_nowhere():
    from lerobot_o2o.experts import make_expert

    for task, seed in (("pick_and_place", 1), ("push", 0)):
        expert = make_expert(task, "expert", seed=0)
        expert.reset()
        reached = _stages(task, expert.act, seed)
        assert all(reached.values()), (task, reached)  # seed 1's PickAndPlace goal is in the air
        still = _stages(task, lambda state: np.zeros(4), seed)
        assert not any(still.values()), (task, still)
    assert list(_stages("reach", lambda state: np.zeros(4), 0)) == ["at_goal"]


@pytest.mark.slow
def test_episodes_evaluated_side_by_side_equal_one_at_a_time():
    from lerobot_o2o.rl.evaluate import evaluate, make_policy_env, stack_observations

    class StateConfig:  # what make_policy_env reads of a policy config
        uses_pixels = False

    def toward_goal(obs):  # a deterministic policy of the (stacked) observations
        env_state = obs["environment_state"]
        direction = np.clip(10 * (env_state[:, 3:6] - obs["agent_pos"][:, :3]), -1, 1)
        return np.concatenate([direction, np.ones((len(direction), 1))], axis=1).astype(np.float32)

    envs = [make_policy_env("reach", StateConfig()) for _ in range(3)]
    side_by_side = evaluate(envs, toward_goal, episodes=5, seed=7)  # waves of 3 and 2
    one_at_a_time = evaluate(envs[0], toward_goal, episodes=5, seed=7)
    assert side_by_side.per_episode == one_at_a_time.per_episode
    assert side_by_side.success == one_at_a_time.success > 0.5  # the policy works: the rows are not trivial
    stacked = stack_observations([{"a": np.zeros(2), "b": {"c": np.ones(3)}}] * 4)
    assert stacked["a"].shape == (4, 2) and stacked["b"]["c"].shape == (4, 3)
    for env in envs:
        env.close()


@pytest.mark.slow
def test_the_rig_shows_the_block_and_the_goal_at_reset():
    # the shipped rig's floor (benchmarks/visibility.py measures it over every demo frame: block and goal
    # >= 40 px, visible in >= 94% of frames): at reset the fixed global view shows the block and the goal
    # marker, and the goal view the goal at its centre; the paper's rig shows the goal far smaller
    from lerobot_o2o.envs.visibility import Visibility

    for task in ("push", "pick_and_place"):
        env = O2OFetchEnv(task, image_size=100)
        env.reset(seed=0)
        seen = Visibility(env)
        global_view, goal_view = seen.pixels("global"), seen.pixels("goal")
        assert global_view["block"] >= 40 and global_view["goal"] >= 40, (task, global_view)
        assert global_view["goal_sphere"] > 0  # the goal's height still shows, beside the disc
        assert goal_view["goal"] >= 40 and goal_view["block"] >= 30, (task, goal_view)
        assert seen.pixels("wrist")["gripper"] >= 500  # the fingers fill the hand-eye view
        seen.close()
        env.close()
        paper = O2OFetchEnv(task, image_size=100, camera_rig="paper")
        paper.reset(seed=0)
        seen = Visibility(paper)
        assert seen.pixels("global")["goal"] < global_view["goal"] / 2
        seen.close()
        paper.close()


@pytest.mark.slow
def test_the_rig_changes_pixels_only():
    # markers are sites: the same actions give the same states under every rig, and the frames differ
    from lerobot_o2o.envs.cameras import RIGS

    trajectories, frames = {}, {}
    for rig in RIGS:
        env = O2OFetchEnv("pick_and_place", image_size=64, camera_rig=rig)
        obs, _ = env.reset(seed=3)
        frames[rig] = obs["pixels"]["global"]
        rng = np.random.default_rng(0)
        states = []
        for _ in range(20):
            obs, *_ = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
            states.append(np.concatenate([env.state.agent_pos, env.state.environment_state]))
        trajectories[rig] = np.stack(states)
        env.close()
    assert np.array_equal(trajectories["paper"], trajectories["workspace"])
    assert not np.array_equal(frames["paper"], frames["workspace"])
    with pytest.raises(ValueError, match="unknown camera rig 'side': choose one of paper, workspace"):
        O2OFetchEnv("reach", camera_rig="side")


@pytest.mark.slow
def test_the_unmarked_rig_draws_no_goal_and_hindsight_refuses_views_that_show_one():
    # for a policy given the goal as a vector: a drawn goal would contradict HER's relabelled goals
    from lerobot_o2o.envs.cameras import check_views_hide_goal
    from lerobot_o2o.envs.visibility import Visibility

    env = O2OFetchEnv("push", image_size=64, camera_rig="workspace_unmarked")
    obs, _ = env.reset(seed=0)
    seen = Visibility(env)
    assert all(seen.pixels(view)["goal"] == 0 for view in ("global", "wrist", "goal"))
    assert seen.pixels("global")["block"] > 0  # the block is still drawn
    seen.close()
    env.close()
    red = obs["pixels"]["global"].astype(int)
    assert not ((red[..., 0] > 150) & (red[..., 1] < 80) & (red[..., 2] < 80)).any()
    check_views_hide_goal(["global", "wrist"], "workspace_unmarked")
    with pytest.raises(ValueError, match=r"the goal camera .* and the 'workspace' rig's goal marker show"):
        check_views_hide_goal(["global", "wrist", "goal"], "workspace")
    with pytest.raises(ValueError, match=r"but the goal camera \(aimed at the recorded goal\) show"):
        check_views_hide_goal(["global", "goal"], "workspace_unmarked")


def test_a_demo_replayed_from_its_recorded_seed_gives_its_recorded_states_and_restores_them():
    # PickAndPlace's recording rendered every step, which refreshes the kinematics that the next step's
    # mocap set-up reads: the replay does the same, so it stays on the recording (without, the block strays up to 2 cm)
    from pathlib import Path

    import pyarrow.parquet as pq

    from lerobot_o2o.envs.demo_states import TOLERANCE, replay_states

    root = Path(__file__).resolve().parents[1] / "datasets" / "pick_and_place_expert"
    frames = pq.read_table(root / "data" / "chunk-000" / "file-000.parquet").to_pandas()
    seeds = pq.read_table(root / "meta" / "episodes" / "chunk-000" / "file-000.parquet").column("seed")
    episode = frames[frames["episode_index"] == 9]  # (the episode that drifted most without the refresh)
    actions = np.stack(episode["action"]).astype(np.float32)
    recorded = {
        "agent_pos": np.stack(episode["observation.state"]),
        "environment_state": np.stack(episode["observation.environment_state"]),
    }
    env = O2OFetchEnv("pick_and_place", obs_type="state", render_mode=None)
    states, deviation = replay_states(env, seeds[9].as_py(), actions, recorded)
    assert len(states) == len(episode) and deviation <= TOLERANCE
    block = recorded["environment_state"][:, :3]
    assert np.linalg.norm(block - block[0], axis=1).max() > 0.05  # (grasped and carried: through contacts)

    other = O2OFetchEnv("pick_and_place", obs_type="state", render_mode=None)
    other.reset(seed=123)
    for t in (0, 30, len(states) - 1):  # (after a step the recording's positions lag by one substep)
        obs = other.restore(states[t])
        np.testing.assert_allclose(obs["environment_state"], recorded["environment_state"][t], atol=2e-3)
        np.testing.assert_allclose(obs["agent_pos"][:3], recorded["agent_pos"][t, :3], atol=2e-3)
    # another episode's seed does not start this one: no states
    assert replay_states(env, seeds[0].as_py(), actions, recorded)[0] == []
    env.close()
    other.close()
