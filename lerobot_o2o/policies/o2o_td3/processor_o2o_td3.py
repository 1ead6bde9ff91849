"""O2O-TD3's pre/post-processing: LeRobot's default pipeline (rename, batch, device, normalise; unnormalise,
to CPU). States are mean/std-normalised with the dataset's statistics; images and actions pass unchanged
(the encoder reads [0, 1] images itself; Fetch actions are already in [-1, 1]). The std of the states is
floored first (``FeaturePolicyConfig.state_std_floor``)."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline

from lerobot_o2o.policies.feature_policy import make_feature_policy_pre_post_processors
from lerobot_o2o.policies.o2o_td3.configuration_o2o_td3 import O2OTD3Config


def make_o2o_td3_pre_post_processors(
    config: O2OTD3Config, dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    return make_feature_policy_pre_post_processors(config, dataset_stats)
