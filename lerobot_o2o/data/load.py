"""Opening a LeRobot dataset for training, with one-line errors for the usual mistakes.

A local ``root`` that holds no dataset is reported as such, never fetched from the Hub in its place (pass
no root to download ``repo_id`` into LeRobot's cache), and a file that cannot be read is named before
LeRobot's loader fails on it with a long traceback.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from lerobot_o2o.data.record import RECORDING_INFO
from lerobot_o2o.envs import TASKS
from lerobot_o2o.errors import ConfigError, InputNotFoundError

# Opening a local dataset costs ~1 s (LeRobot reads its episode metadata through `datasets`, column by
# column): a process that opens the same unchanged folder again (the runs of a sweep, the tests) gets the
# dataset it opened before. Readers never modify it.
_OPENED: dict[tuple, object] = {}


def open_dataset(repo_id: str | None, root: str | Path | None, revision: str | None = None):
    """A ``LeRobotDataset`` from a local ``root`` (which must hold one) or, with no root, the Hub."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    if repo_id is None and root is None:
        raise ConfigError("no dataset given: pass --dataset.root=<folder> and/or --dataset.repo_id=<ns/name>")
    if root is None:
        return LeRobotDataset(repo_id, revision=revision, video_backend="pyav")
    root = Path(root).expanduser()
    check_local_dataset(root)
    key = (repo_id, str(root.resolve()), revision, _fingerprint(root))
    if key not in _OPENED:
        _OPENED[key] = LeRobotDataset(
            repo_id or f"local/{root.name}", root=root, revision=revision, video_backend="pyav"
        )
        while len(_OPENED) > 4:  # the first opened goes
            del _OPENED[next(iter(_OPENED))]
    return _OPENED[key]


def _fingerprint(root: Path) -> tuple:
    """Every file of the dataset with its size and modification time: a re-recorded, re-downloaded or
    damaged dataset is opened anew."""
    stats = ((p, p.stat()) for p in sorted(root.rglob("*")) if p.is_file())
    return tuple((str(p.relative_to(root)), st.st_size, st.st_mtime_ns) for p, st in stats)


def check_local_dataset(root: Path) -> None:
    """One-line errors for a folder that is not a readable LeRobot dataset (no network, reads no frames)."""
    info = root / "meta" / "info.json"
    if not info.is_file():
        what = "does not exist" if not root.exists() else "holds no LeRobot dataset (no meta/info.json)"
        raise InputNotFoundError(
            f"dataset folder {str(root)!r} {what}: pass the folder of a recorded dataset with --dataset.root "
            "(e.g. datasets/reach_expert), or --dataset.root=null to download --dataset.repo_id from the Hub"
        )
    try:
        json.loads(info.read_text())
    except json.JSONDecodeError as err:
        raise ConfigError(f"{info} is not valid JSON ({err}): re-record or re-download the dataset") from None
    import pyarrow.parquet as pq

    for path in sorted((root / "data").rglob("*.parquet")) + sorted((root / "meta").rglob("*.parquet")):
        try:
            pq.read_metadata(path)
        except Exception as err:  # pyarrow raises several types for a damaged file
            raise ConfigError(
                f"{path} is not a readable parquet file ({type(err).__name__}: {err}): the dataset is damaged; "
                "re-record it (lerobot-o2o-record) or download it again"
            ) from None


def recording_spec(dataset) -> dict | None:
    """What lerobot-o2o-record wrote about how it made the dataset (its ``RecordingSpec``), or None for a
    dataset made some other way."""
    note = Path(dataset.root) / RECORDING_INFO
    return json.loads(note.read_text()).get("spec", {}) if note.is_file() else None


def check_dataset_task(dataset, task: str) -> None:
    """One-line errors before any work for a dataset that cannot train ``task``: no rewards, or recorded for
    another task (its task string is another task's, or lerobot-o2o-record's note says so)."""

    if "next.reward" not in dataset.meta.features:
        raise ConfigError(
            f"dataset {dataset.repo_id!r} has no 'next.reward' feature (found {sorted(dataset.meta.features)}): "
            "RL needs the reward after each action; record it with lerobot-o2o-record or add the column"
        )
    spec = recording_spec(dataset)
    if spec is not None:
        recorded = spec.get("task")
    else:
        strings = set(dataset.meta.tasks.index) if dataset.meta.tasks is not None else set()
        recorded = next((name for name, spec in TASKS.items() if spec.description in strings), None)
    if recorded is not None and recorded != task:
        raise ConfigError(
            f"dataset {dataset.repo_id!r} ({dataset.root}) was recorded for {recorded!r}, the config trains "
            f"{task!r}: pass --task={recorded}, or a {task} dataset with --dataset.root"
        )


def dataset_camera_rig(dataset) -> str | None:
    """The camera rig (envs/cameras.py RIGS) a dataset's frames were rendered with: from lerobot-o2o-record's
    note; a note from before rigs existed means the first one ("paper"); no note (a dataset made some other
    way): None, unknown."""
    spec = recording_spec(dataset)
    return None if spec is None else spec.get("camera_rig", "paper")


def check_dataset_rig(dataset, camera_rig: str, encoder_rig: str | None) -> None:
    """A pixel run renders ``camera_rig``: its demos and its encoder must have seen the same views."""
    recorded = dataset_camera_rig(dataset)
    if recorded is not None and recorded != camera_rig:
        raise ConfigError(
            f"dataset {dataset.repo_id!r} ({dataset.root}) was rendered with the {recorded!r} camera rig, the env "
            f"renders {camera_rig!r}: re-record it (lerobot-o2o-record --task=... --overwrite=true "
            f"--dataset.root={dataset.root}) and pretrain its encoder again, or pass --camera_rig={recorded}"
        )
    if encoder_rig is not None and encoder_rig != camera_rig:
        raise ConfigError(
            f"the encoder was pretrained on frames of the {encoder_rig!r} camera rig, the env renders "
            f"{camera_rig!r}: pretrain it again on a dataset of this rig (lerobot-o2o-pretrain), or pass "
            f"--camera_rig={encoder_rig}"
        )


def check_env_shapes(dataset, task: str, state_keys: list[str]) -> None:
    """The dataset's low-dimensional features have the shapes the task's env gives (a Push dataset on Reach,
    or another robot's data, fails here rather than after minutes of training)."""
    expected = {
        "observation.state": 10,
        "observation.environment_state": len(TASKS[task].environment_state_names),
    }
    for key in state_keys:
        found = tuple(dataset.meta.features[key]["shape"])
        if found != (expected[key],):
            raise ConfigError(
                f"dataset {dataset.repo_id!r}: {key} has shape {found}, the {task} env gives ({expected[key]},) "
                f"(names: {dataset.meta.features[key].get('names')}): pass a {task} dataset, or --task of the "
                "dataset's task"
            )
    action = tuple(dataset.meta.features.get("action", {}).get("shape", ()))
    if action != (4,):
        raise ConfigError(
            f"dataset {dataset.repo_id!r}: action has shape {action}, Fetch's is (4,) [dx, dy, dz, gripper]"
        )


def numeric_columns(dataset, keys: list[str]):
    """The dataset's ``keys`` columns (those it has) as numpy arrays, one row per frame, read from the Arrow
    table alone: indexing the LeRobot dataset's own table decodes every camera frame of each row it touches
    (a state run's start decoded its demos' frames ~30 times over)."""
    present = [k for k in keys if k in dataset.hf_dataset.column_names]
    rows = dataset.hf_dataset.select_columns(present).with_format("numpy")[:]
    return {k: np.stack(rows[k]) if rows[k].dtype == object else rows[k] for k in present}


def check_dataset_values(dataset, keys: list[str]) -> None:
    """One-line errors before any work for numbers that would break training later: a non-finite value in
    ``action``, ``next.reward`` or any of ``keys`` (the state features read), an action outside Fetch's
    [-1, 1]. Without this a NaN stops the run at its first updates with a traceback."""
    columns = numeric_columns(dataset, ["episode_index", "action", "next.reward", *keys])
    episodes = columns.pop("episode_index")
    for key, column in columns.items():
        values = np.asarray(column, dtype=np.float64).reshape(len(episodes), -1)
        bad = ~np.isfinite(values)
        if bad.any():
            row, column = np.argwhere(bad)[0]
            raise ConfigError(
                f"dataset {dataset.repo_id!r}: {key} has {int(bad.any(1).sum())} frame(s) with a non-finite "
                f"value (first: {values[row, column]} in column {column} at frame {row}, episode "
                f"{episodes[row]}): fix or drop those episodes and recompute the dataset's statistics"
            )
        if key == "action" and np.abs(values).max() > 1.0 + 1e-6:
            row, column = np.unravel_index(np.abs(values).argmax(), values.shape)
            raise ConfigError(
                f"dataset {dataset.repo_id!r}: action leaves Fetch's [-1, 1] ({values[row, column]:.4g} in "
                f"column {column} at frame {row}, episode {episodes[row]}): scale the actions to [-1, 1] "
                "(Fetch's action space: [dx, dy, dz] in units of 5 cm per step, then the gripper)"
            )
