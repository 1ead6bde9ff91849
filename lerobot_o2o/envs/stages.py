"""Where an episode of a multi-stage task got to: the stages a policy passes on the way to success.

Success alone says nothing about *why* a PickAndPlace policy fails (it never reaches the block? grasps it
and drops it? lifts it and misses the goal?). Each stage is tracked at any step of the episode:

* PickAndPlace: ``reached`` (the grip site within ``REACH_DISTANCE`` of the block centre), ``grasped``
  (both fingers touch the block, or the block is ``GRASP_LIFT`` above its start), ``lifted`` (the block is
  ``LIFT_HEIGHT`` above its start), ``at_goal`` (the env's success test);
* Push: ``touched`` (the gripper or a finger touches the block), ``moved_to_goal`` (the block came
  ``MOVED_CLOSER`` closer to the goal than at the start), ``at_goal``;
* Reach: ``at_goal``.

Contacts are read from MuJoCo's contact list (``data.contact``), positions from :class:`FetchState`.
"""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np

REACH_DISTANCE = 0.03  # m: the block is a 5 cm cube, so the grip site is then at its faces
GRASP_LIFT = 0.02  # m above the block's start: held off the table
LIFT_HEIGHT = 0.05  # m above the block's start: carried, not just tipped or dragged
MOVED_CLOSER = 0.02  # m closer to the goal than at the start

STAGES: dict[str, tuple[str, ...]] = {
    "reach": ("at_goal",),
    "push": ("touched", "moved_to_goal", "at_goal"),
    "pick_and_place": ("reached", "grasped", "lifted", "at_goal"),
}


class StageTracker:
    """Tracks one episode's stages on an :class:`~lerobot_o2o.envs.O2OFetchEnv` (wrappers allowed):
    :meth:`reset` after ``env.reset``, :meth:`step` after every ``env.step``, then :meth:`result`."""

    def __init__(self, env):
        self.env = env.unwrapped
        self.stages = STAGES[self.env.task_name]
        model = self.env.sim.model
        geom = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i): i for i in range(model.ngeom)}
        self._fingers = {geom["robot0:r_gripper_finger_link"], geom["robot0:l_gripper_finger_link"]}
        self._gripper = self._fingers | {geom["robot0:gripper_link"]}
        self._block = geom.get("object0")
        self._reached: dict[str, bool] = {}

    def reset(self, is_success: bool = False) -> None:
        state = self.env.state
        self._start_z = None if state.object_pos is None else float(state.object_pos[2])
        self._start_distance = (
            None if state.object_pos is None else float(np.linalg.norm(state.goal_pos - state.object_pos))
        )
        self._reached = dict.fromkeys(self.stages, False)
        self._reached["at_goal"] = bool(is_success)

    def step(self, is_success: bool) -> None:
        state, reached = self.env.state, self._reached
        reached["at_goal"] |= bool(is_success)
        if state.object_pos is None:
            return
        touching = self._touching()
        rise = float(state.object_pos[2]) - self._start_z
        if "reached" in reached:
            reached["reached"] |= bool(np.linalg.norm(state.object_pos - state.gripper_pos) < REACH_DISTANCE)
            reached["grasped"] |= self._fingers <= touching or rise >= GRASP_LIFT
            reached["lifted"] |= rise >= LIFT_HEIGHT
        else:
            reached["touched"] |= bool(self._gripper & touching)
            distance = float(np.linalg.norm(state.goal_pos - state.object_pos))
            reached["moved_to_goal"] |= distance <= self._start_distance - MOVED_CLOSER

    def result(self) -> dict[str, bool]:
        return dict(self._reached)

    def _touching(self) -> set[int]:
        """The geoms in contact with the block now."""
        pairs = self.env.sim.data.contact.geom  # (ncon, 2): the active contacts' geom pairs
        with_block = pairs[(pairs == self._block).any(axis=1)]
        return set(with_block[with_block != self._block].tolist())


class StageInfo(gym.Wrapper):
    """Adds ``info["stages"]``, the stages the episode reached so far (a :class:`StageTracker`), to every
    ``reset`` and ``step``: evaluation reads them from an env wherever it runs (this process or another)."""

    def __init__(self, env):
        super().__init__(env)
        self.tracker = StageTracker(env)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.tracker.reset(info["is_success"])
        return obs, {**info, "stages": self.tracker.result()}

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.tracker.step(info["is_success"])
        return obs, reward, terminated, truncated, {**info, "stages": self.tracker.result()}
