"""The policy of ``--policy.type=o2o_td3_rl``: O2O-TD3 itself (LeRobot finds it by its config's name)."""

from __future__ import annotations

from typing import Any

from lerobot_o2o.lerobot_rl.configuration_o2o_td3_rl import O2OTD3RLConfig
from lerobot_o2o.policies.o2o_td3.modeling_o2o_td3 import O2OTD3Policy


class O2OTD3RLPolicy(O2OTD3Policy):
    config_class = O2OTD3RLConfig
    name = "o2o_td3_rl"

    def __init__(self, config: O2OTD3RLConfig, dataset_stats: Any = None, **kwargs: Any):
        # (LeRobot's learner and actor build the policy from the env's features, with no dataset statistics)
        super().__init__(config, dataset_stats if dataset_stats is not None else config.dataset_stats)
