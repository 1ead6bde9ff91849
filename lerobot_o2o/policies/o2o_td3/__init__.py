"""O2O-TD3 in LeRobot's layout: configuration_ (registered as ``o2o_td3``), modeling_, processor_."""

from lerobot_o2o.policies.o2o_td3.configuration_o2o_td3 import O2OTD3Config

__all__ = ["O2OTD3Config"]
