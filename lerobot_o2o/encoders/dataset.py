"""Read a LeRobot dataset's camera frames (and the true state, for probes) into memory as ``uint8`` tensors.

The demo datasets are small (10 episodes x 50 frames x 3 views of 100x100x3 = 45 MB), so they are decoded
once and kept in memory. PNG-image columns are decoded straight from ``dataset.hf_dataset`` (measured on 2
cores: 1.3 s for 500 frames x 3 views, against 2.3 s through ``dataset[i]``, which also converts to float);
video features fall back to ``dataset[i]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from lerobot_o2o.data.load import open_dataset
from lerobot_o2o.encoders.views import LEROBOT_IMAGE_PREFIX as IMAGE_PREFIX
from lerobot_o2o.errors import ConfigError


@dataclass
class Frames:
    """All frames of a dataset: images per camera plus what the probe needs."""

    images: dict[str, torch.Tensor]  # camera -> uint8 (N, 3, H, W)
    episode_index: np.ndarray  # (N,) int
    state: np.ndarray | None  # (N, 10) observation.state (gripper xyz, fingers, their deltas), if present
    environment_state: np.ndarray | None  # (N, 6 or 15) block xyz, goal xyz (...), if present
    source: str  # where they came from (for cards and logs)
    action: np.ndarray | None = None  # (N, A) the recorded action at each frame, if present
    reward: np.ndarray | None = None  # (N, 1) next.reward, the reward on arriving at the next frame

    def __len__(self) -> int:
        return len(self.episode_index)

    @property
    def num_episodes(self) -> int:
        return len(np.unique(self.episode_index))

    def stacked(self, cameras: list[str]) -> torch.Tensor:
        """uint8 (N, 3V, H, W), views in ``cameras`` order (the encoder's input layout)."""
        return torch.cat([self.images[c] for c in cameras], dim=1)


def check_cameras(dataset, cameras: list[str], image_size: int) -> None:
    """One-line errors for a camera the dataset lacks or images of another size than the encoder's."""
    keys = dataset.meta.camera_keys
    missing = [c for c in cameras if f"{IMAGE_PREFIX}{c}" not in keys]
    if missing:
        raise ConfigError(
            f"dataset {dataset.repo_id} has no camera(s) {missing}: its camera keys are {keys}; pass "
            f"cameras among them (e.g. --curl.cameras='[global,wrist]')"
        )
    for c in cameras:
        height, width = dataset.meta.features[f"{IMAGE_PREFIX}{c}"]["shape"][:2]
        if (height, width) != (image_size, image_size):
            raise ConfigError(
                f"dataset {dataset.repo_id} camera {c!r}: expected {image_size}x{image_size} images "
                f"(image_size), found {height}x{width}; pass --curl.image_size={height} or record at {image_size}"
            )


def load_frames(
    dataset_or_root,
    cameras: list[str],
    image_size: int,
    repo_id: str | None = None,
    revision: str | None = None,
) -> Frames:
    """Decode every frame of ``cameras`` (and the state columns) of a dataset into memory."""
    dataset = (
        dataset_or_root
        if hasattr(dataset_or_root, "meta")
        else open_dataset(repo_id, dataset_or_root, revision=revision)
    )
    check_cameras(dataset, cameras, image_size)
    table = dataset.hf_dataset.with_format(None)  # plain columns, PIL images (no float conversion)
    images = {}
    for c in cameras:
        key = f"{IMAGE_PREFIX}{c}"
        if key in dataset.meta.video_keys:
            frames = [dataset[i][key] for i in range(len(dataset))]  # float CHW in [0, 1]
            images[c] = (torch.stack(frames) * 255).round().to(torch.uint8)
        else:
            hwc = np.stack([np.asarray(img) for img in table[key]])
            images[c] = torch.from_numpy(hwc).permute(0, 3, 1, 2).contiguous()
    columns = set(table.column_names)

    def column(name: str) -> np.ndarray | None:
        return np.asarray(table[name], dtype=np.float32) if name in columns else None

    return Frames(
        images=images,
        episode_index=np.asarray(table["episode_index"], dtype=np.int64),
        state=column("observation.state"),
        environment_state=column("observation.environment_state"),
        source=f"{dataset.repo_id} ({dataset.root})",
        action=column("action"),
        reward=column("next.reward"),
    )
