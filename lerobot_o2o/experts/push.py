"""FetchPush: slide the block along the table to the goal with the closed fingers.

The phase is re-derived from the state every step (no memory), so a block that slips off the pusher is
simply approached again:

1. ``hold``     block within ``goal_tolerance`` of the goal (or within ``settle_radius`` with the pusher out
                of position): stop, so the block is not nudged past the goal.
2. ``push``     gripper low and behind the block on the block→goal line: move forward along that line.
3. ``descend``  gripper above the pre-push point: go down to pushing height.
4. ``approach`` otherwise: rise to a safe height (clear of the block), then fly above the pre-push point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_o2o.envs.state import FetchState
from lerobot_o2o.experts.base import GRIPPER_CLOSE, Expert, fly_to, hold, move_towards


@dataclass
class PushExpert(Expert):
    # Stop once the block is this close to the goal (success is 5 cm; 1 cm leaves margin for coasting).
    goal_tolerance: float = 0.01
    # A block this close is left alone unless the pusher is already lined up: going round again to gain a
    # centimetre risks knocking it further off than it is (still well inside the 5 cm success radius).
    settle_radius: float = 0.03
    # Pre-push point: this far behind the block centre on the goal→block line (half block 2.5 cm + clearance
    # for the fingers, so descending there does not land on the block).
    standoff: float = 0.06
    # Grip site to block centre when the closed fingers touch the block's back face (measured ≈ 4.5 cm).
    contact_offset: float = 0.045
    # Grip-site height above the block centre while pushing (fingertips reach below the grip site).
    push_height: float = 0.0
    # Height above the block centre that clears it when flying over.
    safe_height: float = 0.06
    # xy error under which the gripper counts as "above the pre-push point" (start descending).
    align_tolerance: float = 0.01
    # While pushing: how far off the block→goal line (lateral) and how far behind the block the pusher may be
    # before it goes back to ``approach``.
    max_lateral: float = 0.025
    max_behind: float = 0.08
    # Within this xy distance of the block, a low gripper rises vertically first (it would knock the block).
    clearance_radius: float = 0.07
    gain: float = 1.5
    # Pushing: lead the contact point by this fraction of the remaining distance (so the push slows down
    # near the goal and the block does not coast past it), capped at ``push_speed`` units (0.05 m) per step.
    push_lead: float = 0.5
    push_speed: float = 0.5

    def _geometry(self, state: FetchState) -> tuple[np.ndarray, float, float, float]:
        """Unit block→goal direction (xy), distance to goal, and the gripper's along/lateral offsets."""
        assert state.object_pos is not None, "PushExpert needs a block"
        to_goal = (state.goal_pos - state.object_pos)[:2]
        dist = float(np.linalg.norm(to_goal))
        u = to_goal / max(dist, 1e-9)
        rel = (state.gripper_pos - state.object_pos)[:2]
        along = float(rel @ u)  # negative = behind the block
        lateral = abs(float(rel[0] * u[1] - rel[1] * u[0]))
        return u, dist, along, lateral

    def phase(self, state: FetchState) -> str:
        u, dist, along, lateral = self._geometry(state)
        obj, grip = state.object_pos, state.gripper_pos
        if dist < self.goal_tolerance:
            return "hold"
        low = grip[2] < obj[2] + self.push_height + 0.01  # at pushing height, with 1 cm of slack
        if low and lateral < self.max_lateral and -self.max_behind < along < 0.0:
            return "push"
        if dist < self.settle_radius:
            return "hold"
        prepush = obj[:2] - u * self.standoff
        if np.linalg.norm(grip[:2] - prepush) < self.align_tolerance:
            return "descend"
        return "approach"

    def act(self, state: FetchState) -> np.ndarray:
        phase = self.phase(state)
        if phase == "hold":
            return hold(GRIPPER_CLOSE)
        u, dist, _, _ = self._geometry(state)
        obj, grip = state.object_pos, state.gripper_pos
        if phase == "push":
            # Aim just ahead of the contact point: the block is pushed, slowing as it nears the goal.
            advance = self.push_lead * dist
            target_xy = obj[:2] - u * (self.contact_offset - advance)
            target = np.array([*target_xy, obj[2] + self.push_height])
            return move_towards(grip, target, GRIPPER_CLOSE, self.gain, max_speed=self.push_speed)
        prepush_xy = obj[:2] - u * self.standoff
        if phase == "descend":
            target = np.array([*prepush_xy, obj[2] + self.push_height])
            return move_towards(grip, target, GRIPPER_CLOSE, self.gain)
        target = np.array([*prepush_xy, obj[2] + self.safe_height])
        return fly_to(grip, target, obj, self.clearance_radius, GRIPPER_CLOSE, self.gain)
