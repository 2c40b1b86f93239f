"""What one look at a frame carries from step to step, typed.

A frame gets up to six looks (the tracked pose, the boxes, the boxes turned, then the
contour search); each look fills a ``Trace`` of its own and keeps here what its later steps
read: the plane fusion's outcome, the uncertainty, what the tracked pose said about IPPE's
two solutions. ``Trace.notes`` is written once, from this, when the look is handed back
(``Look.finish``): notes are for people, never read back by the method.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from .. import trace as T
from ..darkness import Darkness, edge_image
from ..frame import Frame
from ..params import Params
from ..rim_depth import NO_ESTIMATE, RimDepth
from ..stack import Stack, with_mean_depth
from ..stages import timed
from ..track import Prior

GRAY_BLUR_SIGMA_PX = 1.0
"""Gaussian σ of the gray crop the edges are measured on."""


@dataclass
class Scene:
    """What every look at one frame shares: the frame, the parameters, the prior, the crop's images."""

    frame: Frame
    p: Params
    prior: Prior | None
    large_px: float | None = None
    """The DC bores' expected radius at the crop's mean depth, px (None without depth)."""
    tr0: T.Trace | None = None
    """The first trace: its crop, stage images and expected radii are every later look's."""
    darkness: Darkness | None = None
    """What ``darkness.edge_image`` found in the crop (None: not measured, or ``dark_adapt`` off)."""
    stack: Stack | None = None
    """Earlier frames' crops of a still socket (live), averaged with this one's (``gray``)."""
    depth_frames: int = 1
    """The most frames the depth the looks read averages at a pixel (``with_stack_depth``)."""
    pin_blobs: tuple[np.ndarray, float] | None = field(default=None, repr=False)
    """The dark crop's blob image and its noise σ (``pins``), made on first use."""

    _edge_image: np.ndarray | None = field(default=None, repr=False)

    def gray(self) -> np.ndarray:
        """The gray crop the edges and blobs are measured on: the frame's own, or averaged with the
        stack's (live, a still socket: ``stack``)."""
        assert self.tr0 is not None and self.tr0.crop is not None
        gray = self.tr0.images["gray"]
        stack = self.still_stack()
        return gray if stack is None else stack.average(gray, int(self.tr0.crop.x1), int(self.tr0.crop.y1))

    def still_stack(self) -> Stack | None:
        """The stack this frame is averaged with (gray and depth alike), None when it runs alone: no
        stack, or the boxes or the crop's own pixels say the socket moved since the stack's frames."""
        if self.stack is None or not len(self.stack) or self.p.stack_frames <= 1:
            return None
        assert self.tr0 is not None and self.tr0.crop is not None
        gray = self.tr0.images["gray"]
        x0, y0 = int(self.tr0.crop.x1), int(self.tr0.crop.y1)
        if self.p.stack_by_crop and self.large_px and self.stack.moved(x0, y0, gray.shape[1], gray.shape[0],
                                                                        self.large_px,
                                                                        bool(self.p.stack_moved_by_corners)):
            return None  # the boxes say the socket moved: the frame alone
        if self.stack.moved_in_image(gray, x0, y0):
            return None  # its own pixels say the socket moved since the stack's frames: alone
        return self.stack

    def with_stack_depth(self) -> Frame:
        """The frame, its depth the still run's mean where the stack holds depth and the socket
        stood still (``Params.stack_depth``, ``stack.with_mean_depth``); every look reads it."""
        stack = self.still_stack() if self.p.stack_depth else None
        if stack is not None and stack.depths:
            self.frame, self.depth_frames = with_mean_depth(self.frame, stack, self.p)
        return self.frame

    def edge_image(self, tr: T.Trace) -> np.ndarray:
        """The gray crop every edge measurement of the frame reads (made once, not kept in the
        trace): smoothed by 1 px, or with ``dark_adapt`` as far as its contrast stands out of its
        noise (``darkness``, timed as a stage of its own on ``tr``)."""
        if self._edge_image is None:
            assert self.tr0 is not None
            gray = self.gray()
            with timed(tr, "darkness" if self.p.dark_adapt else "edges"):
                if self.p.dark_adapt:
                    self._edge_image, self.darkness = edge_image(
                        gray, self.p.dark_smoothed_contrast, bool(self.p.dark_rim_statistics),
                        bool(self.p.dark_floor_by_cnr), bool(self.p.noisy_at_rim_scale))
                else:
                    self._edge_image = cv2.GaussianBlur(gray.astype(np.float32), (0, 0), GRAY_BLUR_SIGMA_PX)
        return self._edge_image


@dataclass(frozen=True)
class PlaneFusion:
    """What the depth map's face plane made of PnP's pose (``fuse.with_face_plane``).

    Rounded as shown to people; the trust check reads ``disagreement_deg`` as shown.
    """

    normal: list[float]
    points: int
    flange_points: int
    rms_mm: float
    sigma_deg: float
    pnp_sigma_deg: float
    disagreement_deg: float
    """Angle between the plane's normal and PnP's, degrees."""
    distance_gap_mm: float | None
    """Plane's distance minus PnP's along the face normal; None when the face had no depth."""
    distance_used: bool
    moved_deg: float
    moved_mm: float
    distance_gated: bool = False
    """The plane's distance and PnP's differ beyond the fusion's gate (``plane.update_with_plane``)."""

    def to_note(self) -> dict[str, Any]:
        return {"normal": self.normal, "points": self.points, "flange_points": self.flange_points,
                "rms_mm": self.rms_mm, "sigma_deg": self.sigma_deg, "pnp_sigma_deg": self.pnp_sigma_deg,
                "disagreement_deg": self.disagreement_deg, "distance_gap_mm": self.distance_gap_mm,
                "distance_used": self.distance_used, "moved_deg": self.moved_deg, "moved_mm": self.moved_mm}


@dataclass
class Look:
    """One attempt at the frame's circles and pose: its trace and what its steps pass on."""

    scene: Scene
    tr: T.Trace
    match: Any = None
    """How the circles were first placed (the match, or which shortcut), for the notes."""
    shortcut_tried: str | None = None
    """A shortcut that came before this look and was not good enough, and why."""
    search_tried: str | None = None
    """When this shortcut's look is reported in place of the search's: what the search gave."""
    edges: dict[str, Any] | None = None
    """Per circle id, what its last edge measurement saw (or 'no edge')."""
    ippe_prior_deg: list[float] | None = None
    """Angle of each IPPE solution from the prior, best first, when the prior ordered them."""
    dropped_outliers: list[int] | None = None
    centre_correction_px: dict[str, list[float]] | None = None
    pin_tips: dict[int, tuple[Any, Any]] = field(default_factory=dict)
    """Per sleeve on a dark crop (``pins``): its pin tip's image, and the fit moved from it to the rim."""
    centre_sigma: dict[int, tuple[str, float]] = field(default_factory=dict)
    """Per circle id, (source, σ px) of a centre whose σ was known where it was found (a pin's
    blob, a faint rim; ``sigma``): used while the circle's fit is still of that source."""
    spot_sigma: dict[int, float] = field(default_factory=dict)
    """Per sleeve whose rim runs through a bright spot's core, the σ (px, per axis) its centre adds
    for it (``measure._through_spot``, ``Params.spot_found_again``)."""
    pnp_sigma: np.ndarray | None = None
    """σ (px) of each centre of the trace's correspondences, in their order, when PnP weighed them."""
    centre_sigma_px: dict[str, float] | None = None
    """σ (px) of each centre PnP used, by circle id, when the centres were weighed (for the notes)."""
    plane: PlaneFusion | None = None
    no_plane: str | None = None
    """Why no face plane was fitted, when fusion was tried."""
    ippe: list[tuple[np.ndarray, np.ndarray, float]] = field(default_factory=list)
    rim_depth: RimDepth | None = None
    """The rims' edge depth the depth map gave (``rim_depth.correct_distance``)."""
    rim_depth_tried: bool = False
    rim_fit_mm: float = 0.0
    """How much deeper than ``rim_depth_mm`` PnP put the rims' edges (``pose.weighted_lm_fit_depth``;
    their object points in the trace lie there) ..."""
    rim_fit_sigma_mm: float | None = None
    """... and its σ (mm), the prior's narrowed by the pins' parallax; None: not fitted ..."""
    pin_fit_mm: float = 0.0
    """... and how much deeper than ``pin_depth_mm`` the DC pins' tips (their object points too)."""
    plane_edge_depth_mm: float = 0.0
    """How much deeper than ``rim_depth_mm`` the face plane's distance put the rims' edges
    (``fuse.edge_depth_moved``; their object points in the trace moved with it)."""
    """True once the edge depth was looked for (its note is then written, an estimate or why none)."""
    covariance: np.ndarray | None = None
    """6×6 covariance of (rvec, t_mm) of the pose handed on, after the plane's update."""
    tilt_gap_sigmas: float | None = None
    """How far PnP's normal lay from the face plane's in their σ together, at the last fusion."""
    mirrored_by_plane: list[float] | None = None
    """That distance for PnP's branch and for IPPE's mirrored one, when the mirrored was fused
    instead (``fuse.fused``)."""
    ambiguity_ratio: float | None = None
    depth_disagreement_mm: float | None = None
    judged: bool = False
    """True once the trust check ran (its two notes are then written, None or not)."""

    @property
    def frame(self) -> Frame:
        return self.scene.frame

    @property
    def p(self) -> Params:
        return self.scene.p

    @property
    def prior(self) -> Prior | None:
        return self.scene.prior

    def centres(self, ids: list[int] | None = None) -> dict[int, np.ndarray]:
        """Measured image centre (px) of each circle found so far (or of ``ids``), by id."""
        tr = self.tr
        return {c: np.array(tr.fits[tr.circles[c]].center) for c in (tr.circles if ids is None else ids)}

    def edge_found(self) -> list[int]:
        """The circles found on gray-level edges (not only as a contour)."""
        return [c for c, i in self.tr.circles.items() if self.tr.fits[i].source == "edges"]

    def next_look(self, why: str) -> Look:
        """A fresh look at the same frame after this one, which ended as ``why``."""
        tr0 = self.scene.tr0
        assert tr0 is not None
        tr = T.Trace(frame=tr0.frame, params=tr0.params, crop=tr0.crop, images=tr0.images, z_mean_mm=tr0.z_mean_mm,
                     expected_radius_px=tr0.expected_radius_px, timings_ms=dict(self.tr.timings_ms))
        return Look(self.scene, tr, shortcut_tried=why)

    def finish(self) -> T.Trace:
        """The trace, its notes written for people from this look's state."""
        notes: dict[str, Any] = {}
        prior = self.scene.prior
        if prior is not None:
            notes["prior"] = {"R": np.asarray(prior.R).tolist(), "t_mm": np.asarray(prior.t_mm).tolist()}
        for key, value in (("shortcut_tried", self.shortcut_tried), ("match", self.match),
                           ("search_tried", self.search_tried), ("edges", self.edges),
                           ("ippe_prior_deg", self.ippe_prior_deg), ("dropped_outliers", self.dropped_outliers),
                           ("centre_correction_px", self.centre_correction_px),
                           ("centre_sigma_px", self.centre_sigma_px),
                           ("mirrored_by_plane", self.mirrored_by_plane)):
            if value is not None:
                notes[key] = value
        if self.plane is not None or self.no_plane is not None:
            notes["plane"] = self.plane.to_note() if self.plane is not None else self.no_plane
        if self.scene.darkness is not None:
            notes["darkness"] = self.scene.darkness.to_note()
        if self.scene.depth_frames > 1:
            notes["stack_depth_frames"] = self.scene.depth_frames
        if self.rim_fit_sigma_mm is not None:
            notes["rim_fit"] = {"mm": round(self.rim_fit_mm, 3), "sigma_mm": round(self.rim_fit_sigma_mm, 3),
                                "pin_mm": round(self.pin_fit_mm, 3)}
        if self.rim_depth_tried:
            notes["rim_depth"] = self.rim_depth.to_note() if self.rim_depth is not None else NO_ESTIMATE
        if self.covariance is not None:
            cov = self.covariance
            notes["ippe"] = [{"rvec": s[0].tolist(), "t_mm": s[1].tolist(), "rms_px": s[2]} for s in self.ippe]
            notes["sigma"] = {"t_mm": np.sqrt(np.diag(cov)[3:]).tolist(),
                              "rot_deg": np.degrees(np.sqrt(np.diag(cov)[:3])).tolist()}
        if self.judged:
            notes["ambiguity_ratio"] = self.ambiguity_ratio
            notes["depth_disagreement_mm"] = self.depth_disagreement_mm
        self.tr.notes = notes
        return self.tr
