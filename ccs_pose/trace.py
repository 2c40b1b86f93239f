"""Everything one pipeline run produced, stage by stage.

The viewer, the result files and the metrics are all read off a ``Trace``; nothing
downstream recomputes a stage. Coordinates are full-image pixels (u right, v down)
unless a name says ``_crop``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .frame import Rect
from .params import Params

STAGE_IMAGES = ("gray", "median", "equalized", "gamma", "threshold", "canny")
"""Names of the crop-sized uint8 images of the preprocessing, in pipeline order."""

# Failure codes (stable, for summaries); the one-line ``reason`` says the specifics.
BAD_RECTANGLES = "bad_rectangles"
NO_DEPTH = "no_depth"
NO_ELLIPSES = "no_ellipses"
TOO_FEW_CENTRES = "too_few_centres"
PNP_FAILED = "pnp_failed"
UNTRUSTED = "untrusted"
READ_ERROR = "read_error"


@dataclass(frozen=True)
class EllipseFit:
    """One contour's direct least-squares fit, accepted or not.

    axes are semi-axes (major >= minor) in pixels; angle_deg is the major axis's angle
    from the image u axis, as ``cv2.ellipse`` draws it. ``reason`` is None when accepted.
    """

    contour: int
    n_points: int
    center: tuple[float, float] | None
    axes: tuple[float, float] | None
    angle_deg: float | None
    residual: float | None
    conic: tuple[float, ...] | None
    reason: str | None
    edge_rms: float | None = None
    """RMS geometric (Sampson) distance of the contour's points to the fit, px."""
    source: str = "contour"
    """'contour' (fitted to a contour), or 'edges' (re-measured on sub-pixel gray edges)."""

    @property
    def accepted(self) -> bool:
        return self.reason is None

    @property
    def mean_radius(self) -> float:
        """Thesis Eq. 4.20: (a + b) / 2."""
        assert self.axes is not None
        return 0.5 * (self.axes[0] + self.axes[1])

    def to_json(self) -> dict[str, Any]:
        return {"center": list(self.center) if self.center else None,
                "axes": list(self.axes) if self.axes else None,
                "angle_deg": self.angle_deg, "residual": self.residual, "source": self.source}


@dataclass(frozen=True)
class Pose:
    """Socket → camera: X_cam = R @ X_socket + t_mm."""

    R: np.ndarray
    t_mm: np.ndarray
    reprojection_px: float
    robot: dict[str, float]
    """xArm TCP frame: x, y, z (mm), roll, pitch, yaw (degrees); docs/socket-model.md."""
    covariance: np.ndarray | None = None
    """6×6 covariance of (rvec, t_mm) from the PnP Jacobian, when the method gives one."""

    def to_json(self) -> dict[str, Any]:
        return {"R": np.asarray(self.R).tolist(), "t_mm": np.asarray(self.t_mm).tolist()}


@dataclass(frozen=True)
class Reads:
    """Where one run read its frame (None: not at all); ``ccs_pose.reach.run_watched`` notes it."""

    image: Rect | None
    depth: Rect | None


@dataclass
class Trace:
    """The record of one frame through the pipeline."""

    frame: str
    params: Params
    status: str = "no_pose"
    """'ok' | 'no_pose' | 'error'."""
    failure: str | None = None
    """Stable failure code (see module constants) when status is not 'ok'."""
    reason: str | None = None
    crop: Rect | None = None
    images: Mapping[str, np.ndarray] = field(default_factory=dict)
    contours: list[np.ndarray] = field(default_factory=list)
    """Each (N, 2) int32 full-image pixel coordinates."""
    fits: list[EllipseFit] = field(default_factory=list)
    z_mean_mm: float | None = None
    expected_radius_px: dict[str, float] = field(default_factory=dict)
    subrects: dict[str, Rect] = field(default_factory=dict)
    circles: dict[int, int] = field(default_factory=dict)
    """Circle id (1..10) → index into ``fits``."""
    centre_ids: list[int] = field(default_factory=list)
    """PnP centre index (0..7) of each correspondence row."""
    image_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    object_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    initial_t_mm: np.ndarray | None = None
    pose: Pose | None = None
    reprojected: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    depth_samples: np.ndarray | None = None
    """(N, 4) int32 where the depth map's face plane was sampled: pixel u, v; 0 on the face,
    1 on the flange; 1 if the fit kept it (``plane.FacePlane.samples``). Robust method only."""
    timings_ms: dict[str, float] = field(default_factory=dict)
    notes: dict[str, Any] = field(default_factory=dict)
    """Method-specific extras (candidate poses, plane fit, tracking state ...)."""
    reads: Reads | None = None
    """Where the run read its frame (``ccs_pose.reach.run_watched``), when it was watched: a
    recording keeps those pixels exactly. Not part of the result."""

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def n_points(self) -> int:
        return len(self.centre_ids)

    def fail(self, failure: str, reason: str, status: str = "no_pose") -> Trace:
        self.status, self.failure, self.reason = status, failure, reason
        return self

    def circle_fit(self, circle_id: int) -> EllipseFit | None:
        i = self.circles.get(circle_id)
        return None if i is None else self.fits[i]

    def to_result(self) -> dict[str, Any]:
        """The per-frame result contract (docs/data-format.md)."""
        out: dict[str, Any] = {
            "frame": self.frame,
            "status": self.status,
            "reason": self.reason,
            "failure": self.failure,
            "method": self.params.method,
            "circles": {str(cid): {**self.fits[i].to_json()} for cid, i in sorted(self.circles.items())},
            "n_points": self.n_points,
            "centres": sorted(int(c) for c in self.centre_ids),
        }
        if self.ok and self.pose is not None:
            out["pose"] = self.pose.to_json()
            out["robot"] = dict(self.pose.robot)
            out["reprojection_px"] = float(self.pose.reprojection_px)
        out["timings_ms"] = {k: round(float(v), 4) for k, v in self.timings_ms.items()}
        return out


def error_result(frame: str, reason: str, failure: str = READ_ERROR) -> dict[str, Any]:
    """The result line of a frame that could not even be read."""
    return {"frame": frame, "status": "error", "reason": reason, "failure": failure, "circles": {},
            "n_points": 0, "centres": [], "timings_ms": {}}
