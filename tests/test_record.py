"""Recording expert episodes into LeRobot datasets: round trip, metadata, overwrite and interruption safety."""

import json

import numpy as np
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_o2o.data import record as rec
from lerobot_o2o.data.record import RECORDING_INFO, RecordingSpec, record
from lerobot_o2o.scripts import record as record_cli

SIZE = 64  # small frames keep the tests fast (an encoder pretrained on them crops 56 px or less)


@pytest.fixture(scope="module")
def reach_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("rec") / "reach_expert"
    spec = RecordingSpec(task="reach", num_episodes=2, seed=7, image_size=SIZE)
    return record(spec, repo_id="test/reach_expert", root=root)


@pytest.mark.slow
def test_dataset_round_trips_through_plain_lerobot_dataset(reach_dataset):
    ds = LeRobotDataset("test/reach_expert", root=reach_dataset.root, video_backend="pyav")
    assert ds.num_episodes == 2 and ds.num_frames == 100
    assert ds.meta.camera_keys == [f"observation.images.{c}" for c in ("global", "wrist", "goal")]
    assert ds.meta.video_keys == []  # stored as images, not videos
    frame = ds[0]
    for key in ds.meta.camera_keys:
        assert frame[key].shape == (3, SIZE, SIZE)
    assert frame["observation.state"].shape == (10,)
    assert frame["observation.environment_state"].shape == (6,)
    assert frame["action"].shape == (4,)
    assert frame["task"] == "Move the gripper to the red goal marker."
    rewards = np.array(ds.hf_dataset["next.reward"])
    assert set(np.unique(rewards)) <= {-1.0, 0.0}
    done = np.array(ds.hf_dataset["next.done"])
    episode = np.array(ds.hf_dataset["episode_index"])
    # done marks exactly the last frame of each episode
    assert done.sum() == 2 and all(done[episode == e][-1] for e in (0, 1))


def test_images_are_the_rendered_views(reach_dataset):
    # The first frame of episode 0 is the reset observation of seed 7.
    from lerobot_o2o.envs import O2OFetchEnv

    env = O2OFetchEnv("reach", image_size=SIZE)
    obs, info = env.reset(seed=7)
    env.close()
    ds = LeRobotDataset("test/reach_expert", root=reach_dataset.root, video_backend="pyav")
    stored = (ds[0]["observation.images.goal"].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
    np.testing.assert_array_equal(stored, obs["pixels"]["goal"])
    np.testing.assert_allclose(
        ds[0]["observation.environment_state"][3:].numpy(), info["goal_pos"], atol=1e-6
    )


def test_episode_metadata_records_success_and_seed(reach_dataset):
    episodes = reach_dataset.meta.episodes
    assert list(episodes["success"]) == [True, True]
    assert list(episodes["seed"]) == [7, 8]
    info = json.loads((reach_dataset.root / RECORDING_INFO).read_text())
    assert info["episodes"] == 2 and info["spec"]["mode"] == "expert"
    card = (reach_dataset.root / "README.md").read_text()
    assert "expert" in card and "successful episodes only" in card and "lerobot-o2o-record" in card


@pytest.mark.slow
def test_non_expert_dataset_keeps_failed_episodes(tmp_path):
    spec = RecordingSpec(task="reach", mode="non_expert", num_episodes=3, seed=0, image_size=SIZE)
    ds = record(spec, repo_id="test/reach_non_expert", root=tmp_path / "ne")
    info = json.loads((ds.root / RECORDING_INFO).read_text())
    assert info["attempts"] == 3  # nothing dropped
    assert not all(ds.meta.episodes["success"])  # ~20% success: failures are kept


@pytest.mark.slow
def test_existing_folder_needs_overwrite(tmp_path, reach_dataset):
    root = tmp_path / "ds"
    root.mkdir()
    spec = RecordingSpec(task="reach", num_episodes=1, image_size=SIZE)
    with pytest.raises(FileExistsError, match="already exists: pass --overwrite=true"):
        record(spec, repo_id="test/x", root=root)
    ds = record(spec, repo_id="test/x", root=root, overwrite=True)
    assert ds.num_episodes == 1


@pytest.mark.slow
def test_interrupted_recording_leaves_no_loadable_dataset(tmp_path, monkeypatch):
    from lerobot_o2o import experts

    real = experts.make_expert

    class Interrupting:
        def __init__(self, expert):
            self.expert, self.calls = expert, 0

        def reset(self):
            self.expert.reset()

        def act(self, state):
            self.calls += 1
            if self.calls > 70:  # in the second episode, after the first was saved
                raise KeyboardInterrupt
            return self.expert.act(state)

    monkeypatch.setattr(experts, "make_expert", lambda *a, **k: Interrupting(real(*a, **k)))
    root = tmp_path / "killed"
    with pytest.raises(KeyboardInterrupt):
        record(RecordingSpec(task="reach", num_episodes=3, image_size=SIZE), repo_id="test/k", root=root)
    # nothing at the destination, and the half-written episodes are discarded
    assert not root.exists()
    assert not (tmp_path / ".killed.partial").exists()
    # the next run records normally
    monkeypatch.setattr(experts, "make_expert", real)
    ds = record(RecordingSpec(task="reach", num_episodes=1, image_size=SIZE), repo_id="test/k", root=root)
    assert ds.num_episodes == 1 and not (tmp_path / ".killed.partial").exists()


@pytest.mark.slow
def test_expert_that_keeps_failing_stops_with_a_message(tmp_path, monkeypatch):
    from lerobot_o2o import experts

    class Still:
        def reset(self):
            pass

        def act(self, state):
            return np.zeros(4, dtype=np.float32)

    monkeypatch.setattr(experts, "make_expert", lambda *a, **k: Still())
    spec = RecordingSpec(task="reach", num_episodes=2, image_size=SIZE, max_attempts=2)
    with pytest.raises(RuntimeError, match="only 0/2 successful episodes in 2 attempts"):
        record(spec, repo_id="test/f", root=tmp_path / "f")
    assert not (tmp_path / "f").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--task=stack"], "unknown task 'stack': choose one of reach, push, pick_and_place"),
        (["--cameras=[global,top]"], "invalid cameras ['global', 'top']"),
        (
            ["--image_size=12"],
            "image_size=12 is below the encoder's smallest crop (16 px): use --image_size >= 16",
        ),
        (["--mode=random"], "unknown mode 'random'"),
    ],
)
def test_cli_rejects_bad_input_with_one_line(args, message, capsys, tmp_path):
    with pytest.raises(SystemExit) as exit_info:
        record_cli.main([*args, f"--dataset.root={tmp_path / 'x'}"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("lerobot-o2o-record: error: ") and message in err and "\n" not in err
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_small_frames_pretrain_an_encoder_that_crops_less(reach_dataset, tmp_path, capsys):
    from lerobot_o2o.encoders import FrozenEncoder
    from lerobot_o2o.scripts import pretrain as pretrain_cli

    out = tmp_path / "encoder"
    tiny = ["--curl.updates=2", "--curl.batch_size=16", "--curl.num_filters=8", "--curl.feature_dim=32"]
    args = [f"--dataset.root={reach_dataset.root}", f"--output_dir={out}", f"--curl.image_size={SIZE}", *tiny]
    with pytest.raises(SystemExit):  # the default 84 px crop does not fit: the error names the fix
        pretrain_cli.main(args)
    assert "pass a --curl.crop_size <= image_size" in capsys.readouterr().err
    pretrain_cli.main([*args, "--curl.crop_size=56"])
    encoder = FrozenEncoder.from_pretrained(out)
    frame = LeRobotDataset("test/reach_expert", root=reach_dataset.root, video_backend="pyav")[0]
    features = encoder.encode({k: v[None] for k, v in frame.items() if k.startswith("observation.images.")})
    assert features.shape == (1, 32) and torch.isfinite(features).all()  # the three views stacked


def test_cli_refuses_an_existing_folder_before_rendering(tmp_path, monkeypatch, capsys):
    # the command's entry point, as the installed command calls it (its own start-up: tests/test_cli.py)
    def no_recording(*args, **kwargs):
        raise AssertionError("recording started before the folder was checked")

    monkeypatch.setattr(rec, "record", no_recording)
    (tmp_path / "x").mkdir()
    with pytest.raises(SystemExit) as exit_info:
        record_cli.main([f"--dataset.root={tmp_path / 'x'}"])
    assert exit_info.value.code == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        f"lerobot-o2o-record: error: dataset folder {tmp_path / 'x'} already exists: "
        "pass --overwrite=true to replace it, or choose another --dataset.root"
    )


@pytest.mark.slow
def test_cli_records_with_a_json_config(tmp_path, capsys):
    config = tmp_path / "cfg.json"
    config.write_text(json.dumps({"task": "reach", "num_episodes": 1, "image_size": SIZE}))
    record_cli.main([f"--config_path={config}", f"--dataset.root={tmp_path / 'r'}"])
    assert "reach/expert: 1 episodes, 50 frames" in capsys.readouterr().out
    assert LeRobotDataset("lerobot_o2o/reach_expert", root=tmp_path / "r").num_episodes == 1


def test_spec_fields_are_checked():
    with pytest.raises(ValueError, match="num_episodes=0"):
        RecordingSpec(num_episodes=0)
    assert rec.dataset_features("reach", ["global"], 100)["observation.images.global"]["shape"] == (
        100,
        100,
        3,
    )


# -- errors: bad input is one line, exit status 2, nothing written; a bug keeps its traceback --------------
def test_cli_into_an_existing_folder_exits_2_with_one_line_and_leaves_it_as_it_was(tmp_path, capsys):
    root = tmp_path / "x"
    root.mkdir()
    (root / "mine.txt").write_text("kept")
    with pytest.raises(SystemExit) as exit_info:
        record_cli.main(["--num_episodes=1", f"--image_size={SIZE}", f"--dataset.root={root}"])
    assert exit_info.value.code == 2
    assert capsys.readouterr().err.splitlines() == [
        f"lerobot-o2o-record: error: dataset folder {root} already exists: pass --overwrite=true to replace "
        "it, or choose another --dataset.root"
    ]
    assert [p.name for p in tmp_path.iterdir()] == ["x"]  # no partial folder beside it
    assert [p.name for p in root.iterdir()] == ["mine.txt"] and (root / "mine.txt").read_text() == "kept"


@pytest.mark.slow
def test_cli_with_an_expert_that_keeps_failing_exits_2_and_writes_nothing(tmp_path, monkeypatch, capsys):
    from lerobot_o2o import experts

    class Still:
        def reset(self):
            pass

        def act(self, state):
            return np.zeros(4, dtype=np.float32)

    monkeypatch.setattr(experts, "make_expert", lambda *a, **k: Still())
    root = tmp_path / "f"
    args = ["--num_episodes=1", "--max_attempts=1", f"--image_size={SIZE}", f"--dataset.root={root}"]
    with pytest.raises(SystemExit) as exit_info:
        record_cli.main(args)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err  # the progress bar, then the error
    assert "Traceback" not in err and err.count("error:") == 1
    last = err.strip().splitlines()[-1]
    assert (
        last.startswith("lerobot-o2o-record: error: only 0/1 successful episodes")
        and "--max_attempts" in last
    )
    assert not list(tmp_path.iterdir())


def test_bad_recording_input_is_an_o2o_error():
    from lerobot_o2o.errors import ConfigError, OutputExistsError

    with pytest.raises(ConfigError, match="unknown mode 'random'"):
        RecordingSpec(mode="random")
    with pytest.raises(OutputExistsError):
        rec.check_destination(rec.Path(__file__).parent, overwrite=False)


def test_cli_keeps_the_traceback_of_an_internal_error(tmp_path, monkeypatch, capsys):
    def broken(*args, **kwargs):
        raise RuntimeError("bug")

    monkeypatch.setattr(rec, "record", broken)
    with pytest.raises(RuntimeError, match="bug"):
        record_cli.main([f"--image_size={SIZE}", f"--dataset.root={tmp_path / 'x'}"])
    assert "error:" not in capsys.readouterr().err
