"""Encoder checkpoints on disk and on the Hub: a folder with ``model.safetensors`` + ``config.json``.

``model.safetensors`` holds the *query* encoder (the one whose features RL uses; CURL's key encoder and W are
training-time only). ``config.json`` is :meth:`CurlConfig.to_dict`. The pretraining run adds a ``README.md``
card and ``train_config.json`` beside them. huggingface_hub is imported inside the functions.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import torch

from lerobot_o2o.encoders.config import CurlConfig
from lerobot_o2o.encoders.model import PixelEncoder, drop_keypoint_bias
from lerobot_o2o.errors import ConfigError, InputNotFoundError

WEIGHTS_NAME = "model.safetensors"
CONFIG_NAME = "config.json"
_REPO_ID = re.compile(r"[\w.-]+/[\w.-]+")


def save_encoder(encoder: PixelEncoder, config: CurlConfig, folder: str | Path) -> Path:
    """Write ``encoder``'s weights and ``config`` into ``folder`` (created if needed)."""
    from safetensors.torch import save_file

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().contiguous() for k, v in encoder.state_dict().items()}
    save_file(state, str(folder / WEIGHTS_NAME), metadata={"format": "pt", "type": "curl"})
    (folder / CONFIG_NAME).write_text(json.dumps(config.to_dict(), indent=2) + "\n")
    return folder


def resolve_checkpoint(path_or_repo_id: str | Path, revision: str | None = None) -> Path:
    """A local folder as is; otherwise a Hub model repo id, downloaded with ``snapshot_download``.

    What looks like a path and is not there is a missing folder, reported without asking the Hub: a ``Path``,
    or a string that starts with ``.``, ``/`` or ``~``, is not a valid ``<namespace>/<name>`` repo id, or
    whose first component exists locally (``outputs/encoders/nope``, ``outputs/nope``).
    """
    path = Path(path_or_repo_id).expanduser()
    if path.exists():
        if revision is not None:
            raise ConfigError(
                f"revision={revision!r} is for Hub repo ids, but {str(path)!r} is a local folder: drop the "
                "revision, or pass the repo id"
            )
        folder = path
    elif _is_local_path(path_or_repo_id):
        raise InputNotFoundError(_missing_folder(path_or_repo_id, path))
    else:
        folder = _download(str(path_or_repo_id), revision)
    missing = [name for name in (WEIGHTS_NAME, CONFIG_NAME) if not (folder / name).is_file()]
    if missing:
        raise InputNotFoundError(
            f"{str(path_or_repo_id)!r} is not a CURL encoder checkpoint: it lacks {', '.join(missing)} "
            f"(expected {WEIGHTS_NAME} + {CONFIG_NAME}, as written by lerobot-o2o-pretrain): pass the output "
            "folder of lerobot-o2o-pretrain or a pushed repo id"
        )
    return folder


def _is_local_path(path_or_repo_id: str | Path) -> bool:
    """Whether a name that is not on disk is a path (a missing folder) rather than a Hub repo id."""
    if isinstance(path_or_repo_id, Path):
        return True
    name = str(path_or_repo_id)
    if name.startswith((".", "/", "~")) or not _is_repo_id(name):
        return True
    return Path(name.split("/", 1)[0]).exists()  # "outputs/nope": a folder under a local one


def _is_repo_id(name: str) -> bool:
    """``<namespace>/<name>``, and a name huggingface_hub accepts (no ``..``, ``--``, trailing ``.git``, ...)."""
    if not _REPO_ID.fullmatch(name):
        return False
    from huggingface_hub.utils import HFValidationError, validate_repo_id

    try:
        validate_repo_id(name)
    except HFValidationError:
        return False
    return True


def _missing_folder(path_or_repo_id: str | Path, path: Path) -> str:
    name = str(path_or_repo_id)
    why = ""
    first = name.split("/", 1)[0]
    if isinstance(path_or_repo_id, str) and _is_repo_id(name) and Path(first).exists():
        why = f" (read as a path, not a Hub repo id, since {first!r} is a local folder)"
    return (
        f"no encoder folder {str(path)!r}{why}: pass the output folder of lerobot-o2o-pretrain (e.g. "
        "outputs/encoders/reach_expert) or a Hub repo id ('<namespace>/<name>')"
    )


def _download(repo_id: str, revision: str | None) -> Path:
    from huggingface_hub import snapshot_download
    from huggingface_hub.errors import LocalEntryNotFoundError, RepositoryNotFoundError, RevisionNotFoundError

    try:
        return Path(snapshot_download(repo_id, revision=revision, repo_type="model"))
    except RevisionNotFoundError:
        raise ConfigError(
            f"encoder repo {repo_id!r} has no revision {revision!r}: pass one of its branches, tags or "
            "commit ids, or no revision for main"
        ) from None
    except RepositoryNotFoundError:
        raise InputNotFoundError(
            f"no encoder folder {repo_id!r} here, and no model repo {repo_id!r} on the Hub: "
            "pass the output folder of lerobot-o2o-pretrain or a pushed repo id"
        ) from None
    except LocalEntryNotFoundError:  # offline, or the Hub unreachable, and nothing cached
        raise InputNotFoundError(
            f"no encoder folder {repo_id!r} here, and the Hub repo {repo_id!r} could not be "
            "reached nor found in the local cache: check the path, or go online / set HF_ENDPOINT"
        ) from None


def _read_config(folder: Path) -> CurlConfig:
    try:
        data = json.loads((folder / CONFIG_NAME).read_text())
    except json.JSONDecodeError as err:
        raise ConfigError(
            f"{folder / CONFIG_NAME} is not valid JSON ({err}): restore it, or pretrain the encoder again"
        ) from None
    if not isinstance(data, dict) or data.get("type") != "curl":
        found = data.get("type") if isinstance(data, dict) else type(data).__name__
        raise ConfigError(
            f"{folder / CONFIG_NAME} is not a CURL encoder config (type={found!r}): pass the output folder "
            "of lerobot-o2o-pretrain or a pushed encoder repo"
        )
    return CurlConfig.from_dict(data)


def load_encoder_config(path_or_repo_id: str | Path, revision: str | None = None) -> CurlConfig:
    """A checkpoint's config alone (cameras, sizes), without building the network or reading weights."""
    return _read_config(resolve_checkpoint(path_or_repo_id, revision))


def load_encoder(
    path_or_repo_id: str | Path, revision: str | None = None, device: str | torch.device = "cpu"
) -> tuple[PixelEncoder, CurlConfig]:
    """Load a checkpoint's encoder (eval mode) and config; every weight must match the config exactly."""
    from safetensors.torch import load_file

    folder = resolve_checkpoint(path_or_repo_id, revision)
    config = _read_config(folder)
    encoder = PixelEncoder(config)
    state = load_file(str(folder / WEIGHTS_NAME), device=str(device))
    drop_keypoint_bias(state, prefix="spatial_softmax.")  # before comparing shapes, as loading would
    expected = {k: tuple(v.shape) for k, v in encoder.state_dict().items()}
    found = {k: tuple(v.shape) for k, v in state.items()}
    if expected != found:
        diff = sorted(k for k in expected.keys() | found.keys() if expected.get(k) != found.get(k))
        raise ConfigError(
            f"{folder / WEIGHTS_NAME} does not match its config.json: tensors {diff[:4]} differ "
            f"(expected {[expected.get(k) for k in diff[:4]]}, found {[found.get(k) for k in diff[:4]]}); "
            "restore the checkpoint's config.json, or pretrain the encoder again"
        )
    encoder.load_state_dict(state, strict=True)
    return encoder.to(device).eval(), config


def push_encoder(
    folder: str | Path,
    repo_id: str,
    *,
    private: bool | None = None,
    branch: str | None = None,
    commit_message: str = "Upload CURL encoder",
) -> str:
    """Upload an encoder folder to the model repo ``repo_id`` (created if needed); returns the commit id."""
    if not _REPO_ID.fullmatch(repo_id or ""):
        raise ConfigError(
            f"invalid repo id {repo_id!r}: use '<namespace>/<name>', e.g. --repo_id=me/curl_reach"
        )
    resolve_checkpoint(folder)  # refuse to push something that would not load
    from huggingface_hub import HfApi

    api = HfApi()
    api.create_repo(repo_id, repo_type="model", private=private, exist_ok=True)
    if branch:
        api.create_branch(repo_id, branch=branch, repo_type="model", exist_ok=True)
    info = api.upload_folder(
        repo_id=repo_id,
        folder_path=str(folder),
        repo_type="model",
        revision=branch,
        commit_message=commit_message,
    )
    return info.oid
