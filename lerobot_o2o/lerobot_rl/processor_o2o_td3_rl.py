"""The pre/post-processors of ``o2o_td3_rl``: O2O-TD3's (LeRobot finds them by the config's name)."""

from lerobot_o2o.policies.o2o_td3.processor_o2o_td3 import make_o2o_td3_pre_post_processors


def make_o2o_td3_rl_pre_post_processors(config, dataset_stats=None):
    return make_o2o_td3_pre_post_processors(config, dataset_stats)
