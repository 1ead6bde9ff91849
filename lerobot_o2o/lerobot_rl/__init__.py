"""O2O-TD3 in LeRobot's actor–learner (``lerobot.rl``): the learner trains it, an actor streams transitions.

``lerobot.rl`` runs RL as two processes over gRPC: ``python -m lerobot.rl.learner`` updates the policy through
an :class:`~lerobot.rl.algorithms.base.RLAlgorithm`, ``python -m lerobot.rl.actor`` (gym_manipulator's envs,
a real robot) or :mod:`lerobot_o2o.lerobot_rl.actor` (this package's Fetch tasks) acts and streams
transitions. This package gives the learner

- ``--algorithm.type=o2o_td3`` (:mod:`~lerobot_o2o.lerobot_rl.algorithm`): the offline phase on the
  dataset's transitions, the scheduled hand-over and TD3 online, each update the policy's own loss
  (``O2OTD3Policy.rl_loss``, the one ``lerobot-o2o-train`` runs);
- ``--policy.type=o2o_td3_rl``: O2O-TD3's config plus the fields LeRobot's learner and actor read
  (buffer sizes, the gRPC address, threads or processes); its policies load as ``o2o_td3`` ones do.

Both register when LeRobot loads this plugin (``--policy.discover_packages_path=lerobot_policy_o2o``:
``lerobot.rl``'s entry points do not discover plugins by themselves in 0.6.1).
"""
