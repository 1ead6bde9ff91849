"""FERM-SAC's pre/post-processing: LeRobot's default pipeline, as O2O-TD3 (states mean/std-normalised with the
dataset's statistics; images and actions unchanged)."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline

from lerobot_o2o.policies.feature_policy import make_feature_policy_pre_post_processors
from lerobot_o2o.policies.ferm_sac.configuration_ferm_sac import FermSACConfig


def make_ferm_sac_pre_post_processors(
    config: FermSACConfig, dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    return make_feature_policy_pre_post_processors(config, dataset_stats)
