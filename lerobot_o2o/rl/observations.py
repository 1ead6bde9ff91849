"""From env observations and dataset frames to what the replay buffer stores: the policy's feature vectors
(or, when it fine-tunes its encoder, the encoder's input) — the same path ``lerobot-eval`` takes
(``preprocess_observation`` → the policy's preprocessor → ``observation_features``), so a policy trained here
behaves the same when LeRobot evaluates it."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from lerobot.envs.utils import preprocess_observation

from lerobot_o2o.policies.feature_policy import FeaturePolicy


class Featurizer:
    def __init__(self, policy: FeaturePolicy, preprocessor, num_crops: int, seed: int):
        self.policy = policy
        self.preprocessor = preprocessor  # LeRobot pipeline: batch dim, device (states stay raw)
        # Frozen encoder: K crops' features per frame. Fine-tuning: one stored encoder input per frame instead.
        self.stores_frames = policy.stores_encoder_input
        self.encodes_crops = policy.encoder is not None and not self.stores_frames
        self.num_crops = num_crops if self.encodes_crops else 1
        self.generator = torch.Generator().manual_seed(seed)  # crops drawn at insertion

    @property
    def feature_dim(self) -> int:
        """Size of the stored feature vectors (0 when there are none to store)."""
        return self.policy.encoder.feature_dim if self.encodes_crops else 0

    @property
    def state_dim(self) -> int:
        """Width of the stored raw states."""
        return self.policy.state_input.raw_dim

    def frame_spec(self) -> tuple[tuple[int, ...] | None, type]:
        """Shape and dtype of the stored encoder input per frame (``(None, ...)``: none is stored)."""
        if not self.stores_frames:
            return None, np.float16
        curl = self.policy.encoder.config
        blank = torch.zeros(1, curl.in_channels, curl.image_size, curl.image_size, dtype=torch.uint8)
        layers = self.policy.config.frozen_conv_layers
        with torch.no_grad():
            shape = tuple(self.policy.encoder.maps(blank, layers).shape[1:])
        return shape, np.float16 if layers else np.uint8

    def lerobot_batch(self, env_obs: dict[str, Any]) -> dict[str, torch.Tensor]:
        """A (batched) env observation as the policy's normalised input batch."""
        return self.preprocessor(preprocess_observation(env_obs))

    @torch.no_grad()
    def frames(self, batch: dict[str, torch.Tensor]) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Input batch (N frames) -> (features (N, K, feature_dim) of K random crops, raw states (N, S),
        stored encoder inputs (N, *frame_shape) or None)."""
        cfg = self.policy.config
        states = self.policy.raw_states(batch).cpu().numpy()  # raw: the policy normalises what it reads
        stored = self.policy.replay_frames(batch).cpu().numpy() if self.stores_frames else None
        if not self.encodes_crops:
            return np.zeros((len(states), 1, 0), dtype=np.float16), states, stored
        # the K crops of every frame in one encoder call (an independent crop per sample): a quarter of the
        # per-call overhead, ~half the time of K calls at batch 1 (one new frame per env step)
        k = self.num_crops
        images = {
            key: batch[key].unsqueeze(1).expand(-1, k, *batch[key].shape[1:]) for key in cfg.camera_keys
        }
        crops = self.policy.encoder(images, random_crop=True, generator=self.generator)  # (N, K, feature_dim)
        return crops.cpu().numpy().astype(np.float16), states, stored

    @torch.no_grad()
    def act(self, batch: dict[str, torch.Tensor]) -> np.ndarray:
        """Deterministic actions (centre crop), as at evaluation."""
        return self.policy.select_action(batch).cpu().numpy()

    @torch.no_grad()
    def explore(self, batch: dict[str, torch.Tensor], t: int, rng: np.random.Generator) -> np.ndarray:
        """The behaviour policy's actions at schedule time ``t`` (the policy decides how it explores)."""
        self.policy.eval()
        return self.policy.explore_batch(batch, t, rng)
