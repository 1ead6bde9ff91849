"""FERM's RL half (SAC on CURL features, demos in the buffer) in LeRobot's layout, registered as ``ferm_sac``."""

from lerobot_o2o.policies.ferm_sac.configuration_ferm_sac import FermSACConfig

__all__ = ["FermSACConfig"]
