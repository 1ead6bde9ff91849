"""Training on a user's own LeRobot dataset, and the one-line errors for the usual mistakes.

The dataset is built with LeRobot's own ``LeRobotDataset.create`` API (not this project's recorder), from a
simple controller in the Reach env; every bad input stops before any work, says what is wrong and how to
fix it in one line, and leaves no output folder behind.
"""

import shutil
from pathlib import Path

import numpy as np
import pytest

import lerobot_policy_o2o  # noqa: F401  (registers the LeRobot configs)
from lerobot_o2o.scripts import train as train_cli

ROOT = Path(__file__).resolve().parents[1]
RECIPE = ROOT / "configs" / "recipes" / "reach_state.json"
SMALL = [
    "--policy.offline_steps=20",
    "--online_steps=60",
    "--eval.every=60",
    "--eval.episodes=2",
    "--batch_size=32",
]


def make_dataset(
    root: Path,
    with_reward: bool = True,
    env_state_dim: int = 6,
    task: str = "my reach demos",
    bad_action: float | None = None,
):
    """Two 30-frame episodes of a proportional controller toward the goal, in LeRobot's own format;
    ``bad_action``: the recorded dx of episode 1's frame 7 (a NaN, an out-of-range value)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_o2o.envs import O2OFetchEnv

    features = {
        "observation.state": {"dtype": "float32", "shape": (10,), "names": None},
        "observation.environment_state": {"dtype": "float32", "shape": (env_state_dim,), "names": None},
        "action": {"dtype": "float32", "shape": (4,), "names": None},
        "next.done": {"dtype": "bool", "shape": (1,), "names": None},
    }
    if with_reward:
        features["next.reward"] = {"dtype": "float32", "shape": (1,), "names": None}
    dataset = LeRobotDataset.create(
        "me/my_reach", fps=25, features=features, root=root, use_videos=False, video_backend="pyav"
    )
    env = O2OFetchEnv("reach", obs_type="state")
    for episode in range(2):
        obs, _ = env.reset(seed=episode)
        for t in range(30):
            env_state = obs["environment_state"]
            action = np.r_[np.clip(10 * (env_state[3:6] - obs["agent_pos"][:3]), -1, 1), 1.0].astype(
                np.float32
            )
            next_obs, reward, *_ = env.step(action)
            if bad_action is not None and (episode, t) == (1, 7):
                action = np.r_[bad_action, action[1:]].astype(np.float32)
            frame = {
                "observation.state": obs["agent_pos"],
                "observation.environment_state": np.resize(env_state, env_state_dim).astype(np.float32),
                "action": action,
                "next.done": np.array([t == 29]),
                "task": task,
            }
            if with_reward:
                frame["next.reward"] = np.array([reward], dtype=np.float32)
            dataset.add_frame(frame)
            obs = next_obs
        dataset.save_episode()
    dataset.finalize()
    env.close()
    return root


@pytest.fixture(scope="module")
def user_dataset(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("user") / "my_reach")


@pytest.mark.slow
def test_training_on_a_dataset_made_with_lerobots_own_api(user_dataset, tmp_path):
    from lerobot_o2o.policies.o2o_td3.modeling_o2o_td3 import O2OTD3Policy

    out = tmp_path / "run"
    args = [f"--config_path={RECIPE}", "--dataset.repo_id=me/my_reach", f"--dataset.root={user_dataset}"]
    train_cli.main([*args, *SMALL, f"--output_dir={out}"])
    policy = O2OTD3Policy.from_pretrained(out / "policy")
    assert int(policy.num_updates) == 20 + 60
    # the state statistics are the dataset's: fitted to its 60 frames
    raw = np.concatenate([np.load(out / "checkpoint" / "buffer.npz")["states"][:60]])
    np.testing.assert_allclose(policy.state_input.mean[:16].numpy(), raw.mean(0), atol=1e-5)


def _fails(capsys, args, out: Path, message: str) -> None:
    capsys.readouterr()  # (what making the dataset printed)
    with pytest.raises(SystemExit) as exit_info:
        train_cli.main([*args, f"--output_dir={out}"])
    assert exit_info.value.code == 2
    err = [line for line in capsys.readouterr().err.strip().splitlines() if line.strip()]
    assert len(err) == 1 and message in err[0], err
    assert not out.exists()  # nothing written


def test_a_dataset_root_that_does_not_exist_is_reported_without_a_network_call(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")  # a Hub call would fail differently
    missing = tmp_path / "no_such_dataset"
    _fails(
        capsys, [f"--config_path={RECIPE}", f"--dataset.root={missing}"], tmp_path / "run", "does not exist"
    )


@pytest.mark.slow
def test_a_dataset_without_rewards_is_refused(tmp_path, capsys):
    root = make_dataset(tmp_path / "no_reward", with_reward=False)
    args = [f"--config_path={RECIPE}", f"--dataset.root={root}"]
    _fails(capsys, args, tmp_path / "run", "has no 'next.reward' feature")


@pytest.mark.slow
def test_a_dataset_of_another_task_is_refused(tmp_path, capsys):
    push = ROOT / "datasets" / "push_expert"
    _fails(
        capsys,
        [f"--config_path={RECIPE}", f"--dataset.root={push}"],
        tmp_path / "run",
        "was recorded for 'push'",
    )
    other_shape = make_dataset(tmp_path / "wide", env_state_dim=15)  # no recording note: the shapes tell
    args = [f"--config_path={RECIPE}", f"--dataset.root={other_shape}"]
    _fails(
        capsys,
        args,
        tmp_path / "run",
        "observation.environment_state has shape (15,), the reach env gives (6,)",
    )


@pytest.mark.slow
def test_a_dataset_with_a_nan_or_an_out_of_range_action_is_refused_before_any_work(tmp_path, capsys):
    for value, message in (
        (
            np.nan,
            "action has 1 frame(s) with a non-finite value (first: nan in column 0 at frame 37, episode 1)",
        ),
        (3.0, "action leaves Fetch's [-1, 1] (3 in column 0 at frame 37, episode 1)"),
    ):
        root = make_dataset(tmp_path / f"bad_{value}", bad_action=value)
        _fails(capsys, [f"--config_path={RECIPE}", f"--dataset.root={root}"], tmp_path / "run", message)


@pytest.mark.slow
def test_demo_resets_need_the_demos_reset_seeds(user_dataset, tmp_path, capsys):
    # LeRobot's own API records no reset seed, so its demos cannot be replayed in the simulator
    args = [f"--config_path={RECIPE}", f"--dataset.root={user_dataset}", "--demo_reset_ratio=0.25"]
    _fails(capsys, args, tmp_path / "run", "does not record (the episodes' 'seed'")


@pytest.mark.slow
def test_invalid_numbers_are_refused_at_parse_time(tmp_path, capsys):
    for flag, message in (
        ("--online_steps=-5", "--online_steps=-5: use 0 or more"),
        ("--batch_size=0", "--batch_size=0"),
    ):
        _fails(capsys, [f"--config_path={RECIPE}", flag], tmp_path / "run", message)


@pytest.mark.slow
def test_a_damaged_dataset_names_the_file(user_dataset, tmp_path, capsys):
    broken = tmp_path / "broken"
    shutil.copytree(user_dataset, broken)
    parquet = next((broken / "data").rglob("*.parquet"))
    parquet.write_bytes(parquet.read_bytes()[: parquet.stat().st_size // 2])  # truncated
    args = [f"--config_path={RECIPE}", f"--dataset.root={broken}"]
    _fails(capsys, args, tmp_path / "run", f"{parquet} is not a readable parquet file")


@pytest.mark.slow
def test_pixels_from_another_camera_rig_are_refused(tmp_path, capsys):
    # a dataset recorded before the workspace rig (its recording note names no rig: the paper's), or an
    # encoder pretrained on such frames, would show the policy other views than the env renders
    import json

    from lerobot_o2o.encoders.checkpoint import save_encoder
    from lerobot_o2o.encoders.config import CurlConfig
    from lerobot_o2o.encoders.model import PixelEncoder

    old = tmp_path / "reach_old_rig"
    shutil.copytree(ROOT / "datasets" / "reach_expert", old)
    note = old / "meta" / "o2o_recording.json"
    info = json.loads(note.read_text())
    info["spec"].pop("camera_rig", None)
    note.write_text(json.dumps(info))
    encoder = tmp_path / "encoder"
    curl = CurlConfig(num_filters=4, feature_dim=16, updates=0, camera_rig="workspace")
    save_encoder(PixelEncoder(curl), curl, encoder)
    pixels = [
        f"--config_path={ROOT / 'configs' / 'paper' / 'tasks' / 'reach_pixels.json'}",
        f"--policy.encoder_path={encoder}",
    ]
    _fails(
        capsys,
        [*pixels, f"--dataset.root={old}"],
        tmp_path / "run",
        "was rendered with the 'paper' camera rig, the env renders 'workspace': re-record it",
    )
    curl.camera_rig = "paper"
    save_encoder(PixelEncoder(curl), curl, encoder)
    _fails(
        capsys,
        [*pixels, f"--dataset.root={ROOT / 'datasets' / 'reach_expert'}"],
        tmp_path / "run",
        "the encoder was pretrained on frames of the 'paper' camera rig",
    )


@pytest.mark.slow
def test_a_folder_opened_again_unchanged_is_not_read_again_and_a_changed_one_is(tmp_path):
    from lerobot_o2o.data.load import open_dataset

    root = tmp_path / "reach"
    shutil.copytree(ROOT / "datasets" / "reach_expert", root)
    first = open_dataset(None, root)
    assert open_dataset(None, root) is first  # (LeRobot's metadata read costs ~1 s)
    info = root / "meta" / "info.json"
    info.write_text(info.read_text() + "\n")  # re-recorded, re-downloaded: the files change
    again = open_dataset(None, root)
    assert again is not first and again.num_frames == first.num_frames
