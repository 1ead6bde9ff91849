"""What the trainer hands a policy's update: a replay batch (stored features or frames, raw states), which
the policy turns into a feature batch of the same type (``obs``/``next_obs`` then hold the networks'
inputs). The contract between the policies and the trainer lives with the policies (``rl/`` imports it,
never the other way round)."""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class Batch:
    obs: torch.Tensor  # (B, obs_dim) features
    action: torch.Tensor  # (B, A)
    reward: torch.Tensor  # (B,)
    next_obs: torch.Tensor  # (B, obs_dim)
    terminal: torch.Tensor  # (B,) 1.0 where the next state is terminal (never for Fetch's time limit)
    # (B,) bool: the transition comes from the demonstrations; None: all of them (lerobot-train's dataset)
    is_demo: torch.Tensor | None = None
    # (B,) gamma^k for the k steps that ``reward`` sums (n-step returns); None when every k is 1
    discount: torch.Tensor | None = None
    # (B, *frame_shape) the stored encoder inputs of obs / next_obs (fine-tuning); None otherwise
    obs_frames: torch.Tensor | None = None
    next_frames: torch.Tensor | None = None
    # (B, F) a fixed function of obs' / next_obs' stored encoder input, computed once per frame by the buffer
    # (``ReplayBuffer.cache_frames``: the frozen end-of-offline encoder's image features); None: none kept
    obs_cached: torch.Tensor | None = None
    next_cached: torch.Tensor | None = None
    # (B, obs_dim) ``obs`` with each sample's recorded goal where hindsight relabelling (HER) replaced it;
    # None when the batch was not relabelled
    recorded_obs: torch.Tensor | None = None
    # (B,) bool: False where next_obs is no real successor (a dataset episode's last frame); None: all real
    valid: torch.Tensor | None = None
    # A feature batch only (o2o_td3's anchor_frozen_encoder): obs / next_obs through the frozen end-of-offline
    # encoder, what the offline actor reads; None: it reads obs / next_obs
    offline_obs: torch.Tensor | None = None
    offline_next_obs: torch.Tensor | None = None
