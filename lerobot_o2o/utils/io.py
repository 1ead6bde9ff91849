"""Small file-system helpers: outputs appear complete or not at all."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any


def partial_path(destination: Path) -> Path:
    """The hidden sibling folder an output is written into before it is renamed into place."""
    return destination.parent / f".{destination.name}.partial"


def replace_dir(partial: Path, destination: Path) -> None:
    """Rename the finished folder ``partial`` to ``destination``, replacing what was there.

    The old folder is moved aside first and deleted only once the new one is in place, so at any moment
    ``destination`` is either the old complete output or the new one.
    """
    if destination.exists():
        trash = destination.parent / f".{destination.name}.old"
        shutil.rmtree(trash, ignore_errors=True)
        destination.rename(trash)
        partial.rename(destination)
        shutil.rmtree(trash)
    else:
        partial.rename(destination)


def write_json(path: Path, data: Any) -> None:
    """``data`` as indented JSON at ``path``, written beside it and renamed: never half-written."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    tmp.replace(path)
