"""Policies in LeRobot's layout. Importing this registers their configs (``--policy.type=...``)."""

from __future__ import annotations

from typing import Any

from lerobot_o2o.policies.feature_config import FeaturePolicyConfig
from lerobot_o2o.policies.ferm_sac import FermSACConfig
from lerobot_o2o.policies.o2o_td3 import O2OTD3Config

__all__ = ["FeaturePolicyConfig", "FermSACConfig", "O2OTD3Config", "make_pre_post_processors", "policy_class"]


def policy_class(config: FeaturePolicyConfig) -> type:
    """The policy class of a config (``o2o_td3`` or ``ferm_sac``)."""
    if isinstance(config, O2OTD3Config):
        from lerobot_o2o.policies.o2o_td3.modeling_o2o_td3 import O2OTD3Policy

        return O2OTD3Policy
    if isinstance(config, FermSACConfig):
        from lerobot_o2o.policies.ferm_sac.modeling_ferm_sac import FermSACPolicy

        return FermSACPolicy
    raise TypeError(f"no policy of this project has config type {type(config).__name__}")


def make_pre_post_processors(config: FeaturePolicyConfig, dataset_stats: Any = None):
    """The policy's LeRobot pre/post-processors (``processor_<type>.py``)."""
    if isinstance(config, FermSACConfig):
        from lerobot_o2o.policies.ferm_sac.processor_ferm_sac import make_ferm_sac_pre_post_processors

        return make_ferm_sac_pre_post_processors(config, dataset_stats)
    from lerobot_o2o.policies.o2o_td3.processor_o2o_td3 import make_o2o_td3_pre_post_processors

    return make_o2o_td3_pre_post_processors(config, dataset_stats)
