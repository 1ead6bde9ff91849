"""FERM-SAC's pre/post-processing: LeRobot's default pipeline, as O2O-TD3 (states mean/std-normalised with the
dataset's statistics; images and actions unchanged)."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline, make_default_pre_post_processors

from lerobot_o2o.policies.feature_policy import floor_state_std
from lerobot_o2o.policies.ferm_sac.configuration_ferm_sac import FermSACConfig


def make_ferm_sac_pre_post_processors(
    config: FermSACConfig, dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    stats = floor_state_std(config, dataset_stats)  # see FeaturePolicyConfig.state_std_floor
    return make_default_pre_post_processors(config, stats, normalizer_device=config.device)
