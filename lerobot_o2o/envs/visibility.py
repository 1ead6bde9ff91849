"""How much of the block, the goal marker and the gripper each camera shows: MuJoCo segmentation renders.

A pixel policy can use only what its views show. :class:`Visibility` renders one camera's segmentation
image (which object each pixel shows) and counts the pixels of the block (``object0``), the goal marker
(the ``target0`` site and the rig's goal disc) and the gripper (its link and both fingers); ``benchmarks/visibility.py`` runs it over
the frames of the shipped demos.
"""

from __future__ import annotations

import mujoco
import numpy as np

from lerobot_o2o.envs.cameras import GOAL_DISC
from lerobot_o2o.envs.rendering import SharedContextRenderer

OBJECTS = ("block", "goal", "goal_sphere", "gripper")


class Visibility:
    """Per-camera pixel counts of the block, the goal marker and the gripper in an
    :class:`~lerobot_o2o.envs.O2OFetchEnv` (wrappers allowed), at the env's image size."""

    def __init__(self, env):
        self.env = env.unwrapped
        model = self.env.sim.model
        size = self.env.image_size
        self._renderer = SharedContextRenderer(model, size, size)
        self._renderer.enable_segmentation_rendering()
        geom = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i): i for i in range(model.ngeom)}
        self._block = geom.get("object0", -1)
        gripper_bodies = {
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
            for name in (
                "robot0:gripper_link",
                "robot0:r_gripper_finger_link",
                "robot0:l_gripper_finger_link",
            )
        }
        self._gripper = np.array([i for i in range(model.ngeom) if model.geom_bodyid[i] in gripper_bodies])
        # the goal marker as the rig draws it: the stock sphere and, where the rig has one, the table disc
        self._goal_sphere = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "target0")
        disc = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, GOAL_DISC)
        self._goal = np.array([self._goal_sphere] + ([disc] if disc >= 0 else []))

    def pixels(self, camera: str) -> dict[str, int]:
        """{"block", "goal", "goal_sphere", "gripper"}: the pixels each covers in ``camera``'s view now
        (unoccluded); "goal" is the whole marker (sphere and disc), "goal_sphere" the sphere alone."""
        sim = self.env.sim
        mujoco.mj_kinematics(sim.model, sim.data)  # as render_camera: draw where the observation says
        self._renderer.update_scene(sim.data, camera=self.env._camera_ids[camera])
        seg = self._renderer.render()  # (H, W, 2): object id, object type
        ids, types = seg[..., 0], seg[..., 1]
        geoms, sites = types == mujoco.mjtObj.mjOBJ_GEOM, types == mujoco.mjtObj.mjOBJ_SITE
        return {
            "block": int((geoms & (ids == self._block)).sum()) if self._block >= 0 else 0,
            "goal": int((sites & np.isin(ids, self._goal)).sum()),
            "goal_sphere": int((sites & (ids == self._goal_sphere)).sum()),  # the goal's height is only here
            "gripper": int((geoms & np.isin(ids, self._gripper)).sum()),
        }

    def close(self) -> None:
        self._renderer.close()
