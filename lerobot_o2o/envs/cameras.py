"""The three-camera rig added to the stock Fetch models, without touching installed files.

* ``global`` — a fixed world camera: under the default ``workspace`` rig, low at the front-left corner of
  the table and framed on where blocks and goals are sampled; under the ``paper`` rig, in front of the
  table looking back at the robot, with the whole table and arm in view (:data:`RIGS`).
* ``wrist`` — a hand-eye camera attached to ``robot0:gripper_link``, behind the palm and looking along
  the fingers: it moves with the gripper and sees the fingers and whatever is between them.
* ``goal`` — the goal-aware (GSI) view: a world camera re-aimed at each episode's goal, from the side of
  the table the goal is on, so the goal marker and whatever arrives there are in view.

The goal marker is drawn as the rig says: the stock 2 cm sphere at the goal and, under ``workspace``, a disc
of the success radius (5 cm) on the table under it. Markers are sites, so physics never sees them.

Cameras are added to an :class:`mujoco.MjSpec` parsed from the installed XML (includes and meshes
resolve relative to it). They are appended after the stock cameras and refer to nothing by index, so
the stock env code (which addresses sites/bodies by name, and the goal site as index 0) is unaffected.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from lerobot_o2o.errors import ConfigError

CAMERA_NAMES = ("global", "wrist", "goal")
CAMERA_PREFIX = "o2o_"  # model-level names, so they cannot clash with the stock cameras
GOAL_DISC = CAMERA_PREFIX + "goal_disc"  # the drawn goal region on the table (a site: no physics)
TABLE_TOP_Z = 0.4  # the stock table's top surface (body at z 0.2, half-height 0.2)
GOAL_DISC_Z = TABLE_TOP_Z + 0.001  # the disc's centre: its 1 mm half-height just above the table


@dataclass(frozen=True)
class Rig:
    """What the views show: the global camera's placement and the goal marker as drawn.

    The markers are sites (drawn, never collided with), so physics, experts and true-state runs are the same
    under every rig; only the pixels differ.
    """

    name: str
    global_eye: tuple[float, float, float]  # world position of the fixed global camera
    global_target: tuple[float, float, float]  # the point it looks at
    global_fovy: float  # its vertical field of view, degrees
    goal_sphere_radius: float  # the stock goal marker (a red sphere at the goal); stock 0.02 m; 0: hidden
    goal_disc_radius: float  # 0: none; else a flat disc of this radius on the table under the goal

    @property
    def draws_goal(self) -> bool:
        """Whether the views show the goal through a marker (sphere or disc) in the scene."""
        return bool(self.goal_sphere_radius or self.goal_disc_radius)


RIGS: dict[str, Rig] = {
    # The first rig, which every pixel result before `workspace` was measured with (docs/cameras_*.png): the
    # whole table and the arm in the global view, the stock 2 cm goal sphere.
    "paper": Rig("paper", (2.05, 0.75, 1.05), (1.15, 0.75, 0.45), 50.0, 0.02, 0.0),
    # Chosen by measurement (benchmarks/visibility.py, docs/benchmarks.md "Camera rig"): the global view
    # framed on where blocks and goals are sampled, low and from the front-left of the table, so the gripper
    # above the block rarely hides it; the success region (5 cm around the goal) drawn as a disc on the table
    # under the goal, so the goal's x, y show in every view even while the sphere is hidden.
    "workspace": Rig("workspace", (1.85, 0.10, 0.85), (1.32, 0.75, 0.48), 36.0, 0.02, 0.05),
    # The workspace view with no goal drawn: for a policy given the goal as a vector (goal_vector), whose
    # hindsight-relabelled goals a drawn marker would contradict.
    "workspace_unmarked": Rig("workspace_unmarked", (1.85, 0.10, 0.85), (1.32, 0.75, 0.48), 36.0, 0.0, 0.0),
}
DEFAULT_RIG = "workspace"


def check_rig(name: str) -> Rig:
    if name not in RIGS:
        raise ValueError(f"unknown camera rig {name!r}: choose one of {', '.join(RIGS)}")
    return RIGS[name]


def check_views_hide_goal(cameras: list[str], rig_name: str) -> None:
    """Hindsight relabelling swaps the goal a policy reads as a vector (goal_vector): views that show the
    recorded goal would contradict the relabelled one, so they are refused."""
    rig = check_rig(rig_name)
    shown = ["the goal camera (aimed at the recorded goal)"] if "goal" in cameras else []
    if rig.draws_goal:
        shown.append(f"the {rig.name!r} rig's goal marker")
    if shown:
        raise ConfigError(
            f"her_ratio with goal_vector relabels the goal, but {' and '.join(shown)} show the recorded "
            "one: record the dataset with --camera_rig=workspace_unmarked and pretrain its encoder on "
            "cameras [global, wrist], or set her_ratio=0"
        )


def check_views_show_goal(cameras: list[str], rig_name: str) -> None:
    """Rendered hindsight (rendered_hindsight) relabels a goal the policy sees in its views: some view must
    show it (the goal camera, or a rig that draws the marker)."""
    rig = check_rig(rig_name)
    if not cameras or not ("goal" in cameras or rig.draws_goal):
        raise ConfigError(
            f"rendered_hindsight relabels the goal the views show, but the policy reads "
            f"{list(cameras) or 'no camera'} on the {rig.name!r} rig, which draws no goal: use a rig that "
            "draws it (workspace) or the goal camera, or give the goal as a vector (policy.goal_vector) "
            "with HER (policy.her_ratio)"
        )


# Wrist camera in the gripper_link frame: +x points out along the fingers (down in the world, since
# the gripper's orientation is fixed), so the camera sits behind the palm (-x) and slightly off-axis
# (+z) so the palm mesh does not fill the view, looking along +x and back towards the fingers.
WRIST_POS = np.array([-0.03, 0.0, 0.08])
WRIST_LOOK_DIR = np.array([1.0, 0.0, -0.8])  # along the fingers, tilted back so they stay in view
WRIST_UP = np.array([0.0, 0.0, 1.0])
WRIST_FOVY = 70.0

GOAL_DISTANCE = 0.57  # metres from the goal
GOAL_ELEVATION_DEG = 23.0  # looking down at the goal by this angle
GOAL_FOVY = 45.0
TABLE_CENTER_Y = 0.75  # the goal camera looks from the side of the table (in y) the goal is on


@dataclass(frozen=True)
class CameraPose:
    pos: np.ndarray  # (3,) position in the parent frame
    quat: np.ndarray  # (4,) orientation (w, x, y, z) in the parent frame


WORLD_UP = np.array([0.0, 0.0, 1.0])


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = WORLD_UP) -> CameraPose:
    """Pose of a MuJoCo camera at ``eye`` looking at ``target`` (cameras look along their local -z)."""
    return look_along(eye, np.asarray(target, dtype=np.float64) - eye, up)


def look_along(eye: np.ndarray, direction: np.ndarray, up: np.ndarray) -> CameraPose:
    forward = np.asarray(direction, dtype=np.float64)
    forward = forward / np.linalg.norm(forward)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    cam_up = np.cross(right, forward)
    rot = np.stack([right, cam_up, -forward], axis=1)  # columns: camera x, y, z in the parent frame
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rot.flatten())
    return CameraPose(np.asarray(eye, dtype=np.float64).copy(), quat)


def goal_camera_pose(goal: np.ndarray) -> CameraPose:
    """Where the goal camera goes for a given goal: from the goal's side of the table, looking down at it.

    A fixed side was measured to lose the goal behind the arm more often; a higher diagonal view is
    blocked by the arm for goals in the air.
    """
    side = 1.0 if goal[1] >= TABLE_CENTER_Y else -1.0
    elevation = np.deg2rad(GOAL_ELEVATION_DEG)
    # Mostly sideways (y), a little from the front (+x) so the gripper approaching from the robot side
    # does not cover the goal.
    horizontal = np.array([0.35, side, 0.0])
    horizontal /= np.linalg.norm(horizontal)
    offset = GOAL_DISTANCE * (np.cos(elevation) * horizontal + np.array([0.0, 0.0, np.sin(elevation)]))
    return look_at(goal + offset, goal)


def add_cameras(spec: mujoco.MjSpec, rig: Rig) -> None:
    """Add the three cameras and the rig's goal markers to a parsed Fetch model (and hide the debug geoms
    the cameras would see)."""
    hide_mocap_markers(spec)
    pose = look_at(np.array(rig.global_eye), np.array(rig.global_target))
    spec.worldbody.add_camera(
        name=CAMERA_PREFIX + "global", pos=pose.pos, quat=pose.quat, fovy=rig.global_fovy
    )
    goal = spec.site("target0")
    if goal is not None:
        goal.size = [rig.goal_sphere_radius or goal.size[0]] * 3
        if not rig.goal_sphere_radius:  # kept (the stock env moves it), drawn fully transparent
            goal.rgba = [goal.rgba[0], goal.rgba[1], goal.rgba[2], 0.0]
    if rig.goal_disc_radius > 0:
        # Moved under the goal after every reset by `place_goal_disc`; same red as the stock marker. On a
        # body of its own appended last, so the stock sites keep their indices (the stock env offsets the
        # goal marker by site 0's body position).
        body = spec.worldbody.add_body(name=GOAL_DISC)
        body.add_site(
            name=GOAL_DISC,
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[rig.goal_disc_radius, 0.001, 0],
            pos=[1.3, 0.75, GOAL_DISC_Z],
            rgba=[1, 0, 0, 1],
        )

    gripper = spec.body("robot0:gripper_link")
    if gripper is None:
        raise RuntimeError(
            "the Fetch model has no body 'robot0:gripper_link' (unexpected gymnasium-robotics)"
        )
    pose = look_along(WRIST_POS, WRIST_LOOK_DIR, WRIST_UP)
    gripper.add_camera(name=CAMERA_PREFIX + "wrist", pos=pose.pos, quat=pose.quat, fovy=WRIST_FOVY)

    # Placeholder pose; aimed at the goal after every reset by `aim_goal_camera`.
    pose = goal_camera_pose(np.array([1.3, 0.75, 0.45]))
    spec.worldbody.add_camera(name=CAMERA_PREFIX + "goal", pos=pose.pos, quat=pose.quat, fovy=GOAL_FOVY)


def hide_mocap_markers(spec: mujoco.MjSpec) -> None:
    """Make the mocap body's debug geoms invisible.

    The stock model draws the IK target (``robot0:mocap``) as a small box and three 2 m translucent green
    lines through it. They have no collision (contype 0) and would leak the controller's target into
    every view, so they are kept but drawn fully transparent.
    """
    mocap = spec.body("robot0:mocap")
    if mocap is None:
        return
    for geom in mocap.geoms:
        geom.rgba = [geom.rgba[0], geom.rgba[1], geom.rgba[2], 0.0]


def camera_id(model: mujoco.MjModel, camera: str) -> int:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_PREFIX + camera)


def place_goal_disc(model: mujoco.MjModel, goal: np.ndarray) -> None:
    """Put the rig's goal disc (if any) on the table under the goal: its x, y with the table's height."""
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, GOAL_DISC)
    if site >= 0:
        model.site_pos[site] = [goal[0], goal[1], GOAL_DISC_Z]


def aim_goal_camera(model: mujoco.MjModel, goal: np.ndarray) -> None:
    """Re-aim the goal camera (a world camera, so ``cam_pos``/``cam_quat`` are world coordinates)."""
    cam = camera_id(model, "goal")
    pose = goal_camera_pose(np.asarray(goal, dtype=np.float64))
    model.cam_pos[cam] = pose.pos
    model.cam_quat[cam] = pose.quat
