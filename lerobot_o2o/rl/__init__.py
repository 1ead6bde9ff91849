"""Pieces of offline-to-online RL shared by every policy: the schedule (more to come: buffer, trainer, eval)."""
