"""A degraded expert: the expert's action, replaced by a uniform random one with probability ``p`` per step.

Used to record the "non-expert" demonstrations (~20% success). Replacing whole actions was more stable
across tasks than adding Gaussian noise (which barely hurts Reach and wrecks Push's contact).
"""

from __future__ import annotations

import numpy as np

from lerobot_o2o.envs.state import FetchState
from lerobot_o2o.experts.base import Expert


class NonExpert(Expert):
    def __init__(self, expert: Expert, random_action_prob: float, seed: int = 0) -> None:
        if not 0.0 <= random_action_prob <= 1.0:
            raise ValueError(f"random_action_prob must be in [0, 1], got {random_action_prob}")
        self.expert = expert
        self.random_action_prob = float(random_action_prob)
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        # The generator is not reseeded: successive episodes get different noise.
        self.expert.reset()

    def act(self, state: FetchState) -> np.ndarray:
        # Always query the expert, so a stateful one (the grasp counter) sees every step.
        action = self.expert.act(state)
        if self.rng.random() < self.random_action_prob:
            return self.rng.uniform(-1.0, 1.0, size=4).astype(np.float32)
        return action
