"""4×4 rigid transforms and the rotation-vector maps the robot code needs."""

from __future__ import annotations

import math

import numpy as np


def make(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The 4×4 of X_b = R X_a + t."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(R, dtype=np.float64)
    T[:3, 3] = np.asarray(t, dtype=np.float64).ravel()
    return T


def inv(T: np.ndarray) -> np.ndarray:
    R, t = T[:3, :3], T[:3, 3]
    return make(R.T, -R.T @ t)


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def log_rotation(R: np.ndarray) -> np.ndarray:
    """The rotation vector (axis × angle, radians) of R; stable near 0 and π."""
    R = np.asarray(R, dtype=np.float64)
    c = min(max((np.trace(R) - 1.0) / 2.0, -1.0), 1.0)
    angle = math.acos(c)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-7:
        return 0.5 * w
    if math.pi - angle < 1e-4:  # near π the antisymmetric part vanishes: take the axis from R + I
        M = (R + np.eye(3)) / 2.0
        axis = M[:, int(np.argmax(np.diag(M)))]
        axis = axis / np.linalg.norm(axis)
        if np.dot(axis, w) < 0:
            axis = -axis
        return axis * angle
    return w * (angle / (2.0 * math.sin(angle)))


def exp_rotation(w: np.ndarray) -> np.ndarray:
    """Rodrigues: the rotation of the rotation vector ``w`` (radians)."""
    w = np.asarray(w, dtype=np.float64)
    a = float(np.linalg.norm(w))
    if a < 1e-12:
        return np.eye(3)
    k = w / a
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * K @ K


def angle_deg(R: np.ndarray) -> float:
    """The angle of rotation R, degrees."""
    return math.degrees(float(np.linalg.norm(log_rotation(R))))


def orthonormal(R: np.ndarray) -> np.ndarray:
    """The nearest rotation to R (SVD), for matrices read from files or averaged."""
    U, _, Vt = np.linalg.svd(np.asarray(R, dtype=np.float64))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt
