"""FetchReach: move the grip site to the goal."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_o2o.envs.state import FetchState
from lerobot_o2o.experts.base import GRIPPER_CLOSE, Expert, move_towards


@dataclass
class ReachExpert(Expert):
    # Action per metre of error, in units of a full step (0.05 m): 1.0 asks for the whole error in one step;
    # the mocap lags a little, so slightly more than 1 converges faster without visible overshoot.
    gain: float = 1.5

    def act(self, state: FetchState) -> np.ndarray:
        # Reach ignores the fingers; keep them closed so the commanded value is constant.
        return move_towards(state.gripper_pos, state.goal_pos, GRIPPER_CLOSE, self.gain)
