"""The frozen-encoder feature API policies use: camera images in, a 256-d state out.

    encoder = FrozenEncoder.from_pretrained("outputs/encoders/reach_expert")   # or a Hub repo id
    state = encoder.encode(obs["pixels"])            # {camera: uint8 (H, W, 3)} -> float32 (256,)
    states = encoder.encode(batch_of_frames)         # any leading shape: (B, T, 3, H, W) -> (B, T, 256)
    trainable = encoder.module()                     # an nn.Module copy to fine-tune with the policy

The paper freezes the encoder after pretraining, so RL can store one feature vector per transition (an
update then costs what a state-based update costs, CALIBRATION.md); ``random_crop=True`` gives the crop
augmentation on the fly instead.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import torch

from lerobot_o2o.encoders.checkpoint import load_encoder
from lerobot_o2o.encoders.config import CurlConfig
from lerobot_o2o.encoders.model import CameraEncoder, PixelEncoder
from lerobot_o2o.encoders.views import stack_views
from lerobot_o2o.errors import ConfigError


class FrozenEncoder:
    """A pretrained :class:`CameraEncoder`, evaluated without gradient (``torch.inference_mode``)."""

    def __init__(self, encoder: PixelEncoder, config: CurlConfig, chunk_size: int = 256):
        """Freeze a copy of ``encoder`` (the caller's module, e.g. a CURL query encoder still in training, is
        left as it is)."""
        self.config = config
        self.chunk_size = chunk_size  # frames per forward pass (bounds memory for long batches)
        self._module = CameraEncoder(config, copy.deepcopy(encoder)).eval().requires_grad_(False)

    @classmethod
    def from_pretrained(
        cls,
        path_or_repo_id: str | Path,
        *,
        revision: str | None = None,
        feature_dim: int | None = None,
        cameras: Sequence[str] | None = None,
        device: str | torch.device = "cpu",
    ) -> FrozenEncoder:
        """Load an encoder folder or Hub model repo.

        ``feature_dim`` / ``cameras``: what the caller expects; a checkpoint that differs is a ConfigError
        (e.g. a policy configured for the three GSI views given an encoder trained without the goal view).
        """
        encoder, config = load_encoder(path_or_repo_id, revision=revision, device=device)
        if feature_dim is not None and feature_dim != config.feature_dim:
            raise ConfigError(
                f"encoder {str(path_or_repo_id)!r} outputs {config.feature_dim}-d features, "
                f"but {feature_dim}-d were asked for: pass an encoder pretrained with "
                f"--curl.feature_dim={feature_dim}, or ask for {config.feature_dim}"
            )
        if cameras is not None and list(cameras) != config.cameras:
            raise ConfigError(
                f"encoder {str(path_or_repo_id)!r} was trained on cameras {config.cameras}, "
                f"but cameras {list(cameras)} were asked for: pass an encoder pretrained on those "
                f"(lerobot-o2o-pretrain --curl.cameras='[{','.join(cameras)}]'), or inputs with its cameras"
            )
        return cls(encoder, config)

    @property
    def feature_dim(self) -> int:
        return self.config.feature_dim

    @property
    def cameras(self) -> list[str]:
        return list(self.config.cameras)

    @property
    def device(self) -> torch.device:
        return next(self._module.parameters()).device

    def encode(
        self,
        images: Mapping[str, Any],
        *,
        random_crop: bool = False,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """``{camera: images (..., H, W, 3) or (..., 3, H, W)}`` -> float32 ``(..., feature_dim)``, no gradient.

        Images are uint8 (or float in [0, 1]) at the encoder's ``image_size``; extra cameras are ignored.
        Centre crop by default (deterministic); ``random_crop=True`` draws an independent crop per frame.
        The result is on the encoder's device.
        """
        with torch.inference_mode():
            stacked = stack_views(images, self.config.cameras, self.config.image_size).to(self.device)
            lead = stacked.shape[:-3]
            flat = stacked.reshape(-1, *stacked.shape[-3:])
            out = [
                self._module.encode_stacked(flat[i : i + self.chunk_size], random_crop, generator)
                for i in range(0, flat.shape[0], self.chunk_size)
            ]
            features = torch.cat(out) if out else flat.new_zeros((0, self.feature_dim), dtype=torch.float32)
            return features.reshape(*lead, self.feature_dim)

    __call__ = encode

    def module(self, trainable: bool = True) -> CameraEncoder:
        """A copy of the encoder as an ``nn.Module`` (``forward(images, random_crop=False)``) for a policy to
        own: with ``trainable=True`` its parameters require grad, so the policy can fine-tune it; this frozen
        encoder is left unchanged either way."""
        module = copy.deepcopy(self._module)
        return module.train(trainable).requires_grad_(trainable)
