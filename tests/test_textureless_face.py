"""A dark face's depth: what is left of it lies beside the lit pins and bores and takes their
depth, each DC boss's patch together, so the face plane's σ must hold those shared biases."""

import math

import cv2
import numpy as np

from ccs_pose.frame import Intrinsics
from ccs_pose.geometry import rotation_from_euler_deg, to_pixels
from ccs_pose.model import CIRCLES
from ccs_pose.params import Params
from ccs_pose.plane import TEXTURELESS_BIAS_MM, fit_face_plane

INTR = Intrinsics(fx=700.0, fy=700.0, cx=640.0, cy=360.0)
R_TRUE = rotation_from_euler_deg(5.0, -7.0, 2.0)
T_TRUE = np.array([12.0, -8.0, 360.0])
RVEC = cv2.Rodrigues(R_TRUE)[0].ravel()
KW = {"cell_px": 24, "window_px": 8.0}


def _face_depth(rng: np.random.Generator) -> np.ndarray:
    """The face plane's depth at every pixel with a stereo camera's few-tenths-of-a-mm noise."""
    v, u = np.mgrid[0:720, 0:1280].astype(np.float64)
    n, d = R_TRUE[:, 2], float(R_TRUE[:, 2] @ T_TRUE)
    z = d / (n[0] * (u - INTR.cx) / INTR.fx + n[1] * (v - INTR.cy) / INTR.fy + n[2])
    return (z + rng.normal(0.0, 0.3, z.shape)).astype(np.float32)


def _dark(depth: np.ndarray, deeper_mm: dict[int, float]) -> np.ndarray:
    """The depth a dark face leaves: only patches beside each DC bore (circle 1, 2) and on the
    ring's top above the shroud (10), each its own bias deeper (the lit pin in its window)."""
    out = np.full_like(depth, np.nan)
    spots = {1: (*CIRCLES[1].center_mm, 11.2), 2: (*CIRCLES[2].center_mm, 11.2), 10: (*CIRCLES[10].center_mm, 17.6)}
    for cid, (x, y, r) in spots.items():
        a = np.linspace(0.0, 2.0 * math.pi, 12, endpoint=False)
        u, v, _ = to_pixels(np.array([x + r * np.cos(a), y + r * np.sin(a), 0.0 * a]), RVEC, T_TRUE, INTR)
        for uu, vv in zip(np.rint(u).astype(int), np.rint(v).astype(int)):
            out[vv - 3:vv + 4, uu - 3:uu + 4] = depth[vv - 3:vv + 4, uu - 3:uu + 4] + deeper_mm.get(cid, 0.0)
    return out


def _tilt_deg(normal: np.ndarray) -> float:
    return math.degrees(math.acos(min(1.0, abs(float(normal @ R_TRUE[:, 2])))))


def test_a_dark_faces_shared_biases_widen_its_sigma_to_cover_them():
    """The DC bosses' depth read 2–3 mm deeper (the pins' tips 5 mm below in their windows), the
    ring's not: the plane tilts by degrees. From its residuals alone it claims a fraction of that
    (the patches fit their own tilt), with the groups' shared biases its σ covers the error."""
    rng = np.random.default_rng(3)
    depth = _dark(_face_depth(rng), {1: 3.0, 2: 2.0})
    old = fit_face_plane(depth, INTR, RVEC, T_TRUE, **KW)
    new = fit_face_plane(depth, INTR, RVEC, T_TRUE, textureless_bias_mm=TEXTURELESS_BIAS_MM, **KW)
    assert old is not None and new is not None
    err = _tilt_deg(new.normal)
    assert err > 2.0  # the biases tilt it (the same normal either way: only its σ changes)
    assert err > 3.0 * math.degrees(old.sigma_rad)
    assert err < 2.0 * math.degrees(new.sigma_rad)


def test_a_face_with_depth_of_its_own_keeps_its_sigma():
    """Lit: nearly every face sample has depth, which is the face's own: no shared bias is added."""
    depth = _face_depth(np.random.default_rng(4))
    old = fit_face_plane(depth, INTR, RVEC, T_TRUE, **KW)
    new = fit_face_plane(depth, INTR, RVEC, T_TRUE, textureless_bias_mm=TEXTURELESS_BIAS_MM, **KW)
    assert old.sigma_rad == new.sigma_rad and np.array_equal(old.normal_cov, new.normal_cov)


def test_the_default_is_the_socket_models_and_old_recordings_keep_none():
    assert Params().face_textureless_bias_mm == round(TEXTURELESS_BIAS_MM, 3)
    assert Params.from_recorded("{}").face_textureless_bias_mm == 0.0
