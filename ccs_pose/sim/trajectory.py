"""Camera poses to render: random, the thesis's protocol, and a robot's approach.

A pose is ``(R, t_mm)``, socket → camera (X_cam = R X_socket + t), as everywhere in
ccs_pose. Every generator keeps the whole inlet (all ten rims, with a margin) inside
the image, because the detector's rectangles are assumed to have found it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..frame import Intrinsics
from ..geometry import rotation_from_euler_deg
from .detector import rim_points

if TYPE_CHECKING:
    from ccs_pose.robot.cell import Cell

SocketToCamera = tuple[np.ndarray, np.ndarray]
"""(R, t_mm): a socket point X (mm) is at ``R @ X + t_mm`` in the camera frame; one viewpoint of a
trajectory (``ccs_pose.trace.Pose`` is an estimate, with its reprojection error and covariance)."""

AIM_MM = np.array([0.0, 17.0, 0.0])
"""The point a camera aims at: the middle of the inlet, between shroud and DC bores."""
MARGIN_PX = 12
ROBOT_START_DEG = 25.0
"""How far an approach the arm flies may start tilted (each axis, degrees; it ends aligned): an arm
that parks wherever its last job left it, and the rotations a hand-eye calibration needs (with
the ±12° of a camera-only approach the calibration's translation stays 5 mm off)."""


def _rng(rng: np.random.Generator | int | None) -> np.random.Generator:
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)


def pose_aiming(R: np.ndarray, distance_mm: float, uv: tuple[float, float], intr: Intrinsics) -> SocketToCamera:
    """The pose with rotation R that puts the aim point at pixel ``uv``, ``distance_mm`` along the axis."""
    ray = np.linalg.solve(intr.K, np.array([uv[0], uv[1], 1.0]))
    t = distance_mm * ray - R @ AIM_MM
    return R, t


def in_image(R: np.ndarray, t: np.ndarray, intr: Intrinsics, width: int, height: int,
             margin: float = MARGIN_PX) -> bool:
    """All ten rims project inside the image with ``margin`` pixels to spare."""
    pts = rim_points(tuple(range(1, 11)), 24) @ np.asarray(R).T + np.asarray(t)
    if np.any(pts[:, 2] < 50.0):
        return False
    u = intr.fx * pts[:, 0] / pts[:, 2] + intr.cx
    v = intr.fy * pts[:, 1] / pts[:, 2] + intr.cy
    return bool(u.min() >= margin and v.min() >= margin and u.max() <= width - 1 - margin
                and v.max() <= height - 1 - margin)


def random_poses(n: int, rng: np.random.Generator | int | None = None, distance_mm: Sequence[float] = (200.0, 450.0),
                 max_angle_deg: float = 15.0, intrinsics: Intrinsics | None = None, width: int = 1280,
                 height: int = 720) -> list[SocketToCamera]:
    """``n`` poses: distance uniform in the range, roll, pitch and yaw each uniform in ±max.

    The aim point lands uniformly in the central 40 % of the image (the robot has been
    brought roughly in front of the socket); poses whose rims leave the image are redrawn.
    """
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    lo, hi = (float(v) for v in distance_mm)
    if not 0 < lo <= hi:
        raise ValueError(f"distance range must satisfy 0 < min <= max, got {lo}:{hi}")
    if max_angle_deg < 0:
        raise ValueError(f"max_angle_deg must be >= 0, got {max_angle_deg}")
    rng = _rng(rng)
    intr = intrinsics or Intrinsics.zed_mini_hd720()
    out: list[SocketToCamera] = []
    while len(out) < n:
        for _ in range(200):
            a = rng.uniform(-max_angle_deg, max_angle_deg, size=3)
            R = rotation_from_euler_deg(a[0], a[1], a[2])
            z = rng.uniform(lo, hi)
            uv = (intr.cx + rng.uniform(-0.2, 0.2) * width, intr.cy + rng.uniform(-0.2, 0.2) * height)
            R, t = pose_aiming(R, z, uv, intr)
            if in_image(R, t, intr, width, height):
                out.append((R, t))
                break
        else:
            raise ValueError(f"cannot keep the socket inside a {width}×{height} image at {lo:.0f}–{hi:.0f} mm; "
                             "increase the distance")
    return out


def still_holds(n: int, rng: np.random.Generator | int | None = None, hold: int = 30, **kw) -> list[SocketToCamera]:
    """``n`` poses in holds of ``hold`` frames, each hold one ``random_poses`` pose repeated: a
    socket that stands still in front of the camera (each frame still renders its own noise),
    for the temporal averaging of the crop (``ccs_pose.stack``). kw: ``random_poses``'s."""
    if hold < 1:
        raise ValueError(f"hold must be >= 1, got {hold}")
    holds = random_poses(-(-n // hold), rng, **kw)
    return [holds[i // hold] for i in range(n)]


def thesis_protocol(distance_mm: float = 350.0, max_angle_deg: float = 15.0,
                    step_deg: float = 5.0) -> list[SocketToCamera]:
    """The thesis's evaluation poses (§5.2): 18 camera positions, then angle sweeps.

    * positions: three distances (distance − 50, distance, distance + 50 mm) × three
      sideways offsets (−40, 0, 40 mm) × two heights (−25, 25 mm), looking straight;
    * sweeps: from the aligned pose at ``distance_mm`` the camera (the robot's TCP)
      turns about its own centre by ±step, ±2·step, … ±max about each axis in turn —
      roll (optical axis), pitch (camera x), yaw (camera y) — so the expected
      solution is the opposite angle, as in the thesis.
    Labels in the same order: ``protocol_labels``.
    """
    out: list[SocketToCamera] = []
    for z in (distance_mm - 50.0, distance_mm, distance_mm + 50.0):
        for x in (-40.0, 0.0, 40.0):
            for y in (-25.0, 25.0):
                out.append((np.eye(3), np.array([x, y, z]) - AIM_MM))
    t0 = np.array([0.0, 0.0, distance_mm]) - AIM_MM
    for axis in range(3):
        for a in _sweep(max_angle_deg, step_deg):
            e = [0.0, 0.0, 0.0]
            e[(2, 0, 1)[axis]] = a  # roll → rz, pitch → rx, yaw → ry
            cam_turn = rotation_from_euler_deg(*e)
            out.append((cam_turn.T, cam_turn.T @ t0))
    return out


def protocol_labels(max_angle_deg: float = 15.0, step_deg: float = 5.0) -> list[str]:
    """Names of ``thesis_protocol``'s poses: ``pos00``…``pos17``, ``roll-15``…, ``pitch…``, ``yaw…``."""
    labels = [f"pos{i:02d}" for i in range(18)]
    for name in ("roll", "pitch", "yaw"):
        labels += [f"{name}{a:+g}" for a in _sweep(max_angle_deg, step_deg)]
    return labels


def _sweep(max_angle_deg: float, step_deg: float) -> list[float]:
    if step_deg <= 0:
        raise ValueError(f"step_deg must be > 0, got {step_deg}")
    k = int(math.floor(max_angle_deg / step_deg + 1e-9))
    return [-step_deg * i for i in range(k, 0, -1)] + [step_deg * i for i in range(1, k + 1)]


def approach(n: int = 150, rng: np.random.Generator | int | None = None, start_distance_mm: float = 450.0,
             end_distance_mm: float = 200.0, start_offset_mm: tuple[float, float] = (60.0, 40.0),
             max_angle_deg: float = 12.0, intrinsics: Intrinsics | None = None, width: int = 1280,
             height: int = 720, cell: Cell | None = None) -> list[SocketToCamera]:
    """A smooth robot approach: from a random offset, tilted start to aligned and close.

    Position and angles ease in and out (smoothstep) from the start to the aligned pose
    ``end_distance_mm`` in front of the socket; a slight tremor (±0.3 mm, ±0.1°, a few Hz
    at 30 frames/s) keeps consecutive frames from being perfectly smooth, as on an arm.
    With a ``cell`` the xArm 5 flies it (``robot_approach``): it may start tilted by up to
    ``ROBOT_START_DEG``, and the camera poses are the ones its joints reach, not the ones asked for.
    """
    return _approach(n, rng, start_distance_mm, end_distance_mm, start_offset_mm, max_angle_deg, intrinsics,
                     width, height, cell)[0]


@dataclass(frozen=True)
class RobotApproach:
    """An approach flown by the modelled xArm 5 with the camera on its flange."""

    poses: list[SocketToCamera]
    """Socket → camera at the pose the joints reach (what is rendered)."""
    joints_deg: np.ndarray
    """(n, 5) joint angles."""
    tcp: np.ndarray
    """(n, 4, 4) TCP → base (X_base = R X_tcp + t), mm: what the robot reports."""
    residual_deg: np.ndarray
    """(n,) the rotation of the asked camera pose the arm could not take."""
    cell: Cell


def robot_approach(n: int = 150, rng: np.random.Generator | int | None = None, cell: Cell | None = None,
                   **kw: object) -> RobotApproach:
    """``approach`` flown by the xArm 5 in ``cell`` (default: seed 0's): each asked camera pose
    becomes a TCP target through the hand-eye transform; the IK's joints (warm-started from
    the previous frame) give the TCP by forward kinematics, and the camera is put there.
    The same ``rng`` state gives the same poses as ``approach(..., cell=cell)``."""
    from ccs_pose.robot.cell import Cell

    return _approach(n, rng, cell=cell or Cell.for_seed(0), **kw)[1]  # type: ignore[arg-type,return-value]


def _approach(n: int, rng: np.random.Generator | int | None, start_distance_mm: float = 450.0,
              end_distance_mm: float = 200.0, start_offset_mm: tuple[float, float] = (60.0, 40.0),
              max_angle_deg: float = 12.0, intrinsics: Intrinsics | None = None, width: int = 1280,
              height: int = 720, cell: Cell | None = None) -> tuple[list[SocketToCamera], RobotApproach | None]:
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    rng = _rng(rng)
    intr = intrinsics or Intrinsics.zed_mini_hd720()
    if cell is not None:
        max_angle_deg = max(max_angle_deg, ROBOT_START_DEG)
    for attempt in range(50):
        shrink = 0.9 ** attempt
        a0 = rng.uniform(-max_angle_deg, max_angle_deg, size=3) * shrink
        off = np.array([rng.uniform(-1, 1) * start_offset_mm[0], rng.uniform(-1, 1) * start_offset_mm[1]]) * shrink
        freq = rng.uniform(0.05, 0.25, size=6)
        phase = rng.uniform(0, 2 * np.pi, size=6)
        poses = []
        for k in range(n):
            s = k / (n - 1) if n > 1 else 1.0
            e = 3 * s * s - 2 * s ** 3
            tremor = np.sin(2 * np.pi * freq * k + phase)
            ang = (1 - e) * a0 + 0.1 * tremor[:3]
            R = rotation_from_euler_deg(ang[0], ang[1], ang[2])
            z = (1 - e) * start_distance_mm + e * end_distance_mm
            xy = (1 - e) * off + 0.3 * tremor[3:5]
            aim_cam = np.array([xy[0], xy[1], z])
            poses.append((R, aim_cam - R @ AIM_MM))
        robot = None if cell is None else _fly(poses, cell)
        if robot is not None and robot is not _UNREACHABLE:
            poses = robot.poses
        if robot is not _UNREACHABLE and all(in_image(R, t, intr, width, height)
                                             for R, t in poses[:: max(1, n // 15)] + poses[-1:]):
            return poses, robot
    raise ValueError(f"cannot keep the socket inside a {width}×{height} image for this approach; "
                     "increase end_distance_mm")


_UNREACHABLE = object()
"""``_fly``'s answer for a path the arm cannot follow (a position out of reach or past a limit)."""


def _fly(asked: list[SocketToCamera], cell: Cell) -> RobotApproach | object:
    from ccs_pose.robot import ik
    from ccs_pose.robot.transforms import inv, make

    cam_in_tcp = cell.hand_eye
    tcp_in_cam = inv(cam_in_tcp)
    joints, tcps, poses, residual = [], [], [], []
    q = None
    for R, t in asked:
        cam_in_base = cell.socket_in_base @ inv(make(R, t))
        target = cam_in_base @ tcp_in_cam
        res = ik.solve_best(target) if q is None else ik.solve(target, q)
        if not res.reached:
            return _UNREACHABLE
        q = res.joints_deg
        cam = inv(res.tcp @ cam_in_tcp) @ cell.socket_in_base  # socket → camera where the arm is
        joints.append(q)
        tcps.append(res.tcp)
        poses.append((cam[:3, :3], cam[:3, 3]))
        residual.append(res.rotation_residual_deg)
    return RobotApproach(poses=poses, joints_deg=np.array(joints), tcp=np.array(tcps),
                         residual_deg=np.array(residual), cell=cell)
