"""FetchPickAndPlace: grasp the block from above and carry it to the goal (on the table or in the air).

Phases, re-derived from the state every step; the only memory is how many steps the fingers have been
closing on the block (the grasp is trusted only after ``close_steps``), so a dropped block is regrasped:

1. ``carry``    block held (between the fingers, closed for ``close_steps``): move it to the goal, then hold.
2. ``grasp``    block between the open fingers: stop and close.
3. ``descend``  gripper above the block with the fingers open: go down around it.
4. ``approach`` otherwise: open the fingers, rise clear of the block, fly above it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_o2o.envs.state import FetchState
from lerobot_o2o.experts.base import GRIPPER_CLOSE, GRIPPER_OPEN, Expert, fly_to, hold, move_towards


@dataclass
class PickAndPlaceExpert(Expert):
    # Carrying: stop once the block is this close to the goal (success is 5 cm).
    goal_tolerance: float = 0.01
    # Block centre within these distances of the grip site (xy, z) counts as "between the fingers".
    grasp_xy_tolerance: float = 0.015
    grasp_z_tolerance: float = 0.015
    # Steps of closing before the grasp is trusted and lifting starts (fingers need ~3 steps to close).
    close_steps: int = 3
    # Finger opening (m) needed before descending around the block (5 cm cube; fully open ≈ 0.1).
    min_open_width: float = 0.07
    # Approach height above the block centre: clears it with the fingers open.
    hover_height: float = 0.06
    # xy error under which the gripper counts as above the block (start descending).
    align_tolerance: float = 0.008
    # Within this xy distance of the block, a low gripper rises vertically first (it would knock the block).
    clearance_radius: float = 0.07
    gain: float = 1.5

    def __post_init__(self) -> None:
        self._closed_steps = 0

    def reset(self) -> None:
        self._closed_steps = 0

    def phase(self, state: FetchState) -> str:
        assert state.object_pos is not None, "PickAndPlaceExpert needs a block"
        rel = state.object_pos - state.gripper_pos
        between_fingers = (
            np.linalg.norm(rel[:2]) < self.grasp_xy_tolerance and abs(rel[2]) < self.grasp_z_tolerance
        )
        if between_fingers:
            return "carry" if self._closed_steps >= self.close_steps else "grasp"
        if np.linalg.norm(rel[:2]) < self.align_tolerance and state.finger_width > self.min_open_width:
            return "descend"
        return "approach"

    def act(self, state: FetchState) -> np.ndarray:
        phase = self.phase(state)
        obj, grip = state.object_pos, state.gripper_pos
        if phase == "carry":
            if np.linalg.norm(state.goal_pos - obj) < self.goal_tolerance:
                return hold(GRIPPER_CLOSE)
            # Move the grip site by the block's error, so the block (not the grip site) lands on the goal.
            return move_towards(grip, grip + state.goal_pos - obj, GRIPPER_CLOSE, self.gain)
        if phase == "grasp":
            self._closed_steps += 1
            return hold(GRIPPER_CLOSE)
        self._closed_steps = 0  # the block is not in hand (never grasped, or dropped): start over
        if phase == "descend":
            return move_towards(grip, obj, GRIPPER_OPEN, self.gain)
        hover = obj + np.array([0.0, 0.0, self.hover_height])
        return fly_to(grip, hover, obj, self.clearance_radius, GRIPPER_OPEN, self.gain)
