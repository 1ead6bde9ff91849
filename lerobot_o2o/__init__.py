"""lerobot-o2o: offline-to-online RL for Fetch manipulation from three cameras, as a LeRobot plugin.

Importing the package registers the gym ids (``lerobot_o2o/FetchReach-v4`` ...); it stays light (no
LeRobot import). LeRobot's CLIs import the plugin module :mod:`lerobot_policy_o2o`, which also registers
the LeRobot configs (``--env.type=o2o_fetch``).
"""

__version__ = "0.1.0"

from lerobot_o2o import envs  # noqa: F401  (registers the gym ids)
