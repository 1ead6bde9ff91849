"""Push LeRobot datasets and trained policies to the Hugging Face Hub and pull them back.

Datasets go through LeRobot's own API (``LeRobotDataset.push_to_hub``); a policy is a folder in LeRobot's
format (``config.json``, ``model.safetensors``, the processors, a ``README.md`` model card), uploaded to a
model repo as it is, so ``lerobot-eval --policy.path=<repo id>`` and ``from_pretrained`` load it from the Hub.

Both helpers talk to whatever endpoint `huggingface_hub` is configured with (`HF_ENDPOINT`, the token from
`HF_TOKEN` or `hf auth login`). They check their input first and turn the usual mistakes into one-line
`ConfigError` / `InputNotFoundError` messages (`lerobot_o2o.errors`: a `ValueError` / `FileNotFoundError`)
that name the problem and the fix, rather than letting LeRobot
fail later in a confusing way. In particular, LeRobot reads a version-like revision (`1.0`, `v1.0`) as a
*codebase version*: it looks the string up among the repo's tags, rewrites `1.0` to `v1.0`, and falls back to
another compatible version tag when the asked one is missing. So `pull_dataset` checks that the revision
exists exactly as given, and `push_dataset` refuses version-like branch names.

lerobot and huggingface_hub are imported inside the functions: importing this module stays cheap.
"""

from __future__ import annotations

import json
import logging
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

from lerobot_o2o.errors import ConfigError, InputNotFoundError

if TYPE_CHECKING:
    from huggingface_hub import GitRefs, HfApi
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

logger = logging.getLogger(__name__)

_REPO_ID = re.compile(r"[\w.-]+/[\w.-]+")
_COMMIT_ID = re.compile(r"[0-9a-f]{7,40}")


def push_dataset(
    root: str | Path,
    repo_id: str,
    *,
    branch: str | None = None,
    tags: list[str] | None = None,
    private: bool | None = None,
    license: str | None = "apache-2.0",
) -> str:
    """Upload the LeRobot dataset in `root` to the dataset repo `repo_id`; returns the pushed commit id.

    This is `LeRobotDataset.push_to_hub`: it creates the repo if needed, uploads every file but the temporary
    `images/` folder, writes a dataset card (with `tags` and `license`), and moves LeRobot's codebase-version tag
    (`v3.0`) to the pushed commit. `branch` pushes to that branch (created from `main` if new) instead of
    `main`; `private` sets the visibility of a repo created by this call.
    """
    _check_repo_id(repo_id)
    root = Path(root).expanduser()
    if not (root / "meta" / "info.json").is_file():
        raise InputNotFoundError(
            f"No LeRobot dataset in {str(root)!r} (no meta/info.json): pass --root=<folder of a recorded "
            "dataset>, e.g. datasets/reach_expert"
        )
    if branch is not None:
        _check_not_version_like(branch)

    from huggingface_hub import HfApi
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_o2o.data.record import RECORDING_INFO, describe

    dataset = LeRobotDataset(repo_id, root=root, video_backend="pyav")  # a local load: no network
    api = HfApi()
    if branch:
        # LeRobot branches off its version tag (`v3.0`), which a new repo does not have yet: create the repo
        # and the branch from `main` first; its own create_branch(exist_ok=True) then finds the branch there.
        api.create_repo(repo_id, repo_type="dataset", private=private, exist_ok=True)
        api.create_branch(repo_id, branch=branch, repo_type="dataset", exist_ok=True)
    card_kwargs = {}
    recording = root / RECORDING_INFO
    if recording.is_file():  # recorded by lerobot-o2o: the Hub card says how, as the local one does
        card_kwargs["dataset_description"] = describe(json.loads(recording.read_text()))
    dataset.push_to_hub(branch=branch, tags=tags, private=private, license=license, **card_kwargs)
    commit = api.repo_info(repo_id, repo_type="dataset", revision=branch or "main").sha
    logger.info("Pushed %s to %s (%s, commit %s)", root, repo_id, branch or "main", commit)
    return commit


def pull_dataset(
    repo_id: str, *, revision: str | None = None, root: str | Path | None = None, **dataset_kwargs: Any
) -> LeRobotDataset:
    """Download the dataset repo `repo_id` at `revision` and load it as a `LeRobotDataset`.

    `revision` is a branch, a tag or a commit id; the default is LeRobot's: the tag of its codebase version
    (`v3.0`), which `push_dataset` sets. Files go to `root` when given (an exact dataset folder, refreshed from
    the Hub: files that did not change are not downloaded again), otherwise to LeRobot's revision-safe snapshot
    cache under `$HF_LEROBOT_HOME/hub`. `dataset_kwargs` go to `LeRobotDataset` (e.g. `video_backend="pyav"`,
    `episodes=[0, 1]`).
    """
    _check_repo_id(repo_id)
    from huggingface_hub import HfApi
    from huggingface_hub.errors import RepositoryNotFoundError
    from lerobot.datasets.dataset_metadata import CODEBASE_VERSION
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    api = HfApi()
    try:
        refs = api.list_repo_refs(repo_id, repo_type="dataset")
    except RepositoryNotFoundError:
        raise ConfigError(
            f"Dataset repo {repo_id!r} not found on the Hub ({api.endpoint}): check the repo id and your token, "
            "or push the dataset first (lerobot-o2o-hub --action=push)"
        ) from None
    _check_revision(api, repo_id, revision, refs)
    if not api.file_exists(
        repo_id, "meta/info.json", repo_type="dataset", revision=revision or CODEBASE_VERSION
    ):
        raise ConfigError(
            f"Dataset repo {repo_id!r} at {revision or CODEBASE_VERSION!r} has no meta/info.json, so it is not a "
            "LeRobot dataset: pass the revision a dataset was pushed to, or push one (lerobot-o2o-hub --action=push)"
        )
    return LeRobotDataset(repo_id, root=root, revision=revision, force_cache_sync=True, **dataset_kwargs)


def _check_repo_id(repo_id: str) -> None:
    if not _REPO_ID.fullmatch(repo_id or ""):
        raise ConfigError(
            f"Invalid repo id {repo_id!r}: use '<namespace>/<name>', e.g. --repo_id=me/reach_expert"
        )


def _check_not_version_like(branch: str) -> None:
    from lerobot.datasets.dataset_metadata import CODEBASE_VERSION
    from lerobot.datasets.utils import is_valid_version

    if is_valid_version(branch):
        raise ConfigError(
            f"Branch name {branch!r} looks like a version, and LeRobot reads version-like revisions as dataset "
            f"codebase versions (its own tag is {CODEBASE_VERSION!r}): use a name like 'release-1' or 'expert-10ep'"
        )


def _check_revision(api: HfApi, repo_id: str, revision: str | None, refs: GitRefs) -> None:
    """Raises ConfigError unless LeRobot will download exactly `revision` (None: its default version tag)."""
    import packaging.version
    from huggingface_hub.errors import RevisionNotFoundError
    from lerobot.datasets.dataset_metadata import CODEBASE_VERSION
    from lerobot.datasets.utils import is_valid_version

    branches, tags = [ref.name for ref in refs.branches], [ref.name for ref in refs.tags]
    available = f"branches: {', '.join(branches) or '-'}; tags: {', '.join(tags) or '-'}"
    if revision is None:
        if CODEBASE_VERSION not in tags + branches:
            raise ConfigError(
                f"Dataset repo {repo_id!r} has no {CODEBASE_VERSION!r} tag, LeRobot's default revision "
                f"({available}): pass --revision=main, or push it with push_dataset, which tags it"
            )
        return
    exists = revision in branches or revision in tags
    if not exists and _COMMIT_ID.fullmatch(revision):
        try:
            api.repo_info(repo_id, repo_type="dataset", revision=revision)
            exists = True
        except RevisionNotFoundError:
            pass
    if not exists:
        raise ConfigError(
            f"Revision {revision!r} not found in dataset repo {repo_id!r} ({available}): "
            "pass one of those or a commit id"
        )
    if is_valid_version(revision) and f"v{packaging.version.parse(revision)}" != revision:
        raise ConfigError(
            f"Revision {revision!r} looks like a version, which LeRobot rewrites to the codebase-version tag "
            f"'v{packaging.version.parse(revision)}': pull a branch or tag whose name is not version-like "
            "(e.g. 'release-1'), or the full commit id"
        )


def push_policy(
    folder: str | Path, repo_id: str, *, branch: str | None = None, private: bool | None = None
) -> str:
    """Upload the LeRobot policy folder ``folder`` (e.g. ``models/reach_state``) to the model repo
    ``repo_id``; returns the pushed commit id. ``branch`` pushes to that branch (created if new)."""
    _check_repo_id(repo_id)
    folder = Path(folder).expanduser()
    missing = [name for name in POLICY_FILES if not (folder / name).is_file()]
    if missing:
        raise InputNotFoundError(
            f"{str(folder)!r} is not a saved LeRobot policy (missing {', '.join(missing)}): pass the folder "
            "lerobot-o2o-train wrote (RUN/policy) or one of models/"
        )
    from huggingface_hub import HfApi

    api = HfApi()
    api.create_repo(repo_id, private=private, exist_ok=True)
    if branch is not None:
        api.create_branch(repo_id, branch=branch, exist_ok=True)
    commit = api.upload_folder(
        repo_id=repo_id, folder_path=folder, revision=branch, commit_message=f"policy from {folder.name}"
    ).oid
    logger.info("Pushed %s to %s (%s, commit %s)", folder, repo_id, branch or "main", commit)
    return commit


def pull_policy(repo_id: str, *, revision: str | None = None, root: str | Path | None = None) -> Path:
    """Download the policy in model repo ``repo_id`` at ``revision`` (default ``main``) into ``root`` (default:
    the Hub cache); returns the folder, which ``from_pretrained`` and ``lerobot-eval --policy.path`` load."""
    _check_repo_id(repo_id)
    from huggingface_hub import HfApi, snapshot_download
    from huggingface_hub.errors import RepositoryNotFoundError, RevisionNotFoundError

    api = HfApi()
    try:
        api.repo_info(repo_id, revision=revision)
    except RepositoryNotFoundError:
        raise ConfigError(
            f"Model repo {repo_id!r} not found on the Hub ({api.endpoint}): check the repo id and your token, "
            "or push the policy first (lerobot-o2o-hub --kind=policy --action=push)"
        ) from None
    except RevisionNotFoundError:
        refs = api.list_repo_refs(repo_id)
        names = [r.name for r in (*refs.branches, *refs.tags)]
        raise ConfigError(
            f"Revision {revision!r} not found in model repo {repo_id!r} (refs: {', '.join(names)}): "
            "pass one of those or a commit id"
        ) from None
    if not api.file_exists(repo_id, "config.json", revision=revision):
        raise ConfigError(
            f"Model repo {repo_id!r} has no config.json at {revision or 'main'!r}: it holds no LeRobot policy; "
            "pass the repo a policy was pushed to (lerobot-o2o-hub --kind=policy --action=push)"
        )
    local = snapshot_download(repo_id, revision=revision, local_dir=None if root is None else Path(root))
    return Path(local)


# what a saved LeRobot policy of this project holds (the model card and the processors' stats aside)
POLICY_FILES = ("config.json", "model.safetensors", "policy_preprocessor.json", "policy_postprocessor.json")
