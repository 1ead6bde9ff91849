"""Offline-to-online RL shared by every policy: the replay buffer, the trainer, evaluation, checkpoints and the
env and evaluation processes (the O2O schedule itself is the policy's: ``policies/o2o_td3/schedule.py``)."""
