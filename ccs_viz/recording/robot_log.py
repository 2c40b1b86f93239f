"""The robot in Rerun: one ``robot/`` tree in the arm's base frame (metres, z up).

Everything drawn comes from a ``ccs_pose.robot.plan.RobotView`` (computed from the robot's
report, the hand-eye transform and the trace's pose); nothing here computes a pose.

  robot/base                  the base casing and its axes (static)
  robot/arm/links             capsules along the links, from the joints
  robot/arm/joints            the five joints' origins, labelled J1…J5
  robot/tcp                   the TCP pose the robot reports, with its axes
  robot/tcp/camera            the camera on the flange (hand-eye transform) and its frustum
  robot/socket                the socket in the base frame (this frame's pose), its rims
  robot/socket_sigma          its position uncertainty, a 3σ ellipsoid
  robot/socket_truth          the simulated cell's true socket (sim only)
  robot/pre_insertion         the pose in front of the socket on its axis, coloured by reachability
  robot/pre_insertion/arm     the arm as it would stand there (IK)
  robot/approach              the TCP's path so far and the straight line on to the pre-insertion pose
  robot/series/...            the socket's base-frame position (must stand still), the joints,
                              the unreachable roll
  robot/status                the numbers, as text
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from ccs_pose.model import CIRCLE_IDS, circle_points_mm
from ccs_pose.robot import xarm5
from ccs_pose.robot.plan import RobotView

from .log import pose_transform

ROOT = "robot"
BASE = "robot/base"
LINKS = "robot/arm/links"
JOINTS = "robot/arm/joints"
TCP = "robot/tcp"
CAMERA = "robot/tcp/camera"
SOCKET = "robot/socket"
SOCKET_MODEL = "robot/socket/model"
SOCKET_SIGMA = "robot/socket_sigma"
SOCKET_TRUTH = "robot/socket_truth"
TARGET = "robot/pre_insertion"
TARGET_AXIS = "robot/pre_insertion_axis"
TARGET_ARM = "robot/pre_insertion_arm"
APPROACH = "robot/approach"
SERIES = "robot/series"
SOCKET_SERIES = {k: f"robot/series/socket_base_mm/{k}" for k in "xyz"}
JOINT_SERIES = [f"robot/series/joints_deg/j{i + 1}" for i in range(xarm5.N_JOINTS)]
UNREACHABLE_SERIES = "robot/series/unreachable_roll_deg"
STATUS = "robot/status"

MM = 1e-3
ARM_COLOR = (235, 235, 235)
GHOST_COLOR = (120, 200, 255, 120)
REACHABLE = (60, 220, 90)
ROLL_ONLY = (255, 190, 40)
UNREACHABLE = (255, 60, 60)
AXIS_MM = 350.0
"""How far out of the face the socket's axis is drawn."""
REACH_TOLERANCE_DEG = 0.5
"""A pre-insertion pose whose unreachable roll is below this counts as reachable as it is."""


def log_robot_session(rec: Any, socket_truth: np.ndarray | None = None) -> None:
    """The static part: the base frame's axes and casing, the series' names, the true socket (sim)."""
    import rerun as rr

    rec.log(ROOT, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(BASE, rr.Boxes3D(centers=[[0, 0, 0.06]], half_sizes=[[0.065, 0.065, 0.06]], colors=[ARM_COLOR]),
            rr.TransformAxes3D(axis_length=0.15), static=True)
    for k, path in SOCKET_SERIES.items():
        rec.log(path, rr.SeriesLines(names=f"socket {k} in base (mm)"), static=True)
    for i, path in enumerate(JOINT_SERIES):
        rec.log(path, rr.SeriesLines(names=f"J{i + 1} (°)"), static=True)
    rec.log(UNREACHABLE_SERIES, rr.SeriesLines(names="unreachable roll (°)"), static=True)
    if socket_truth is not None:
        rec.log(SOCKET_TRUTH, _transform(socket_truth), rr.TransformAxes3D(axis_length=0.04), static=True)
        rec.log(f"{SOCKET_TRUTH}/model", _rims((200, 200, 200, 150)), static=True)


def log_robot(rec: Any, view: RobotView, intrinsics: Any, image_size: tuple[int, int],
              path_mm: np.ndarray | None = None) -> None:
    """One frame's robot view, at the time the frame's logging set (``ccs_viz.recording.log.set_time``)."""
    import rerun as rr

    if view.joints_deg is not None:
        _log_arm(rec, LINKS, JOINTS, view.joints_deg, ARM_COLOR)
        for path, q in zip(JOINT_SERIES, view.joints_deg):
            rec.log(path, rr.Scalars(float(q)))
    rec.log(TCP, _transform(view.tcp), rr.TransformAxes3D(axis_length=0.06))
    w, h = image_size
    rec.log(CAMERA, _transform(view.hand_eye),
            rr.Pinhole(image_from_camera=intrinsics.K, resolution=[w, h], image_plane_distance=0.06,
                       camera_xyz=rr.ViewCoordinates.RDF))
    status: dict[str, Any] = {"hand_eye": view.hand_eye_source,
                              "tcp_mm": view.tcp[:3, 3].round(2).tolist(),
                              "joints_deg": None if view.joints_deg is None else view.joints_deg.round(2).tolist()}
    if view.socket is None:
        for path in (SOCKET, SOCKET_SIGMA, TARGET, TARGET_AXIS, TARGET_ARM):
            rec.log(path, rr.Clear(recursive=True))
        status["socket"] = "no trusted pose in this frame"
    else:
        _log_socket(rec, view)
        _log_target(rec, view)
        status.update(base={"R": view.socket[:3, :3].round(6).tolist(), "t_mm": view.socket[:3, 3].round(3).tolist()},
                      sigma_mm=None if view.socket_sigma_mm is None else view.socket_sigma_mm.round(3).tolist(),
                      pre_insertion_mm=view.target[:3, 3].round(2).tolist(),
                      reachable=_reach_text(view))
    if path_mm is not None and len(path_mm):
        strips = [np.asarray(path_mm) * MM]
        if view.target is not None:
            strips.append(np.array([view.tcp[:3, 3], view.target[:3, 3]]) * MM)
        rec.log(APPROACH, rr.LineStrips3D(strips, colors=[(255, 255, 255), GHOST_COLOR][:len(strips)],
                                          radii=0.002))
    rec.log(STATUS, rr.TextDocument(json.dumps(status, indent=1), media_type="text/plain"))


def _log_socket(rec: Any, view: RobotView) -> None:
    import rerun as rr

    S = view.socket
    rec.log(SOCKET, _transform(S), rr.TransformAxes3D(axis_length=0.04))
    rec.log(SOCKET_MODEL, _rims((255, 160, 0)))
    for k, path in zip("xyz", SOCKET_SERIES.values()):
        rec.log(path, rr.Scalars(float(S["xyz".index(k), 3])))
    if view.socket_sigma_mm is not None:
        rec.log(SOCKET_SIGMA, rr.Ellipsoids3D(centers=[S[:3, 3] * MM],
                                              half_sizes=[np.maximum(3.0 * view.socket_sigma_mm, 0.3) * MM],
                                              colors=[(255, 160, 0, 80)], fill_mode="Solid"))


def _log_target(rec: Any, view: RobotView) -> None:
    import rerun as rr

    color = _reach_color(view)
    rec.log(TARGET, _transform(view.target), rr.TransformAxes3D(axis_length=0.05))
    p, z = view.socket[:3, 3], view.socket[:3, 2]
    axis = np.array([p, p - AXIS_MM * z])  # out of the face, through the pre-insertion pose
    rec.log(TARGET_AXIS, rr.LineStrips3D([axis * MM], colors=[color], radii=0.0015,
                                         labels=[_reach_text(view)], show_labels=True))
    if view.unreachable_deg is not None:
        rec.log(UNREACHABLE_SERIES, rr.Scalars(view.unreachable_deg))
    if view.target_joints_deg is not None:
        _log_arm(rec, TARGET_ARM, None, view.target_joints_deg, GHOST_COLOR)


def _reach_color(view: RobotView) -> tuple[int, ...]:
    if not view.target_reached:
        return UNREACHABLE
    return REACHABLE if (view.unreachable_deg or 0.0) < REACH_TOLERANCE_DEG else ROLL_ONLY


def _reach_text(view: RobotView) -> str:
    if not view.target_reached:
        return "pre-insertion pose out of reach"
    roll = view.unreachable_deg or 0.0
    if roll < REACH_TOLERANCE_DEG:
        return f"reachable (roll off by {roll:.2f}°)"
    return f"reachable but for a roll of {roll:.1f}° (a 5-DoF arm cannot take it)"


def _log_arm(rec: Any, links_path: str, joints_path: str | None, joints_deg: np.ndarray, color: tuple) -> None:
    import rerun as rr

    pts = xarm5.link_points(joints_deg) * MM
    starts, ends = pts[:-1], pts[1:]
    d = ends - starts
    lengths = np.linalg.norm(d, axis=1)
    keep = lengths > 1e-6
    radii = np.array([0.055, 0.05, 0.045, 0.045, 0.04, 0.035, 0.03])[: len(d)] * (1.0 if len(color) == 3 else 0.9)
    rec.log(links_path, rr.Capsules3D(lengths=lengths[keep], radii=radii[keep], translations=starts[keep],
                                      rotation_axis_angles=[_z_to(v) for v in d[keep]], colors=[color]))
    if joints_path is not None:
        origins = np.array([T[:3, 3] for T in xarm5.urdf_frames(joints_deg)]) * MM
        rec.log(joints_path, rr.Points3D(origins, radii=0.012, colors=[(255, 120, 0)],
                                         labels=[f"J{i + 1}" for i in range(len(origins))]))


def _z_to(v: np.ndarray) -> Any:
    """The axis–angle that turns +z onto ``v`` (a capsule's axis)."""
    import rerun as rr

    v = v / np.linalg.norm(v)
    axis = np.cross([0.0, 0.0, 1.0], v)
    s = float(np.linalg.norm(axis))
    angle = math.atan2(s, float(v[2]))
    if s < 1e-9:
        axis = np.array([1.0, 0.0, 0.0])
    return rr.RotationAxisAngle(axis=axis / max(np.linalg.norm(axis), 1e-12), radians=angle)


def _transform(T: np.ndarray) -> Any:
    """A 4 × 4 homogeneous transform (mm) as ``Transform3D`` (metres)."""
    return pose_transform(T[:3, 3], T[:3, :3])


def _rims(color: tuple) -> Any:
    import rerun as rr

    strips = []
    for cid in CIRCLE_IDS:
        p = circle_points_mm(cid, 32) * MM
        strips.append(np.vstack([p, p[:1]]))
    return rr.LineStrips3D(strips, colors=[color], radii=0.0005)
