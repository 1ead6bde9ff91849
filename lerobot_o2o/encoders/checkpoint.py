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
from lerobot_o2o.encoders.model import PixelEncoder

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
    """A local folder as is; otherwise a Hub model repo id, downloaded with ``snapshot_download``."""
    path = Path(path_or_repo_id).expanduser()
    if path.exists():
        if revision is not None:
            raise ValueError(
                f"revision={revision!r} is for Hub repo ids, but {str(path)!r} is a local folder"
            )
        folder = path
    elif _REPO_ID.fullmatch(str(path_or_repo_id)):
        from huggingface_hub import snapshot_download
        from huggingface_hub.errors import (
            LocalEntryNotFoundError,
            RepositoryNotFoundError,
            RevisionNotFoundError,
        )

        try:
            folder = Path(snapshot_download(str(path_or_repo_id), revision=revision, repo_type="model"))
        except RevisionNotFoundError:
            raise ValueError(f"encoder repo {path_or_repo_id!r} has no revision {revision!r}") from None
        except RepositoryNotFoundError:
            raise FileNotFoundError(
                f"no encoder folder {str(path)!r} here, and no model repo {str(path_or_repo_id)!r} on the Hub: "
                "pass the output folder of lerobot-o2o-pretrain or a pushed repo id"
            ) from None
        except LocalEntryNotFoundError:  # offline, or the Hub unreachable, and nothing cached
            raise FileNotFoundError(
                f"no encoder folder {str(path)!r} here, and the Hub repo {str(path_or_repo_id)!r} could not be "
                "reached nor found in the local cache: check the path, or go online / set HF_ENDPOINT"
            ) from None
    else:
        raise FileNotFoundError(
            f"no encoder folder {str(path)!r}: pass the output folder of lerobot-o2o-pretrain or a Hub repo id "
            "('<namespace>/<name>')"
        )
    missing = [name for name in (WEIGHTS_NAME, CONFIG_NAME) if not (folder / name).is_file()]
    if missing:
        raise FileNotFoundError(
            f"{str(path_or_repo_id)!r} is not a CURL encoder checkpoint: it lacks {', '.join(missing)} "
            f"(expected {WEIGHTS_NAME} + {CONFIG_NAME}, as written by lerobot-o2o-pretrain)"
        )
    return folder


def _read_config(folder: Path) -> CurlConfig:
    data = json.loads((folder / CONFIG_NAME).read_text())
    if data.get("type") != "curl":
        raise ValueError(f"{folder / CONFIG_NAME} is not a CURL encoder config (type={data.get('type')!r})")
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
    expected = {k: tuple(v.shape) for k, v in encoder.state_dict().items()}
    found = {k: tuple(v.shape) for k, v in state.items()}
    if expected != found:
        diff = sorted(k for k in expected.keys() | found.keys() if expected.get(k) != found.get(k))
        raise ValueError(
            f"{folder / WEIGHTS_NAME} does not match its config.json: tensors {diff[:4]} differ "
            f"(expected {[expected.get(k) for k in diff[:4]]}, found {[found.get(k) for k in diff[:4]]})"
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
        raise ValueError(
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
