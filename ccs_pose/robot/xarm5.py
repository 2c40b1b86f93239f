"""The UFactory xArm 5: its kinematic description, forward kinematics and link geometry.

Written from the manufacturer's published data:

* modified (Craig) Denavit–Hartenberg parameters: UFactory's "Kinematic and Dynamic
  Parameters of xArm 5 Lite" (ufactory_docs, support_articles/developer/
  kinematic-and-dynamic-parameters/xarm-series/xarm-5-lite.md): d1 = 267 mm,
  a2 = √(284.5² + 53.5²) = 289.48866 mm, a3 = √(77.5² + 342.5²) = 351.158796 mm, a4 = 76 mm,
  d5 = 97 mm, α = (0, −π/2, 0, 0, −π/2), and the offsets from the mathematical to the
  mechanical zero T2 = −atan(284.5/53.5), T3 = atan(284.5/53.5) + atan(342.5/77.5),
  T4 = −atan(342.5/77.5);
* joint origins and limits: UFactory's ROS description (xarm_ros2,
  xarm_description/urdf/xarm5/xarm5.urdf.xacro): joint1 at z 267 mm, joint2 rpy −π/2,
  joint3 at (53.5, −284.5, 0), joint4 at (77.5, 342.5, 0), joint5 at (76, 97, 0) rpy −π/2;
  limits J1 ±360°, J2 −118…120°, J3 −225…11°, J4 −97…180°, J5 ±360°.

Joint angles are the robot's own (the SDK's ``get_servo_angle``): all zero is the arm as
UFactory draws it, the TCP at (207, 0, 112) mm with the flange pointing down.
The tests check the DH chain against the URDF chain at random joint angles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .transforms import make, rot_x, rot_z


@dataclass(frozen=True)
class DHJoint:
    """One row of a modified DH table: T = Rx(alpha) Tx(a) Rz(q + offset) Tz(d); mm, radians."""

    alpha: float
    a: float
    d: float
    offset: float
    lower_deg: float
    upper_deg: float

    def transform(self, q: float) -> np.ndarray:
        T = make(rot_x(self.alpha), [self.a, 0.0, 0.0])
        return T @ make(rot_z(q + self.offset), [0.0, 0.0, self.d])


_T2 = math.atan(284.5 / 53.5)
_T4 = math.atan(342.5 / 77.5)

XARM5: tuple[DHJoint, ...] = (
    DHJoint(alpha=0.0, a=0.0, d=267.0, offset=0.0, lower_deg=-360.0, upper_deg=360.0),
    DHJoint(alpha=-math.pi / 2, a=0.0, d=0.0, offset=-_T2, lower_deg=-118.0, upper_deg=120.0),
    DHJoint(alpha=0.0, a=math.hypot(284.5, 53.5), d=0.0, offset=_T2 + _T4, lower_deg=-225.0, upper_deg=11.0),
    DHJoint(alpha=0.0, a=math.hypot(77.5, 342.5), d=0.0, offset=-_T4, lower_deg=-97.0, upper_deg=180.0),
    DHJoint(alpha=-math.pi / 2, a=76.0, d=97.0, offset=0.0, lower_deg=-360.0, upper_deg=360.0),
)
"""The xArm 5's joints, base to flange (see the module's sources)."""

N_JOINTS = len(XARM5)
LOWER_DEG = np.array([j.lower_deg for j in XARM5])
UPPER_DEG = np.array([j.upper_deg for j in XARM5])
LINK_RADIUS_MM = (45.0, 45.0, 40.0, 35.0, 30.0)
"""Radii of the capsules that stand in for the links (close to the castings' widths)."""


def check_joints(joints_deg: np.ndarray) -> np.ndarray:
    q = np.asarray(joints_deg, dtype=np.float64).ravel()
    if q.shape != (N_JOINTS,) or not np.all(np.isfinite(q)):
        raise ValueError(f"the xArm 5 has {N_JOINTS} joints; got {np.asarray(joints_deg).ravel().tolist()}")
    return q


def within_limits(joints_deg: np.ndarray, margin_deg: float = 0.0) -> bool:
    q = check_joints(joints_deg)
    return bool(np.all(q >= LOWER_DEG + margin_deg) and np.all(q <= UPPER_DEG - margin_deg))


def frames(joints_deg: np.ndarray) -> list[np.ndarray]:
    """Base → joint-i frame for i = 1…5 (4×4, mm); the last is the TCP (flange) frame."""
    return _chain(XARM5, joints_deg)


def _chain(joints: tuple[Any, ...], joints_deg: np.ndarray) -> list[np.ndarray]:
    """Base → frame i of a chain of joints (each with ``transform(q_rad)``), one per joint angle."""
    q = np.radians(check_joints(joints_deg))
    T = np.eye(4)
    out = []
    for joint, qi in zip(joints, q):
        T = T @ joint.transform(float(qi))
        out.append(T)
    return out


def fk(joints_deg: np.ndarray) -> np.ndarray:
    """TCP → base (4×4, mm): X_base = R X_tcp + t, as the robot reports its pose."""
    return frames(joints_deg)[-1]


@dataclass(frozen=True)
class URDFJoint:
    """A joint as the ROS description states it: origin xyz (mm), roll about x, then z-axis rotation."""

    xyz: tuple[float, float, float]
    roll: float

    def transform(self, q: float) -> np.ndarray:
        return make(rot_x(self.roll), self.xyz) @ make(rot_z(q), [0.0, 0.0, 0.0])


XARM5_URDF: tuple[URDFJoint, ...] = (
    URDFJoint((0.0, 0.0, 267.0), 0.0),
    URDFJoint((0.0, 0.0, 0.0), -math.pi / 2),
    URDFJoint((53.5, -284.5, 0.0), 0.0),
    URDFJoint((77.5, 342.5, 0.0), 0.0),
    URDFJoint((76.0, 97.0, 0.0), -math.pi / 2),
)
"""The same arm as the ROS description's joint chain: a second, independent statement of the
geometry (the tests hold the DH chain to it), and the frames the links are drawn from."""


def urdf_frames(joints_deg: np.ndarray) -> list[np.ndarray]:
    """Base → link-i frame of the ROS description, i = 1…5 (4×4, mm)."""
    return _chain(XARM5_URDF, joints_deg)


def link_points(joints_deg: np.ndarray) -> np.ndarray:
    """(8, 3) points along the arm's centre line, mm: base, shoulder, the upper arm's corner,
    elbow, the forearm's corner, wrist, flange axis, flange.

    The DH frames cut the castings' corners (the 53.5 mm and 77.5 mm offsets), so the links
    are drawn from the ROS description's frames, which keep them.
    """
    f = urdf_frames(joints_deg)

    def at(k: int, xyz: tuple[float, float, float]) -> np.ndarray:
        return f[k][:3, :3] @ np.asarray(xyz) + f[k][:3, 3]

    return np.array([np.zeros(3), f[0][:3, 3], at(1, (0.0, -284.5, 0.0)), f[2][:3, 3],
                     at(2, (0.0, 342.5, 0.0)), f[3][:3, 3], at(3, (76.0, 0.0, 0.0)), f[4][:3, 3]])
