"""What produced a result: the package version, the git commit of the source tree (and whether it had
uncommitted changes), and the versions of the libraries that decide the numbers."""

from __future__ import annotations

import subprocess
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

SOURCE_ROOT = Path(__file__).resolve().parents[2]
LIBRARIES = ("lerobot", "torch", "mujoco", "gymnasium-robotics", "numpy")


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(
            ["git", *args], cwd=SOURCE_ROOT, capture_output=True, text=True, timeout=10, check=True
        )
    except (OSError, subprocess.SubprocessError):
        return None  # not a git checkout (an installed wheel) or no git
    return out.stdout.strip()


def provenance() -> dict[str, Any]:
    from lerobot_o2o import __version__

    def library(name: str) -> str | None:
        try:
            return version(name)
        except PackageNotFoundError:
            return None

    status = _git("status", "--porcelain", "--untracked-files=no")
    return {
        "package_version": __version__,
        "git_commit": _git("rev-parse", "HEAD"),
        "git_dirty": None if status is None else bool(status),  # uncommitted changes to tracked files
        "libraries": {name: library(name) for name in LIBRARIES},
    }
