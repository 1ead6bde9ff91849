"""Policies in LeRobot's layout. Importing this registers their configs (``--policy.type=...``)."""

from lerobot_o2o.policies.o2o_td3 import O2OTD3Config

__all__ = ["O2OTD3Config"]
