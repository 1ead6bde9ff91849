"""Hub round trips with the real huggingface_hub client and LeRobot, against the local Hub of the conftest."""

from pathlib import Path

import pytest
import torch
from huggingface_hub import HfApi, snapshot_download
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_o2o.data.hub import pull_dataset, push_dataset
from lerobot_o2o.scripts import hub as hub_cli


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _assert_same_files(original: Path, pulled: Path) -> None:
    """Every file of `original` is in `pulled`, byte for byte (the Hub adds README.md and .gitattributes)."""
    original_files, pulled_files = _files(original), _files(pulled)
    assert original_files, "nothing to compare"
    missing = sorted(set(original_files) - set(pulled_files))
    assert not missing, f"not pulled: {missing}"
    changed = [name for name, data in original_files.items() if pulled_files[name] != data]
    assert not changed, f"pulled files differ: {changed}"


def _assert_same_dataset(pulled: LeRobotDataset, original_root: Path) -> None:
    original = LeRobotDataset(pulled.repo_id, root=original_root, video_backend="pyav")
    assert (pulled.num_episodes, pulled.num_frames) == (original.num_episodes, original.num_frames) == (2, 10)
    first, expected = pulled[0], original[0]
    assert first.keys() == expected.keys()
    for key, value in expected.items():
        assert torch.equal(first[key], value) if isinstance(value, torch.Tensor) else first[key] == value, key


@pytest.mark.slow
def test_dataset_push_then_pull_by_tag_and_by_branch_is_byte_identical(
    local_hub, tiny_lerobot_dataset, tmp_path
):
    _, root = tiny_lerobot_dataset
    repo_id = "o2o-tests/round-trip"
    commit = push_dataset(root, repo_id, tags=["o2o"])

    refs = HfApi().list_repo_refs(repo_id, repo_type="dataset")
    assert {ref.name: ref.target_commit for ref in refs.branches} == {"main": commit}
    assert {ref.name: ref.target_commit for ref in refs.tags} == {"v3.0": commit}  # LeRobot's version tag

    by_branch = pull_dataset(repo_id, revision="main", root=tmp_path / "pulled_main", video_backend="pyav")
    assert by_branch.root == tmp_path / "pulled_main"
    by_tag = pull_dataset(repo_id, revision="v3.0", video_backend="pyav")  # no root: LeRobot's snapshot cache
    assert commit in str(by_tag.root)  # the cache is keyed by the commit the tag resolved to
    for pulled in (by_branch, by_tag):
        _assert_same_files(root, pulled.root)
        _assert_same_dataset(pulled, root)
        assert "LeRobot" in (pulled.root / "README.md").read_text()  # the dataset card LeRobot pushed

    # Pushing the same data again makes no new commit (the client skips unchanged files) and keeps the tag.
    assert push_dataset(root, repo_id, tags=["o2o"]) == commit
    assert HfApi().list_repo_refs(repo_id, repo_type="dataset").tags[0].target_commit == commit


@pytest.mark.slow
def test_pull_refreshes_a_root_that_holds_an_older_revision(local_hub, make_tiny_lerobot_dataset, tmp_path):
    repo_id, root = "o2o-tests/refreshed", tmp_path / "pulled"
    push_dataset(make_tiny_lerobot_dataset("first", num_episodes=2), repo_id)
    assert pull_dataset(repo_id, revision="main", root=root, video_backend="pyav").num_episodes == 2
    push_dataset(make_tiny_lerobot_dataset("second", num_episodes=3), repo_id)
    # LeRobot alone would load the stale local copy; pull_dataset syncs it with the Hub first.
    assert pull_dataset(repo_id, revision="main", root=root, video_backend="pyav").num_episodes == 3


@pytest.mark.slow
def test_dataset_push_to_a_new_branch_of_a_new_repo(local_hub, tiny_lerobot_dataset, tmp_path):
    _, root = tiny_lerobot_dataset
    repo_id = "o2o-tests/on-a-branch"
    commit = push_dataset(root, repo_id, branch="release-1")

    refs = HfApi().list_repo_refs(repo_id, repo_type="dataset")
    assert {ref.name for ref in refs.branches} == {"main", "release-1"}
    assert [(ref.name, ref.target_commit) for ref in refs.tags] == [("v3.0", commit)]
    assert HfApi().list_repo_files(repo_id, repo_type="dataset") == [".gitattributes"]  # main untouched
    pulled = pull_dataset(repo_id, revision="release-1", root=tmp_path / "pulled", video_backend="pyav")
    _assert_same_files(root, pulled.root)


def test_model_repo_round_trip_is_byte_identical(local_hub, tmp_path):
    from safetensors.torch import save_file

    folder = tmp_path / "policy"
    folder.mkdir()
    save_file({"weight": torch.arange(12, dtype=torch.float32).reshape(3, 4)}, folder / "model.safetensors")
    (folder / "config.json").write_text('{"type": "o2o_td3", "hidden_dim": 256}\n')
    (folder / "logs").mkdir()
    (folder / "logs" / "train.txt").write_text("step 1\n")

    api, repo_id = HfApi(), "o2o-tests/policy"
    api.create_repo(repo_id)
    api.create_repo(repo_id, exist_ok=True)  # the 409 answer is accepted
    commit = api.upload_folder(repo_id=repo_id, folder_path=folder, commit_message="policy").oid
    api.create_tag(repo_id, tag="trained", revision=commit)

    tree = {f.path: f for f in api.list_repo_tree(repo_id, recursive=True)}
    assert tree["model.safetensors"].lfs is not None and tree["config.json"].lfs is None
    info = api.get_paths_info(repo_id, ["config.json", "logs", "not-there.txt"])
    assert [(type(i).__name__, i.path) for i in info] == [("RepoFile", "config.json"), ("RepoFolder", "logs")]
    downloaded = Path(snapshot_download(repo_id, revision="trained", cache_dir=tmp_path / "cache"))
    _assert_same_files(folder, downloaded)

    # Deleting a folder, then a file, makes two more commits; the tag still points at the first upload.
    api.delete_folder("logs", repo_id=repo_id)
    api.delete_file("config.json", repo_id=repo_id)
    assert api.list_repo_files(repo_id) == [".gitattributes", "model.safetensors"]
    assert len(api.list_repo_commits(repo_id)) == 4  # initial commit, upload, two deletions
    assert "logs/train.txt" in api.list_repo_files(repo_id, revision="trained")


def test_downloads_answer_byte_ranges(local_hub):
    import httpx

    api, repo_id = HfApi(), "o2o-tests/ranges"
    api.create_repo(repo_id, repo_type="dataset")
    api.upload_file(
        path_or_fileobj=bytes(range(256)), path_in_repo="data.bin", repo_id=repo_id, repo_type="dataset"
    )
    url = f"{local_hub.url}/datasets/{repo_id}/resolve/main/data.bin"
    response = httpx.get(url, headers={"Range": "bytes=10-19"})
    assert response.status_code == 206 and response.content == bytes(range(10, 20))
    assert response.headers["Content-Range"] == "bytes 10-19/256"
    assert httpx.get(url, headers={"Range": "bytes=999-"}).status_code == 416


def _one_line(error: pytest.ExceptionInfo) -> str:
    message = str(error.value)
    assert "\n" not in message
    return message


def test_pull_of_a_missing_repo_says_so_in_one_line(local_hub):
    with pytest.raises(ValueError, match="'o2o-tests/nothing-here' not found on the Hub") as error:
        pull_dataset("o2o-tests/nothing-here")
    assert "push the dataset first" in _one_line(error)


@pytest.mark.parametrize("revision", ["no-such-branch", "v1.0", "0123456789abcdef0123456789abcdef01234567"])
def test_pull_of_a_missing_revision_says_so_in_one_line(local_hub, tiny_lerobot_dataset, revision):
    _, root = tiny_lerobot_dataset
    push_dataset(root, "o2o-tests/revisions")
    # v1.0 would otherwise reach LeRobot's version lookup and fail with a ForwardCompatibilityError.
    with pytest.raises(ValueError, match=f"Revision '{revision}' not found") as error:
        pull_dataset("o2o-tests/revisions", revision=revision)
    assert "tags: v3.0" in _one_line(error)


@pytest.mark.parametrize(
    ("revision", "message"),
    [(None, "has no 'v3.0' tag, LeRobot's default revision"), ("main", "not a LeRobot dataset")],
)
def test_pull_of_a_repo_without_a_dataset_says_so_in_one_line(local_hub, revision, message):
    HfApi().create_repo("o2o-tests/not-a-dataset", repo_type="dataset", exist_ok=True)
    with pytest.raises(ValueError, match=message) as error:
        pull_dataset("o2o-tests/not-a-dataset", revision=revision)
    _one_line(error)


@pytest.mark.slow
def test_pull_refuses_a_revision_lerobot_would_rewrite(local_hub, tiny_lerobot_dataset):
    _, root = tiny_lerobot_dataset
    commit = push_dataset(root, "o2o-tests/rewritten")
    HfApi().create_tag("o2o-tests/rewritten", tag="1.0", revision=commit, repo_type="dataset")
    with pytest.raises(ValueError, match=r"rewrites to the codebase-version tag 'v1\.0'") as error:
        pull_dataset("o2o-tests/rewritten", revision="1.0")
    _one_line(error)


def test_push_of_a_missing_folder_says_so_in_one_line(tmp_path):
    with pytest.raises(FileNotFoundError, match="No LeRobot dataset in") as error:
        push_dataset(tmp_path / "never_recorded", "o2o-tests/missing")
    assert "--root=" in _one_line(error)


def test_push_refuses_a_version_like_branch(tiny_lerobot_dataset):
    _, root = tiny_lerobot_dataset
    with pytest.raises(ValueError, match="looks like a version") as error:
        push_dataset(root, "o2o-tests/versioned", branch="v1.0")
    _one_line(error)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--action=pull", "--repo_id=o2o-tests/nothing-here"], "not found on the Hub"),
        (["--action=push", "--repo_id=o2o-tests/x", "--root=/no/such/dataset"], "No LeRobot dataset in"),
        (["--action=push", "--repo_id=o2o-tests/x"], "push needs the dataset folder"),
        (["--action=fetch", "--repo_id=o2o-tests/x"], "--action must be one of push, pull"),
        (["--action=pull", "--repo_id=no-namespace"], "Invalid repo id"),
    ],
)
def test_cli_exits_2_with_a_one_line_message(local_hub, args, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        hub_cli.main(args)
    assert exit_info.value.code == 2
    stderr = capsys.readouterr().err.strip()
    assert stderr.startswith("lerobot-o2o-hub: error:") and message in stderr and "\n" not in stderr


@pytest.mark.slow
def test_cli_pushes_and_pulls(local_hub, tiny_lerobot_dataset, tmp_path, capsys):
    _, root = tiny_lerobot_dataset
    hub_cli.main(["--action=push", "--repo_id=o2o-tests/cli", f"--root={root}"])
    assert "pushed" in capsys.readouterr().out
    hub_cli.main(
        ["--action=pull", "--repo_id=o2o-tests/cli", "--revision=main", f"--root={tmp_path / 'pulled'}"]
    )
    assert "2 episodes, 10 frames" in capsys.readouterr().out
    _assert_same_files(root, tmp_path / "pulled")


@pytest.mark.slow
def test_recorded_dataset_round_trips_with_its_card_and_episode_metadata(local_hub, tmp_path):
    from huggingface_hub import hf_hub_download

    from lerobot_o2o.data.record import RecordingSpec, record

    spec = RecordingSpec(task="reach", num_episodes=1, seed=3, image_size=84)
    recorded = record(spec, repo_id="o2o-tests/recorded", root=tmp_path / "recorded")
    push_dataset(recorded.root, "o2o-tests/recorded")
    card = Path(hf_hub_download("o2o-tests/recorded", "README.md", repo_type="dataset")).read_text()
    assert "Scripted **expert** demonstrations" in card and "lerobot-o2o-record --task=reach" in card
    pulled = pull_dataset(
        "o2o-tests/recorded", revision="main", root=tmp_path / "pulled", video_backend="pyav"
    )
    assert list(pulled.meta.episodes["success"]) == [True] and list(pulled.meta.episodes["seed"]) == [3]
    assert pulled.meta.camera_keys == recorded.meta.camera_keys
    assert torch.equal(pulled[10]["observation.images.wrist"], recorded[10]["observation.images.wrist"])


def _saved_policy(folder: Path) -> Path:
    """A small state-mode O2O-TD3 policy saved as lerobot-o2o-train saves one (weights and processors)."""
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    from policy_helpers import state_config

    from lerobot_o2o.policies import make_pre_post_processors
    from lerobot_o2o.policies.o2o_td3 import O2OTD3Config
    from lerobot_o2o.policies.o2o_td3.modeling_o2o_td3 import O2OTD3Policy

    torch.manual_seed(0)
    policy = O2OTD3Policy(state_config(O2OTD3Config, hidden_dims=[16, 16]))
    pre, post = make_pre_post_processors(policy.config)
    for saved in (policy, pre, post):
        saved.save_pretrained(folder)
    return folder


@pytest.mark.slow
def test_policy_push_then_pull_is_byte_identical_and_loads(local_hub, tmp_path, capsys):
    from lerobot_o2o.data.hub import pull_policy, push_policy
    from lerobot_o2o.policies.o2o_td3.modeling_o2o_td3 import O2OTD3Policy

    folder = _saved_policy(tmp_path / "policy")
    commit = push_policy(folder, "o2o-tests/reach_state")
    pulled = pull_policy("o2o-tests/reach_state", root=tmp_path / "pulled")
    _assert_same_files(folder, pulled)
    assert HfApi().repo_info("o2o-tests/reach_state").sha == commit
    batch = {"observation.state": torch.randn(3, 10), "observation.environment_state": torch.randn(3, 6)}
    original, loaded = O2OTD3Policy.from_pretrained(folder), O2OTD3Policy.from_pretrained(pulled)
    torch.testing.assert_close(loaded.select_action(batch), original.select_action(batch))
    # the CLI: push to a branch, pull it back
    hub_cli.main(
        [
            "--kind=policy",
            "--action=push",
            "--repo_id=o2o-tests/cli_policy",
            f"--root={folder}",
            "--branch=r1",
        ]
    )
    hub_cli.main(
        [
            "--kind=policy",
            "--action=pull",
            "--repo_id=o2o-tests/cli_policy",
            "--revision=r1",
            f"--root={tmp_path / 'cli'}",
        ]
    )
    assert "pulled o2o-tests/cli_policy@r1" in capsys.readouterr().out
    _assert_same_files(folder, tmp_path / "cli")


def test_policy_push_and_pull_mistakes_say_so_in_one_line(local_hub, tmp_path):
    from lerobot_o2o.data.hub import pull_policy, push_policy

    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match=r"not a saved LeRobot policy .*missing config.json"):
        push_policy(tmp_path / "empty", "o2o-tests/nothing")
    with pytest.raises(ValueError, match="Model repo 'o2o-tests/absent' not found"):
        pull_policy("o2o-tests/absent")
    push_policy(_saved_policy(tmp_path / "policy"), "o2o-tests/present")
    with pytest.raises(ValueError, match="Revision 'nope' not found in model repo"):
        pull_policy("o2o-tests/present", revision="nope")


# -- errors: bad input is one line, exit status 2, nothing written; a bug keeps its traceback --------------
@pytest.mark.parametrize("kind", ["dataset", "policy"])
def test_cli_pull_of_a_missing_repo_exits_2_with_one_line_and_writes_nothing(
    local_hub, kind, tmp_path, capsys
):
    root = tmp_path / "pulled"
    with pytest.raises(SystemExit) as exit_info:
        hub_cli.main(
            [f"--kind={kind}", "--action=pull", "--repo_id=o2o-tests/nothing-here", f"--root={root}"]
        )
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1, err
    assert (
        err[0].startswith("lerobot-o2o-hub: error: ")
        and "'o2o-tests/nothing-here' not found on the Hub" in err[0]
    )
    assert "push" in err[0]  # ... and how to fix it
    assert not list(tmp_path.iterdir())


def test_bad_hub_input_is_an_o2o_error(local_hub, tmp_path):
    from lerobot_o2o.data.hub import pull_policy, push_policy
    from lerobot_o2o.errors import ConfigError, InputNotFoundError

    with pytest.raises(ConfigError, match="not found on the Hub"):
        pull_dataset("o2o-tests/nothing-here")
    with pytest.raises(ConfigError, match="Invalid repo id"):
        pull_dataset("no-namespace")
    with pytest.raises(ConfigError, match="not found on the Hub"):
        pull_policy("o2o-tests/nothing-here")
    with pytest.raises(InputNotFoundError, match="No LeRobot dataset in"):
        push_dataset(tmp_path / "nothing", "o2o-tests/x")
    with pytest.raises(InputNotFoundError, match="not a saved LeRobot policy"):
        push_policy(tmp_path / "nothing", "o2o-tests/x")


def test_cli_keeps_the_traceback_of_an_internal_error(monkeypatch, capsys):
    from lerobot_o2o.data import hub

    def broken(*args, **kwargs):
        raise RuntimeError("bug")

    monkeypatch.setattr(hub, "pull_dataset", broken)
    with pytest.raises(RuntimeError, match="bug"):
        hub_cli.main(["--action=pull", "--repo_id=o2o-tests/anything"])
    assert "error:" not in capsys.readouterr().err
