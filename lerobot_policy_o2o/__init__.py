"""Thin import module that LeRobot's plugin discovery finds.

``lerobot.utils.import_utils.register_third_party_plugins`` (called by lerobot-train, lerobot-eval, ...)
imports every installed distribution whose name starts with ``lerobot_policy_`` (or ``lerobot_env_``, ...)
under that exact name. Our distribution is ``lerobot_policy_o2o``; importing it registers this project's
LeRobot configs, so ``--env.type=o2o_fetch`` works with no ``--*.discover_packages_path`` flag.
"""

import sys

import lerobot_o2o  # the gym ids
import lerobot_o2o.envs.configs  # --env.type=o2o_fetch
import lerobot_o2o.lerobot_rl.configuration_o2o_td3_rl  # --policy.type=o2o_td3_rl (LeRobot's actor–learner)
import lerobot_o2o.policies  # --policy.type=o2o_td3
from lerobot_o2o.errors import install_one_line_errors
from lerobot_o2o.policies import lerobot_train_data
from lerobot_o2o.utils import field_help

field_help.install()  # LeRobot's commands parse after plugin discovery: each field's help found once
install_one_line_errors()  # bad input (a damaged policy folder, another task's env) as one line, not a traceback
lerobot_train_data.install()  # under lerobot-train: load only what the policy reads, decoded once
if "lerobot.rl.algorithms" in sys.modules:  # under lerobot.rl's learner or actor: --algorithm.type=o2o_td3
    from lerobot_o2o.lerobot_rl.algorithm import install as install_algorithm

    install_algorithm()

__all__ = ["lerobot_o2o"]
