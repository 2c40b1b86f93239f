"""Rotations and the robot frame, stated once.

Camera frame: OpenCV's (x right, y down, z forward). Socket frame: docs/socket-model.md (x right,
y down, z into the face). Robot (xArm 5 TCP) frame, thesis Listing A.5:
x_rob = t_z (towards the socket), y_rob = t_x, z_rob = t_y; roll about the optical axis
(camera z), pitch about camera x, yaw about camera y, from R = Rz(roll) Ry(yaw) Rx(pitch)
(thesis Eq. 3.3).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:
    from .frame import Intrinsics


def euler_zyx_deg(R: np.ndarray) -> tuple[float, float, float]:
    """(rx, ry, rz) in degrees with R = Rz(rz) @ Ry(ry) @ Rx(rx)."""
    R = np.asarray(R, dtype=np.float64)
    sy = math.hypot(R[0, 0], R[1, 0])
    if sy > 1e-6:
        rx = math.atan2(R[2, 1], R[2, 2])
        ry = math.atan2(-R[2, 0], sy)
        rz = math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: ry = ±90°, rz folded into rx
        rx = math.atan2(-R[1, 2], R[1, 1])
        ry = math.atan2(-R[2, 0], sy)
        rz = 0.0
    return math.degrees(rx), math.degrees(ry), math.degrees(rz)


def rotation_from_euler_deg(rx: float, ry: float, rz: float) -> np.ndarray:
    """Inverse of ``euler_zyx_deg``: R = Rz(rz) @ Ry(ry) @ Rx(rx)."""
    a, b, c = (math.radians(v) for v in (rx, ry, rz))
    Rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    Ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    Rz = np.array([[math.cos(c), -math.sin(c), 0], [math.sin(c), math.cos(c), 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


ROBOT_POSITION_FROM_CAMERA = {"x": 2, "y": 0, "z": 1}
"""Robot position axis → the camera axis it is (x_rob = t_z, y_rob = t_x, z_rob = t_y)."""


def robot_position(v_cam: np.ndarray) -> dict[str, float]:
    """A camera-frame 3-vector (a translation, or its σ) on the robot's x, y, z axes."""
    t = np.asarray(v_cam, dtype=np.float64).ravel()
    return {k: float(t[i]) for k, i in ROBOT_POSITION_FROM_CAMERA.items()}


def robot_from_pose(R: np.ndarray, t_mm: np.ndarray) -> dict[str, float]:
    """The socket pose in the xArm TCP frame: x, y, z in mm; roll, pitch, yaw in degrees."""
    rx, ry, rz = euler_zyx_deg(R)
    return {**robot_position(t_mm), "roll": rz, "pitch": rx, "yaw": ry}


def pose_from_robot(robot: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of ``robot_from_pose``: (R, t_mm) in the camera frame."""
    R = rotation_from_euler_deg(robot["pitch"], robot["yaw"], robot["roll"])
    t = np.zeros(3)
    for k, i in ROBOT_POSITION_FROM_CAMERA.items():
        t[i] = robot[k]
    return R, t


def rvec_from_R(R: np.ndarray) -> np.ndarray:
    rvec, _ = cv2.Rodrigues(np.asarray(R, dtype=np.float64))
    return rvec.ravel()


def R_from_rvec(rvec: np.ndarray) -> np.ndarray:
    R, _ = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64).reshape(3, 1))
    return R


def rotation_angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Angle of the rotation taking Rb to Ra (geodesic distance), degrees."""
    c = (float(np.vdot(Ra, Rb)) - 1.0) / 2.0  # trace(Raᵀ Rb): the entries' products summed
    return math.degrees(math.acos(min(max(c, -1.0), 1.0)))


def project(points_mm: np.ndarray, R: np.ndarray, t_mm: np.ndarray, K: np.ndarray,
            dist: np.ndarray | None = None) -> np.ndarray:
    """(N, 3) socket-frame points → (N, 2) pixels, through OpenCV's model."""
    pts, _ = cv2.projectPoints(np.asarray(points_mm, dtype=np.float64).reshape(-1, 1, 3), rvec_from_R(R),
                               np.asarray(t_mm, dtype=np.float64).reshape(3, 1), K,
                               np.zeros(5) if dist is None else dist)
    return pts.reshape(-1, 2)


def to_pixels(points_rows_mm: np.ndarray, rvec: np.ndarray, tvec: np.ndarray,
              intr: Intrinsics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Socket-frame points given as rows (3, N) → their pixels u, v and camera-frame depth z (mm).

    Through OpenCV's distortion model when the intrinsics have one; for rectified images
    (ZED, RealSense, the simulator) the pinhole alone, the same to rounding and far cheaper.
    """
    X = R_from_rvec(rvec) @ points_rows_mm + np.reshape(tvec, (3, 1))
    if intr.distorted:
        uv, _ = cv2.projectPoints(np.ascontiguousarray(points_rows_mm.T).reshape(-1, 1, 3),
                                  np.reshape(rvec, (3, 1)), np.reshape(tvec, (3, 1)), intr.K, intr.dist_array)
        return uv[:, 0, 0], uv[:, 0, 1], X[2]
    return X[0] / X[2] * intr.fx + intr.cx, X[1] / X[2] * intr.fy + intr.cy, X[2]
