"""From a ``{camera: images}`` dict to the stacked ``uint8 (..., 3V, H, W)`` tensor the CNN reads.

Accepted per camera: a torch tensor or numpy array, ``uint8`` in [0, 255] or float in [0, 1] (LeRobot's
dataset frames: float CHW), channels last ``(..., H, W, 3)`` (env observations) or first ``(..., 3, H, W)``.
Floats are turned back into ``uint8`` (exact for frames that were ``uint8 / 255``), so every path feeds the
network the same numbers.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch

from lerobot_o2o.errors import ConfigError


def to_chw_uint8(image: Any, camera: str, image_size: int) -> torch.Tensor:
    """One camera's images as ``uint8 (..., 3, H, W)``; a one-line ValueError for a wrong shape or size
    (a ConfigError for images of another size than the encoder's: bad input, not a bug)."""
    x = torch.from_numpy(np.ascontiguousarray(image)) if isinstance(image, np.ndarray) else image
    if not isinstance(x, torch.Tensor):
        raise ValueError(
            f"camera {camera!r}: expected a torch tensor or numpy array, got {type(image).__name__}"
        )
    if x.dim() < 3 or 3 not in (x.shape[-1], x.shape[-3]):
        raise ValueError(
            f"camera {camera!r}: expected images shaped (..., H, W, 3) or (..., 3, H, W), got {tuple(x.shape)}"
        )
    if x.shape[-1] == 3 and x.shape[-3] != 3:
        x = x.movedim(-1, -3)
    height, width = x.shape[-2:]
    if (height, width) != (image_size, image_size):
        raise ConfigError(
            f"camera {camera!r}: expected {image_size}x{image_size} images (the encoder's image_size), "
            f"found {height}x{width}: render or record at {image_size} px, or use an encoder pretrained on "
            f"{height}x{width} images"
        )
    if x.dtype == torch.uint8:
        return x
    if x.is_floating_point():
        return x.mul(255.0).round_().clamp_(0, 255).to(torch.uint8)
    raise ValueError(f"camera {camera!r}: expected uint8 or float images, got dtype {x.dtype}")


LEROBOT_IMAGE_PREFIX = "observation.images."


def stack_views(images: Mapping[str, Any], cameras: Sequence[str], image_size: int) -> torch.Tensor:
    """Stack ``cameras`` (in that order) along the channel axis: ``uint8 (..., 3 * len(cameras), H, W)``.

    Keys are camera names (the env's ``obs["pixels"]``) or LeRobot feature keys
    (``observation.images.<camera>``, a dataset batch). Other keys are ignored; a missing camera is an error.
    """
    by_camera = {k.removeprefix(LEROBOT_IMAGE_PREFIX): v for k, v in images.items()}
    missing = [c for c in cameras if c not in by_camera]
    if missing:
        raise ConfigError(
            f"images lack camera(s) {missing}: the encoder reads {list(cameras)}, got {sorted(images)}; "
            "give it those cameras, or use an encoder pretrained on the cameras you have"
        )
    views = [to_chw_uint8(by_camera[c], c, image_size) for c in cameras]
    shapes = {c: tuple(v.shape[:-3]) for c, v in zip(cameras, views, strict=True)}
    if len(set(shapes.values())) > 1:
        raise ValueError(f"cameras have different leading (batch) shapes: {shapes}")
    devices = {v.device for v in views}
    if len(devices) > 1:
        raise ValueError(f"cameras are on different devices: {sorted(map(str, devices))}")
    return torch.cat(views, dim=-3)
