"""What the robot should do next, from the socket's pose in its base frame: the pre-insertion
pose in front of the socket on its axis, whether the xArm 5 can take it, and how far off the
rotation it cannot take is (the plug's roll, Hypothesis 2 of the thesis)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import ik, xarm5
from .base import position_sigma_mm, socket_to_base
from .cell import NOMINAL_MOUNT
from .transforms import make

PRE_INSERTION_MM = 100.0
"""How far in front of the socket's face, along its axis, the flange waits before inserting."""
TOOL_IN_SOCKET = NOMINAL_MOUNT.T
"""The flange's axes at insertion, in socket axes: the tool (TCP x) along the socket's axis
(z, into the face), the flange axis (TCP z) along the socket's "down" (y); the plug keyed as
the socket is. The same mounting as the camera's nominal one."""


def pre_insertion(socket_in_base: np.ndarray, standoff_mm: float = PRE_INSERTION_MM) -> np.ndarray:
    """TCP → base of the pre-insertion pose: ``standoff_mm`` in front of the face, on its axis."""
    R_s, p_s = socket_in_base[:3, :3], socket_in_base[:3, 3]
    return make(R_s @ TOOL_IN_SOCKET, p_s - standoff_mm * R_s[:, 2])


@dataclass(frozen=True)
class RobotView:
    """Everything the 3-D robot view of one frame shows (``ccs_viz.recording.robot_log`` only draws it)."""

    joints_deg: np.ndarray | None
    tcp: np.ndarray
    """TCP → base, 4×4 mm (as the robot reports it)."""
    hand_eye: np.ndarray
    hand_eye_source: str
    """"calibrated", "simulated truth" or "nominal" (the thesis's mount, no offset)."""
    socket: np.ndarray | None = None
    """Socket → base under this frame's pose and ``hand_eye``, 4×4 mm; None without a trusted pose."""
    socket_sigma_mm: np.ndarray | None = None
    target: np.ndarray | None = None
    """The pre-insertion pose (TCP → base)."""
    target_joints_deg: np.ndarray | None = None
    target_reached: bool = False
    unreachable_deg: float | None = None
    """The rotation of the pre-insertion pose no joint angles take (the plug's roll), degrees."""


def robot_view(tcp: np.ndarray, joints_deg: np.ndarray | None, hand_eye: np.ndarray, hand_eye_source: str,
               pose: object | None = None, hand_eye_sigma_mm: float | None = None,
               seed_deg: np.ndarray | None = None) -> RobotView:
    """The robot view of one frame; ``pose`` is the trace's (``ccs_pose.trace.Pose``) or None."""
    if pose is None:
        return RobotView(joints_deg, tcp, hand_eye, hand_eye_source)
    S = socket_to_base(tcp, hand_eye, np.asarray(pose.R), np.asarray(pose.t_mm))  # type: ignore[attr-defined]
    sigma = position_sigma_mm(tcp, hand_eye, getattr(pose, "covariance", None), hand_eye_sigma_mm)
    target = pre_insertion(S)
    res = ik.solve_best(target, seed_deg if seed_deg is not None else joints_deg)
    return RobotView(joints_deg, tcp, hand_eye, hand_eye_source, S, sigma, target, res.joints_deg,
                     res.reached, ik.unreachable_deg(target))


__all__ = ["PRE_INSERTION_MM", "RobotView", "pre_insertion", "robot_view", "xarm5"]
