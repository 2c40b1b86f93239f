"""Every tunable constant of the pipeline, in one validated, serialisable object.

The default method is the robust one; the preprocessing and gate defaults are the
thesis's own values (chapter 4, Listings A.2–A.5), shared by both methods. The robust
method's values were chosen on simulated scenes of one seed and validated on others.
A recording stores ``Params.to_dict()``; ``Params.from_dict`` of that restores the exact
run, and ``with_overrides(["gamma=0.8"])`` is what ``--set`` does.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from .model import RIM_EDGE_DEPTH_MM, RIM_EDGE_DEPTH_SIGMA_MM

METHODS = ("thesis", "robust")

BEFORE_THEY_EXISTED: dict[str, Any] = {"rim_depth_from_depth": 0, "dark_adapt": 0, "dark_pins": 0,
                                       "stack_frames": 1, "shroud_min_support": 0.0,
                                       "large_rim_max_rms_px": 0.0, "pnp_sigma_floor_px": 0.0,
                                       "rim_depth_prior_sigma_mm": 0.0, "sleeve_min_support": 0.0,
                                       "rectify": 0, "faint_rims": 0,
                                       "weigh_centres": 0, "plane_disagreement_sigmas": 0.0,
                                       "edge_rms_relative": 0.0, "dark_smoothed_contrast": 0.0,
                                       "sleeve_pin_check": 0, "narrow_look_until": 7,
                                       "depth_plane_distance_from_fit": 0,
                                       "depth_plane_cell_dof": 0, "depth_plane_keeps_roll": 0,
                                       "weigh_prediction_centres": 1, "outlier_leverage_alike": 0,
                                       "max_position_sigma_mm": 0.0,
                                       "noisy_needs_face_plane": 0, "gated_distance_needs_ring": 0,
                                       "edge_rms_pose_false_alarm": 0.0, "edge_both_polarities": 0,
                                       "narrow_look_noise_threshold": 0,
                                       "faint_false_alarm": 0.0, "stack_still_by_mean": 0, "stack_still_by_source": 0,
                                       "stack_still_robust": 0, "stack_by_crop": 0, "stack_hold_unseen": 0,
                                       "stack_confirm_move": 0,
                                       "faint_scale_from_run": 0, "faint_widen": 0, "faint_exact_noise": 0,
                                       "faint_confirm_in_run": 0,
                                       "dark_pins_plane_pose": 0, "stack_moved_by_corners": 0,
                                       "dark_pin_false_alarm": 0.0,
                                       "rim_depth_boss": 0, "no_plane_false_alarm": 0.0,
                                       "dark_rim_statistics": 0, "dark_floor_by_cnr": 0,
                                       "centre_sigma_chamfer": 0.0, "plane_fit_false_alarm": 0.0,
                                       "rival_looks": 0, "no_plane_edge_depth": 0,
                                       "rim_depth_by_cells": 0,
                                       "no_depth_edge_doubt": 0,
                                       "depth_plane_corr_px": 0.0,
                                       "sleeve_by_pin": 0, "centre_sigma_correlated": 0,
                                       "spot_exclusion": 0, "dc_swap_look": 0, "spot_clear_of_pins": 0,
                                       "failed_solve_restores": 0, "first_look_unsolvable": 0,
                                       "no_plane_correlated_sigma": 0, "no_plane_sigma_chamfer": 0.0,
                                       "rim_depth_fit": 0, "depth_plane_window_px": 0.0,
                                       "look_from_fused": 0, "face_textureless_bias_mm": 0.0,
                                       "dark_dc_ring_sigma": 0, "mirror_by_plane": 0,
                                       "lit_rims_by_step": 0, "spot_found_again": 0,
                                       "face_towards_camera": 0, "faint_arc_sigma": 0, "outliers_at_fused_pose": 0,
                                       "stack_still_image_px": 0.0, "tilt_fits": 3, "dark_bore_glow": 0,
                                       "dark_sleeve_glow": 0, "no_plane_bore_pin": 0, "no_plane_rim_shape": 0,
                                       "plane_gate_bounded": 0, "free_roll_false_alarm": 0.0,
                                       "no_plane_pin_mirror": 0, "dim_rims_by_step": 0,
                                       "outlier_false_alarm": 0.0, "noisy_at_rim_scale": 0, "stack_depth": 0,
                                       "upper_box_rivals": 0, "prior_own_look": 0,
                                       "track_restart_after": 0, "track_still_process_mm": 0.0}
"""Switches added after recordings were made, with the value that gives the method as it was
before them: a recording that does not name one replays as it ran (``Params.from_recorded``)."""


@dataclass(frozen=True)
class Params:
    """Pipeline parameters. Units: pixels unless the name says otherwise."""

    method: str = "robust"
    """'robust' (the default) or 'thesis', which reproduces chapter 4 faithfully."""

    # --- preprocessing (thesis Listing A.2) ---
    median_ksize: int = 5
    """Median filter aperture; odd, >= 3."""
    gamma: float = 0.7
    """Power-law exponent applied after equalisation; > 0."""
    block_size: int = 13
    """Adaptive-threshold neighbourhood; odd, >= 3."""
    thresh_c: float = 0.0
    """Constant subtracted from the neighbourhood mean."""
    canny_low: float = 200.0
    canny_high: float = 300.0
    canny_aperture: int = 7
    """Sobel aperture of Canny: 3, 5 or 7."""

    # --- ellipse fitting (thesis Listing A.3/A.4) ---
    min_contour_points: int = 5
    """Contours with fewer points are rejected before fitting (a conic has 5 dof)."""
    max_residual: float = 700.0
    """Gate on the algebraic residual ||D θ|| of the direct fit."""
    axis_ratio_tol: float = 0.3
    """Accept 1 - tol < major/minor < 1 + tol."""

    # --- classification (thesis Listing A.3) ---
    size_tol: float = 0.2
    """Relative tolerance on the expected mean radius of each size class."""
    one_rect_min_fraction: float = 0.3
    """One-rectangle case: drop ellipses smaller than this fraction of the large radius."""
    one_rect_medium_ratio: float = 1.3
    one_rect_xlarge_ratio: float = 4.0

    # --- pose (thesis Listing A.5) ---
    min_points: int = 4
    """Fewest distinct centres PnP is run on."""

    # --- robust method; ignored by 'thesis' ---
    candidate_min_points: int = 20
    """Robust: contours with fewer points are not fitted (the smallest circle at 600 mm has ~24)."""
    candidate_max_edge_rms: float = 1.5
    """Robust: a candidate ellipse's RMS geometric (Sampson) distance to its contour, px."""
    candidate_axis_ratio: float = 1.6
    """Robust: largest major/minor of a candidate (steeper views than the thesis's 1.3)."""
    match_tol: float = 0.35
    """Robust: matching radius around a predicted centre, as a fraction of the large radius."""
    refine_edges: int = 1
    """Robust: 1 = re-measure every circle on sub-pixel gray-level edges around its predicted ellipse."""
    min_edge_support: float = 0.6
    """Robust: share of rays that must find the edge for a model-guided circle to count."""
    edge_min_contrast: float = 3.0
    """Robust: smallest gradient (gray levels per px) that counts as a rim's edge."""
    edge_min_contrast_last_look: float = 2.0
    """Robust: the same in the last look, from the face plane's pose, when too few centres were
    found otherwise: that pose predicts the rims to a pixel or so, and the frame has nothing left
    to lose (dark sleeve holes in a dark face under glare stay under the usual threshold)."""
    edge_rays: int = 96
    """Robust: rays cast per circle (the shroud keeps about a quarter of them, between its sleeves)."""
    edge_rays_first_look: int = 16
    """Robust: rays per circle in the first look from the detector's boxes, which only places the
    pattern (every circle is measured again from the pose it gives)."""
    edge_max_rms_px: float = 0.6
    """Robust: a rim measured on edges counts only when its RMS edge distance is below this."""
    edge_max_size_change: float = 0.25
    """Robust: ... and its size within this fraction of the predicted ellipse's."""
    outlier_factor: float = 4.0
    """Robust: a correspondence is an outlier when its reprojection error (in its circle's own
    scatter) exceeds this many times the median ..."""
    outlier_min_px: float = 0.75
    """Robust: ... and this many pixels."""
    max_outliers: int = 2
    """Robust: most correspondences dropped as outliers (only while more than four remain)."""
    first_look_unsolvable: int = 1
    """Robust: 1 = a first look that found exactly ``min_points`` centres admitting no pose in front of
    the camera (IPPE finds none: one of them off its circle, none to spare) goes on as one that
    found too few does: the DC bores and the face plane make a pose, and every other circle is
    measured again from it (``measure.first_look``); 0 = PnP failed there."""
    failed_solve_restores: int = 1
    """Robust: 1 = when PnP solved again on more centres fails (IPPE on what its outliers left, too
    few distinct centres), the pose before stands with the centres, σ and status it was solved on
    (``solve.again``); 0 = the failed attempt's centres and status stayed beside the earlier pose,
    where the fusion's covariance could meet more centres than σ."""
    plane_pose_tol_mm: float = 2.0
    """Robust: how far a centre met on the face plane may lie from where the others put it (half a
    pixel of centre noise is 0.3 mm at 450 mm; a centre taken from a neighbour's edge is often 3 mm off)."""
    depth_distance_gate_sigma: float = 3.0
    """Robust: the face plane's distance is fused only within this many combined σ of PnP's."""
    pair_size_tol: float = 0.45
    """Robust: size tolerance of the DC-pair fallback match (a pin's contour often runs round its halo)."""
    correct_centres: int = 1
    """Robust: 1 = correct ellipse centres for perspective with the current pose."""
    max_reprojection_px: float = 1.5
    """Robust: a pose whose RMS reprojection error exceeds this is untrusted."""
    max_depth_disagreement_mm: float = 20.0
    """Robust: untrusted when PnP's distance and the depth map's disagree by more (0 = no check)."""
    min_ambiguity_ratio: float = 1.5
    """Robust: with fewer than 6 centres, IPPE's second solution must fit this much worse."""
    rim_depth_mm: float = RIM_EDGE_DEPTH_MM
    """Robust: depth below the face at which the rims' measured edges behave before a frame's
    depth shows it, and on frames without depth. A rim's rounding or a visible wall pulls its
    edge inwards, so the measured circle acts as if it lay a little deeper than the face: the
    socket model's middle of where a rounded rim's edge can sit (``model.DIMENSIONS
    ["rim_edge_depth"]``: 0-2 mm, from the chamfers of real makes), not a value fitted to any
    renderer (recordings made before keep the 1.7 mm they ran with). A user of one make can
    calibrate it on data with ground truth (``ccs-viz tune``)."""
    rim_depth_from_depth: int = 1
    """Robust: 1 = measure the rims' edge depth on every frame with depth: the face's depth on
    its flat parts (J1772 ring top, DC boss) against the pose's, the pose moved along the
    socket's axis to meet it (``rim_depth.py``); ``rim_depth_mm`` is then only the start,
    and the depth for frames without depth."""
    depth_smoothing_px: float = 2.0
    """Robust: σ (px) of the depth camera's smoothing footprint, a property of the camera (its
    matching window and the smoothing after it): the rims' edge depth is fitted with the smear
    it puts on the ring's narrow top (``rim_depth.py``; 0 = no smear). Like a lens's calibration
    it must be the camera's own: a pixel off moves the distance by 0.5-2 mm at 340 mm. Measure it
    on the camera's own frames of an inlet (``ccs-viz bench depth-smear``: the σ the face's flat
    tops' profiles fit best, median over the frames; no ground truth needed). The default is the
    ZED-like depth the simulator makes (``bench depth-smear`` reads 2.0-2.1 px on it)."""
    dark_adapt: int = 1
    """Robust: 1 = smooth and scale the crop the edges are measured on by how far its contrast
    stands out of its noise (``darkness.py``; a clean crop is measured as with 0)."""
    dark_pins: int = 1
    """Robust: 1 = on a dark crop, place the pin circles (3–9) by their pins' bright blobs where
    no edge was found (``robust/pins.py``)."""
    dark_pin_sigmas: float = 5.0
    """Robust: how many noise σ of the blob filter a pin's peak must stand clear."""
    dark_pin_max_cnr: float = 2.0
    """Robust: the crop's contrast-to-noise ratio (``darkness``) under which the pins are looked for."""
    dark_pins_plane_pose: int = 1
    """Robust: 1 = when the pins' blobs leave PnP short of centres, those centres and the face plane
    make a pose the rest are looked for from (``pins.with_face_plane``); 0 = not, as before it existed."""
    dark_pin_false_alarm: float = 1e-3
    """Robust: the chance that noise alone passes a pin blob's gate within its search window
    (``pins.gate``: the Gaussian quantile over the window's independent cells, about 3.5–4 σ);
    0 = the fixed ``dark_pin_sigmas``, as before it existed."""
    faint_rims: int = 1
    """Robust: 1 = on a dark crop, once a pose exists, find the large rims (1, 2, 10) the edges
    missed by averaging their profiles along the predicted ellipses (``robust/faint.py``)."""
    faint_rim_sigmas: float = 5.0
    """Robust: how many noise σ the averaged step of a large rim must stand clear (``faint``), when
    ``faint_false_alarm`` is 0."""
    faint_false_alarm: float = 1e-3
    """Robust: the chance that noise alone passes a faint rim's gate over its whole search, a rim
    and a frame (``faint``): the search spans 3 σ of the centre the pose predicts, and the gate is
    set from the number of independent hypotheses it tries (0 = the fixed ±(0.15·b + 1) px search
    and ``faint_rim_sigmas``, as before it existed)."""
    faint_scale_from_run: int = 1
    """Robust, live (a stacked frame): 1 = a large rim the still run has found by integration is
    searched at the scale the run found it at, ``faint.SHIFT_SIGMAS`` of its finds' σ each way, not
    over the whole range a rim's dark step may lie in (``faint.size_range``): the gate falls with
    the hypotheses tried; 0 = the whole range, as before it existed."""
    faint_widen: int = 1
    """Robust (with ``faint_false_alarm``): 1 = a large rim not found within 3 σ of where the pose puts
    it is searched again over the fixed window (``faint.MAX_SHIFT``), ``faint_false_alarm`` split
    between the two searches (``faint.WIDE_SHARE`` to the wide one) so that noise alone passes
    either no more often than before:
    the pose's σ there is its centres' claimed σ carried through, and in the dark those claims run
    short (the rims' true centres lie beyond 3 of them on about one stacked frame in ten, where
    the narrow search has no peak of its own); 0 = the pose's window alone, as before it existed."""
    faint_exact_noise: int = 1
    """Robust (``faint``): 1 = a faint rim's mean step is held to its own noise σ, the white-noise norm
    of the linear statistic it is (each ray's bilinear samples splatted onto the pixels they read:
    neighbouring samples and rays share pixels, and interpolation averages them), so its gate's
    false-alarm rate is the one ``faint_false_alarm`` states; 0 = σ from the pixels averaged as if
    independent (``faint.step_noise``), which claims about 1.15× the step's true σ, as before it existed."""
    faint_confirm_in_run: int = 1
    """Robust, live (``faint``, with ``faint_false_alarm``): 1 = a large rim the still run has already
    found by integration (``Stack.rims``) is held, on the next stacked frames, to the gate of
    ``faint_false_alarm`` for one cell, not the whole search's: its find stood that gate, so the
    rim is known to be there (hysteresis); 0 = every frame's search under the whole gate, as before
    it existed."""
    faint_arc_sigma: int = 1
    """Robust (``faint``): 1 = the shroud found by its integrated step holds in its centre's σ where
    on its rounded rim each of its arcs' edge is seen (``faint.arc_sigma``): the sleeves leave it
    arcs on one side, where an edge seen further in or out on those arcs moves the centre and no
    arc across from them takes it back, so its step's own scatter claims far too little (centres
    found 1.3-2.1 px off at σ 0.9-1.3 px, dropped as outliers by PnP); 0 = the step's scatter
    alone, as before it existed."""
    sleeve_pin_depth_mm: float = 2.5
    """Robust: depth below the face of the tips of the pins in sleeves 5–9 (their blobs' parallax;
    ``model.DIMENSIONS["sleeve_pin_tip_depth"]``)."""
    stack_frames: int = 8
    """Robust, live: while the socket stands still, average over up to this many frames a dim crop's
    gray and every crop's depth where the face plane is read (``stack.py``, ``stack_depth``; 1 = each
    frame alone). ``run`` and ``eval`` run every frame alone; live and replay stack, and a recording
    keeps what a replay needs to stack the same (a clip, the lead-in frames). On still holds of the
    13 families in every lighting (``bench stack --family all --condition all --frames 1560 --seed
    4209``) it takes all 8 centres from 79 to 91 % of frames and the orientation error from 0.44 to
    0.32° RMS."""
    stack_still_px: float = 1.0
    """Robust, live: the most the circles may move from where the stack's first frame found them
    (median, px) for the socket to count as still (a dark frame's centres scatter by about 0.7 px)."""
    stack_still_by_mean: int = 1
    """Robust, live: 1 = the circles' common shift from the still run's mean centres is held to
    ``stack_still_px`` beyond what the frame's centres' σ alone give it (``stack.Stacker._still``);
    0 = each circle's move from the run's first frame, median over the circles, as before it existed."""
    stack_still_by_source: int = 1
    """Robust, live (with ``stack_still_by_mean``): 1 = each circle is held to the still run's mean of
    the centres measured the same way (a sleeve's rim edge, its pin's blob, a faint rim's average:
    each has its own offset from the true centre, so a circle whose source changes seems to move);
    0 = one mean a circle whatever measured it, as before it existed."""
    stack_still_robust: int = 1
    """Robust, live (with ``stack_still_by_mean``): 1 = a circle the similarity that moves the others
    leaves beyond their allowance (a wrong blob, a wrong match) is left out of the still test and of
    the run's mean, while more than half the circles remain (``stack.Stacker._similar``); 0 = every
    circle counts, as before it existed."""
    stack_by_crop: int = 1
    """Robust, live: 1 = a frame whose crop is centred farther from the stack's newest crop than a DC
    bore's radius at the crop's depth runs alone (``stack.Stack.moved``: the socket moved, and
    averaged with where it stood the frame would find it there; without depth it is averaged);
    0 = averaged whatever its crop, as before it existed."""
    stack_moved_by_corners: int = 1
    """Robust, live (with ``stack_by_crop``): 1 = a crop with a corner farther than that radius from
    the newest crop's is a move too (``stack.Stack.moved``: a socket that came nearer grows its crop
    about the same centre); 0 = the centre alone, as before it existed."""
    stack_hold_unseen: int = 1
    """Robust, live: 1 = a dim frame that found too few circles to tell whether the socket moved,
    whose crop stands within a DC bore's radius of the stack's newest, neither ends the still run
    nor is left out of it: its crop joins the stack, up to ``stack.MAX_UNSEEN`` such frames in a
    row, and the next frame that finds circles is held to the run's centres as usual
    (``stack.Stacker.after``); 0 = it ends the run, as before it existed (in the dark a frame alone
    finds nothing, so a run that lost one frame had to start over from frames alone)."""
    stack_confirm_move: int = 1
    """Robust, live (with ``stack_still_by_mean``): 1 = a still run ends only when two frames in a row
    fail its still test; the first, its crop within a DC bore's radius of the stack's newest, joins
    the stack untested (its centres left out of the run's mean) and the next must pass
    (``stack.Stacker.after``): in the dark a frame's sleeves are now and then found together a pixel
    or two off their rims, which no σ of theirs accounts for and which no motion of one frame
    explains; 0 = the first failing frame ends the run, as before it existed."""
    stack_still_image_px: float = 0.5
    """Robust, live: the most a frame's own crop may stand off the mean of the stack's crops (their
    pixels, not the circles a stacked frame found, which lag with the stack: ``image_motion``), px at
    the rims as read, for the frame to be averaged with them; a frame beyond runs alone and starts
    the run again (``stack.Stack.moved_in_image``). Half a pixel: a stack that lags by that biases a
    stacked frame's centres by well under a dark frame's own scatter (about 0.7 px), while the frames
    of a still socket read 0.1-0.5 px apart (each its own blur and light). 0 = only the circles and
    the crop's place tell, as before it existed (a slow drift or an approach was averaged in)."""
    stack_depth: int = 1
    """Robust, live: 1 = while the stack's tests say the socket stands still, the face plane (its
    fusion and the boxes' tilt) is fitted on the still run's mean depth, per pixel over its frames'
    valid samples, lit crops held as well as dim ones (only dim crops' gray is averaged:
    ``stack.with_mean_depth``); the plane's σ comes from the mean's own residuals, so a depth noise
    that repeats frame to frame claims no gain. 0 = each frame's own depth, only dim crops held, as
    before it existed."""
    rectify: int = 1
    """Robust: 1 = a frame whose intrinsics carry lens distortion is run rectified to the pinhole
    camera with its K, the trace's points moved back onto the image (``rectify.py``)."""
    pin_depth_mm: float = 5.0
    """Robust: depth below the face of the DC pins' tips (circles 3, 4), for the parallax."""
    fuse_depth_plane: int = 1
    """Robust: 1 = correct PnP's tilt and distance with the depth map's face plane (needs depth)."""
    depth_plane_flange: int = 1
    """Robust: 1 = the face plane also samples the housing flange round the inlet (parallel to
    the face; on the modelled inlet 8 mm behind it, but its offset is fitted, not assumed).
    It reaches twice as far to the sides as the face, so the depth shows the yaw twice as
    well. 0 for an inlet without a flat flange, or one hidden by the car's pocket."""
    depth_plane_sigma_floor_deg: float = 0.15
    """Robust: σ added (in quadrature) to the face plane's own σ of its normal, for what the
    fit cannot see (a face not quite flat, depth biased near the bores' edges). The plane
    fixes the tilt three times better than PnP's eight centres (pitch and yaw RMS about 0.3°
    against 0.7-1°), so the floor is kept low."""
    depth_noise_cell_px: int = 24
    """Robust: width (px) over which the depth map's errors are taken as correlated. The face
    plane counts one sample per cell as independent when it weighs its normal against PnP's
    (1 = every pixel independent). The stereo noise alone would make it 16 (a matcher's window
    and the smoothing after it; the simulator's, on an 8 px grid bilinearly upsampled, links
    pixels up to 16 px apart), but the plane also errs where its noise model does not see:
    depth smoothed across the bores' rims, walls seen at an angle: 24 (with the 0.15° floor),
    where the pitch and yaw errors on the simulated tuning set (tune13) are smallest."""
    depth_plane_sigma_mm: float = 0.5
    """Robust: σ credited to the face plane's distance, to fuse it with PnP's (0 = not fused);
    a distance more than three combined σ from PnP's is not fused. 0.5 where the 3-D position
    errors on the tuning sets (tune13; seed 7's chamfers 0 and 2) are smallest: the plane
    averages hundreds of depth samples, PnP's distance rests on the pattern's 50 mm scale."""
    depth_plane_distance_from_fit: int = 1
    """Robust: 1 = the face plane's distance is weighed by the frame's own σ, estimated from the
    fit (its face samples' residuals over the independent cells they fill, and the normal's
    error over the lever to the socket's origin, correlated with the tilt: ``plane.measurement_noise``);
    ``depth_plane_sigma_mm`` then only says whether it is fused. 0 = that fixed σ on every frame."""
    depth_plane_cell_dof: int = 1
    """Robust: 1 = the face plane's residual variance is taken over the degrees of freedom its
    independent cells leave, not its samples' (``plane.fit_face_plane``): a dark face with depth
    on a patch or two fits them nearly exactly and would otherwise claim a tilt it does not know."""
    depth_plane_keeps_roll: int = 1
    """Robust: 1 = the face plane's update turns PnP's pose to the fused normal by the least turn,
    keeping PnP's roll about the socket's axis, which the plane does not see
    (``plane.update_with_plane``); 0 = the roll moved through PnP's covariance too, by a coupling
    to the tilt that holds for independent centre errors, not for those the centres share."""
    depth_plane_corr_px: float = 0.0
    """Robust: > 0 = the face plane's normal from a generalised least-squares fit in inverse depth
    with the depth's errors correlated over this length (px) wherever the matcher's window falls
    (``plane.gls_normal``): a stereo matcher's window and the smoothing after it, 8 for the
    ZED-like camera. Its covariance stays the trimmed fit's. Off by default for its time: an
    N × N solve over the samples' 8 px bins, a few hundred of them (``bench pipeline``: the fuse
    stage 1 → 5 ms with one BLAS thread, far more when OpenBLAS spreads it over busy cores).
    0 = the trimmed fit's own normal."""
    depth_plane_window_px: float = 8.0
    """Robust, without ``depth_plane_corr_px``: > 0 = the face plane's normal from its kept samples'
    inverse depths averaged in cells this wide (a stereo matcher's window, 8 px for the ZED-like
    camera; ``plane.cell_normal``), each cell counted once by what its mean knows: a disparity
    error is the same at every distance in inverse depth and shared within a window, so the
    trimmed fit in millimetres weighs the far side of a tilted face too much and a cell by its
    pixels. Its covariance stays the trimmed fit's. 0 = the trimmed fit's normal."""
    face_textureless_bias_mm: float = 1.443
    """Robust: on a face whose own samples mostly have no depth (a dark face: ``plane.TEXTURED_SHARE``),
    the σ (mm) of a bias each face group's samples (the ring's top, each DC boss) share, in the face
    plane's covariance (``plane.group_bias_cov``): what depth is left there is the lit pins' and
    bores' in the matcher's window, anywhere between the face and the DC pins' tips 5 mm below it
    (5 / √12, ``plane.TEXTURELESS_BIAS_MM``). 0 = the plane's σ from its residuals alone."""
    boxes_first: int = 1
    """Robust: 1 = first measure the circles where the detector's two boxes put them, and search
    the contours only when that finds fewer than six centres or an untrusted pose."""
    track: int = 1
    """Robust, live and replay only: 1 = track the socket from frame to frame (``ccs_pose.track``)."""
    track_skip_candidates: int = 1
    """Robust, when tracking: 1 = measure the circles where the tracked pose predicts them and skip
    the contours and the pattern match (falls back to them when that finds too little)."""
    prior_own_look: int = 1
    """Robust, when tracking: 1 = the tracked pose predicts its own look only; the looks from the
    detector's boxes (a dark crop's pins' first guess) and the contour search's fallback predict
    from the boxes. Once the socket jumped (the camera turned, frames were lost), the tracker coasts
    on the old pose for up to ``Tracker.max_misses`` frames: a look from the boxes that reads the
    old pose again finds nothing, and a dark frame that alone gives a pose gives none, frame after
    frame. 0 = the tracked pose in those looks too, as before."""
    track_process_mm: float = 2.0
    """Tracker: how far (σ, mm) the socket may move relative to the camera between two frames."""
    track_process_deg: float = 0.5
    """Tracker: how far (σ, degrees) it may turn between two frames."""
    track_still_process_mm: float = 0.0
    """Tracker, live with ``stack_frames`` > 1: how far (σ, mm) the socket may move between two
    frames while the stacker sees it stand still (its circles where the frames before had them),
    e.g. 0.2, the drift the still test cannot tell from one frame's noise (``bench stack``'s
    ``DRIFT_MM``, 6 mm/s at 30 frames/s), so the track averages a still socket's frames instead of
    following their noise. 0 = the general ``track_process_mm`` and ``_deg`` always: the default,
    since at 0.2 mm and 0.05° a robot's approach that starts slowly, within the still test's pixel,
    leaves the tight track frame after frame (16 outliers and 13 restarts in 240 frames against 5
    and 5), while a still hold's tracked orientation gains 0.27 -> 0.23°."""
    track_still_process_deg: float = 0.05
    """... and how far (σ, degrees) it may turn: a camera turned by 0.05° moves the image by half a
    pixel at the ZED Mini's focal length, what the still test also cannot tell from noise."""
    track_restart_after: int = 2
    """Tracker: this many trusted poses in a row outside the track's gate, each within the gate of
    the one before, restart the track from the latest (``Tracker.restart_after``): two frames that
    agree with each other are a socket that moved, not a misread frame, and a track that waited for
    its ``max_misses`` would hand the old pose on for five more frames. 0 = wait, as before."""
    max_plane_disagreement_deg: float = 6.0
    """Robust: untrusted when the face plane's normal and PnP's differ by more (0 = no check)."""
    plane_disagreement_sigmas: float = 3.0
    """Robust: ... unless they differ by less than this many σ of the two tilts together (PnP's and
    the plane's, ``fuse``): where PnP's own tilt is uncertain by degrees (a dark crop's pin blobs
    span too little to fix it), a gap of 6° is noise, and the fused pose follows the plane
    (0 = the degrees alone)."""
    min_points_without_depth: int = 5
    """Robust: a pose from fewer centres is untrusted when no face plane from the depth checks
    it (no depth, none valid on the face, or ``fuse_depth_plane=0``). Four centres leave planar
    PnP two equations to spare, too few to show a misread centre or the wrong one of IPPE's two
    solutions."""
    max_rotation_sigma_deg: float = 2.0
    """Robust: untrusted when the pose's own rotation σ (PnP's Jacobian, after the depth plane's
    update) exceeds this on any axis (0 = no check). With depth it stays below this; without
    depth a nearly frontal pattern's tilt is poorly fixed, and the limit trades a few poses
    for far fewer gross failures (``eval --no-depth``)."""
    max_position_sigma_mm: float = 2.0
    """Robust: on a frame with depth, untrusted when the pose's own position σ (after the depth
    plane's update) exceeds this on any axis (0 = no check). A pose whose distance rests on a few
    pin blobs in the dark, the face plane's distance not fused, says it is unsure by several
    millimetres, and it is as far off as it says; a plug needs the socket to a millimetre or two.
    Without depth the σ of a distance from the circles' sizes is wider than its errors, and
    ``max_rotation_sigma_deg`` and ``min_points_without_depth`` judge such a pose."""
    noisy_needs_face_plane: int = 1
    """Robust: a pose measured on a crop not clear of its noise (CNR < ``darkness.CLEAN_CNR``,
    though not dark) is untrusted when the frame has depth but too few valid samples on the face
    for a plane to check its tilt, as a dark crop's is (0 = dark crops only). There a wrong edge
    passes the edge gates as easily as a soft one, and several misread centres can agree on a
    pose tilted by tens of degrees: PnP's residuals, and so its own rotation σ, then say nothing
    of the error. A frame without any depth (``eval --no-depth``) is left to
    ``min_points_without_depth`` and ``max_rotation_sigma_deg``: held to this, most lit ones
    would lose their pose."""
    noisy_at_rim_scale: int = 1
    """Robust: 1 = a pose no face plane checks is untrusted on a crop clear of its noise pixel to
    pixel but not at the rims' scale (``darkness.Darkness.rim_scale_cnr``): a denoiser leaves its noise
    as blotches a few pixels wide that err a rim's edge points together, and the centres' σ, from
    their scatter, does not show it (the rule ``noisy_needs_face_plane`` applies to a crop dim pixel
    to pixel); 0 = the per-pixel noise alone, as before it existed."""
    gated_distance_needs_ring: int = 1
    """Robust: untrusted when the face plane's distance and PnP's differ by more than
    ``depth_distance_gate_sigma`` of their combined σ (so the fusion left it out) and the ring
    top has too few valid depth samples to say which is right (``max_depth_disagreement_mm``):
    two measurements of one distance beyond their noise mean one of them is wrong, and on dark,
    denoised faces it was PnP's, misled by wrong centres, 5-15 mm (0 = the pose as fused)."""
    no_plane_false_alarm: float = 0.001
    """Robust: with no face plane to check the tilt, the chance at which the centres' own noise
    may untrust a right pose (0 = no check): untrusted when the pose's own rotation σ at this
    two-sided rate reaches a gross failure's 5° (1.5° at 0.001), when the centres fit the pose worse than
    their σ allow at this rate (χ² of the residuals, a wrong centre or a misread rim), or when
    IPPE's mirrored pose (the planar pose's other solution, refined on the same centres) is not
    this many times less likely than the pose and lies beyond 3σ of the pose's own rotation. Far
    or nearly frontal, the perspective that tells the two tilts apart shrinks under the centres'
    noise, and the mirror, tilted the other way, fits as well whatever the centres' count."""
    plane_fit_false_alarm: float = 0.0
    """Robust: with a face plane, the chance at which the centres' own noise may untrust a right
    pose for fitting no pose within their σ (χ² of the best fit's residuals beyond its 1 − this
    quantile; 0 = no check). The plane fixes the tilt, not the roll: centres misread alike (a lone
    DC bore taken for the other, the sleeves then looked for where that pose puts them) can fit a
    roll tens of degrees off as a pose, but not within their σ. Off by default: on soft, real-looking
    rims the centres' σ is still optimistic (``bench trust --sigma``: 1.3× on the family ``real``),
    and it untrusted good lit poses there; ``rival_looks`` catches the swapped DC bores it did."""
    no_plane_edge_depth: int = 1
    """Robust, with ``no_plane_false_alarm``: 1 = the rotation σ a pose with no face plane is held to
    counts each centre's edge depth too (its chamfer's or tip's tolerance, seen tilted:
    ``sigma.of_edge_depth``), with the centres' own σ, not their residuals alone; 0 = PnP's
    covariance from its residuals."""
    rival_looks: int = 1
    """Robust: 1 = a trusted pose is untrusted when an earlier look at the same frame (another
    shortcut: the boxes, the upper box turned) made a pose more than a gross failure's 5° from it
    on at least as many centres, with a face plane that agreed with that pose's tilt
    (``trust.rival``): the plane fixes the tilt, so the two differ in roll, and with one DC bore
    seen the roll rests on which bore it is, the sleeves then measured where each reading puts
    them. 0 = the first look trusted is taken."""
    upper_box_rivals: int = 1
    """Robust, with ``rival_looks`` and the upper box alone: 1 = a look trusted from the boxes that
    found neither DC bore (circles 1, 2) is held against the looks from the box turned by the other
    ``boxes.ONE_BOX_ROLLS_DEG`` too, not only those tried before it. The DC side is the roll's
    lever; without a bore it rests on the small pins, and a roll guessed a dozen degrees off finds
    them, and the sleeves, on other features (the bores' shadows, the sleeves' flanks), all within
    their σ, which the face plane, blind to the roll, lets pass. Where another turn reads the
    circles as a pose as well supported, the roll is not known. Such frames take up to four more
    looks. 0 = the looks before it alone, as before it existed."""
    dc_swap_look: int = 1
    """Robust, with ``rival_looks``: 1 = with the upper box alone and one DC bore seen, the frame is
    looked at once more from the pose that takes that bore for the other (``boxes.dc_swapped_pose``),
    and that look is a rival as the earlier ones are; 0 = only the looks the shortcuts made."""
    no_plane_correlated_sigma: int = 1
    """Robust, with ``no_plane_edge_depth``: 1 = the rotation σ a pose with no face plane is held to
    takes each edge fit's residual term from its own points' correlation round the rim
    (``sigma.correlated``: a soft, denoised or compressed rim's n points hold n (1 − ρ) / (1 + ρ)
    independent ones), PnP's weights and poses unchanged; 0 = ``sigma.EDGE_GAIN`` for every fit."""
    no_plane_sigma_chamfer: float = 0.25
    """Robust, with ``no_plane_edge_depth``: the rotation σ a pose with no face plane is held to takes
    each rim's centre σ as holding this fraction of its chamfer's width (``centre_sigma_chamfer``'s
    model, ``sigma.of_chamfer``) where that is more, PnP's weights and poses unchanged (0 = none):
    a light from one side puts the strongest gradient anywhere across about half the rounded rim
    on one side more than on the other, evenly (½/√3 ≈ 0.29; a quarter, as ``centre_sigma_chamfer``
    states it). Lit rims fitted to 0.16 px each tilted a pose 6° with no residual to show it."""

    shroud_min_support: float = 0.4
    """Robust: ``min_edge_support`` for the J1772 shroud (10), whose rays between the sleeves
    graze the sleeves' walls and the ring's latch, so fewer of them keep an edge; the kept
    ones still fit its rim to a fraction of a pixel (0 = as every circle)."""
    large_rim_max_rms_px: float = 1.0
    """Robust: ``edge_max_rms_px`` for the large rims (the DC bores 1, 2 and the shroud 10)
    re-measured from a PnP pose: a rounded rim three to five times a sleeve's, seen where its
    chamfer or its wall meets the light, departs from one ellipse by more (0 = as every circle)."""

    pnp_sigma_floor_px: float = 0.3
    """Robust: least σ (px) of a centre credited to PnP's pose where the face plane corrects it
    (0 = its residuals' alone, floored at 0.05). The centres' residuals show their noise, not
    what moves them all alike (a chamfer lit from one side, a wall seen inside a rim): PnP's
    tilt is then off by degrees while its residuals claim tenths, and the fusion would follow it."""
    weigh_centres: int = 1
    """Robust: 1 = PnP and its covariance weigh each centre by 1/σ² of its own σ, from how it was
    measured (an edge fit's residuals and points, a pin blob's or a faint rim's SNR:
    ``robust/sigma.py``); 0 = every centre alike. In the dark the centres' sources differ by
    tenfold in accuracy."""
    weigh_prediction_centres: int = 0
    """Robust, with ``weigh_centres``: 1 = also weigh them in the one-round pose the boxes' first
    look gives only to predict the circles from; 0 = that pose weighs them alike, as the circles
    are then looked for again round its prediction: weighed, it fits the shroud's (10) less
    certain centre less closely, and more of its edges are then missed (all 8 less often)."""
    centre_sigma_chamfer: float = 0.0
    """Robust, with ``weigh_centres``: how far across its chamfer (its fraction of the chamfer's
    width, ``model.DIMENSIONS``) a light from one side moves a rim's edge on one side more than on
    the other, as a σ of its centre in the fit's pixels (``sigma.of_chamfer``; 0 = none). Many
    edge points make a large rim's residual σ a few hundredths of a pixel, yet its centre erred
    by 0.3-0.45 px where its radius was 12-30 px (lit, own sets), by its chamfer and the light.
    0.25 makes the DC bores' σ honest (``bench trust --sigma``) but is off by default: it changes
    PnP's weights, and without depth it let mirrored poses through the no-plane tests (held41
    --no-depth: 3 gross where 1 was)."""
    outlier_leverage_alike: int = 1
    """Robust, with ``weigh_centres``: 1 = a weighed centre is judged an outlier on the residual a
    fit weighing the centres alike would have left it (``solve._weighed_outlier``), as the
    outlier rule's factor and floor were chosen; 0 = on its weighed fit's residual over √(1 − h),
    which held a lightly weighted shroud stricter than without weights."""
    outlier_false_alarm: float = 1e-3
    """Robust, with ``weigh_centres``: a weighed centre that stands out by the outlier rule is dropped
    only if its residual is also improbable under its own σ: its studentised residual (over
    √(1 − h), h its share of the weighted fit) beyond the χ² (2 dof) quantile this rate of a
    right centre exceeds (``solve._beyond_own_sigma``). A faint rim found 1.4 px off with a
    claimed σ of 1.5-1.9 px stood out only against the pins' and bores' tenths of a pixel,
    and was dropped. 0 = the factor and floor alone."""

    rim_depth_prior_sigma_mm: float = RIM_EDGE_DEPTH_SIGMA_MM
    """Robust: how far (σ, mm) the rims' edge depth may lie from ``rim_depth_mm`` before the
    frame's depth shows it: each frame's estimate is weighed against it by its own σ
    (``rim_depth.shrunk``; 0 = the estimate alone). Half the range a rounded rim's edge can sit
    in (``model.RIM_EDGE_DEPTH_SIGMA_MM``): an edge at either end keeps over 90 % of its
    estimate at a typical frame's σ of 0.3 mm."""
    rim_depth_boss: int = 1
    """Robust: 1 = the rims' edge depth is read off the DC boss's flat top as well as the J1772
    ring's, each top's estimate weighed by the σ its own fit gives with the depth's errors shared
    within ``depth_noise_cell_px`` (``rim_depth.face_offset``); that σ is also the one weighed
    against ``rim_depth_prior_sigma_mm``. 0 = the ring top's alone, its σ from its samples' spread."""
    rim_depth_by_cells: int = 1
    """Robust, with ``rim_depth_boss``: 1 = a flat top's edge depth is fitted once its valid depth
    samples fill more of the camera's independent cells (``depth_noise_cell_px``) than its fit
    has unknowns plus one (``rim_depth.MIN_CELLS``), however few they are: its own σ then says
    what they are worth, and the prior (``rim_depth_prior_sigma_mm``) weighs it. A dark frame's
    stereo depth survives on a few pixels by the lit pins, next to the holes, where the smear
    reads the face too deep; without the fit its distance stayed there. 0 = at least
    ``rim_depth.MIN_SAMPLES`` samples a top, as before it existed."""
    no_depth_edge_doubt: int = 1
    """Robust: 1 = on a frame without depth, the pose's covariance (its σ in the notes, the tracker's
    weights) carries the rims' edge-depth doubt along the socket's axis (``rim_depth_prior_sigma_mm``,
    ``fuse.with_edge_depth_doubt``): the circles fix the plane the rims' edges lie in, and where that
    is below the face no frame without depth can tell; 0 = PnP's centres' σ alone, as before it existed."""
    rim_depth_fit: int = 0
    """Robust, with ``weigh_centres``: 1 = where PnP has a DC pin's tip beside rims, the rims' edge
    depth is one of its unknowns, with the socket model's prior (``rim_depth_mm`` ±
    ``rim_depth_prior_sigma_mm``, a Gaussian term; ``pose.weighted_lm_fit_depth``): the pin sits
    4 mm deeper, and in a steep view the rims' plane moves against it by a parallax of tenths of a
    pixel per mm, as large as the centres' σ. The pins' tips are fitted beside them with their own
    tolerance (``model.DIMENSIONS``), on frames with depth only, and kept only where both depths are
    a socket's (``solve._socket_depths``). The rims' σ after the fit is then the one the face plane
    and the depth map's ring top weigh their distance against. 0 (the default) = the rims held at
    ``rim_depth_mm``: off, as the pins' parallax moved no orientation on steep views it was meant
    for (in lit frames PnP's DC centres are the bores' rims, not the pins) and lost all 8 on some of
    them."""

    sleeve_min_support: float = 0.5
    """Robust: ``min_edge_support`` for the sleeves (5-9) re-measured from a PnP pose on a crop
    that is not dark: a glare spot or the pin standing in the hole takes some of a 3-5 mm rim's
    rays, and the pose already says where the rest must be (0 = as every circle)."""

    edge_rms_relative: float = 2.0
    """Robust: in the looks from a PnP pose on a crop clear of its noise
    (CNR ≥ ``darkness.CLEAN_CNR``), a circle's RMS edge
    distance may reach this many times the median of the circles measured with it, when that
    is more than its own limit (``edge_max_rms_px``, ``large_rim_max_rms_px``): soft edges
    scatter every rim's points alike, and the pose already says where each rim must be (0 = the
    fixed limits alone)."""

    dark_smoothed_contrast: float = 6.0
    """Robust: a crop showing less noise than an 8-bit sensor keeps (a camera's denoising, a video
    encoder: ``darkness.NOISE_FLOOR``) and whose contrast is under this many gray levels is dark,
    measured against that floor, whatever its noise estimate reads: the encoder took the noise
    away, not the darkness (0 = the noise estimate as it reads). 6: ``DARK_CNR``
    times the few gray levels (about 3) of noise a sensor at a dark frame's gain shows before
    its camera smooths it; a dim lit crop spans 8 and more."""

    dark_rim_statistics: int = 1
    """Robust: 1 = the crop's contrast and noise read as its rims show them (``darkness``): the
    contrast off the face and its darker holes (a bright spot in the ring does not set it), the
    noise at the rims' scale (what a denoiser leaves as blotches); 0 = the 90-10 spread over the
    per-pixel noise."""
    dark_floor_by_cnr: int = 1
    """Robust: 1 = a crop smoothed below ``darkness.NOISE_FLOOR`` (``dark_smoothed_contrast``) is
    dark only when its CNR against that floor is under ``darkness.DARK_CNR``, like any other crop
    (a lit photograph through a denoiser shows a few gray levels of contrast and no noise);
    0 = every such crop dark."""

    sleeve_pin_check: int = 0
    """Robust: 1 = on a crop that is not dark, a sleeve's (5-9) edge fit smaller than its hole at the
    frame's scale by more than the hole's edge can sit inside it (its radius tolerance and its
    rounded rim, ``model.DIMENSIONS``) is its pin, not the hole, and is not used (``measure``).
    Off by default: on soft-edged frames (the real family) a medium sleeve's own edge is seen
    further inside than that (its blur), and the rule then drops a true hole."""
    narrow_look_until: int = 8
    """Robust: the last, narrow look from PnP's pose for the circles still missing is made, on a crop
    that is not dark, while fewer than this many centres are found (7: only for a frame with six
    or fewer; a dark crop keeps 7, ``measure.DARK_NARROW_UNTIL``)."""
    edge_rms_pose_false_alarm: float = 0.01
    """Robust: in the looks from PnP's pose, a circle's edge fit over its RMS limit is kept when its
    centre lies where the pose predicts it, tested at this false-alarm rate against the pose's
    own scatter and the fit's (``measure._where_the_pose_says``): soft, denoised or compressed
    edges scatter a small sleeve's points past any fixed limit, while a wrong edge moves its
    centre off the prediction (0 = the RMS limits alone)."""
    edge_both_polarities: int = 1
    """Robust: 1 = in the looks from PnP's pose on a crop that is not dark, a circle with no edge fit,
    or one whose size is off by the size gate (``edge_max_size_change``), is measured again with
    each edge polarity forced (``measure._other_polarity``): a stronger edge of the other sign
    near the rim (a sleeve's concentric pin, a glare spot, a lit chamfer) won the polarity vote;
    0 = the voted fit alone."""
    narrow_look_noise_threshold: int = 1
    """Robust: 1 = the narrow look from PnP's pose on a crop that is not dark takes an edge that
    clears the crop's gradient noise (``darkness.THRESHOLD_SIGMAS`` σ) when that is under
    ``edge_min_contrast`` (``measure._narrow_contrast``): a search a pixel or two wide round a rim
    the pose predicts needs no margin over faint structure; 0 = ``edge_min_contrast``."""
    sleeve_by_pin: int = 1
    """Robust: 1 = in the looks from PnP's pose on a crop that is not dark, a sleeve (5-9) whose only
    edge fit is smaller than a hole can be seen (its pin's glow) and centred where the pose puts the
    sleeve is placed by that pin (``measure._by_pin``), its σ holding where along the pin the glow is
    centred (``sigma.of_pin_edge``); 0 = such a fit is not used. It was off for a while: with the
    upper box alone it let a swapped-DC-bore pose 32° off be trusted (tests/test_one_box_trust.py,
    2611/109); the look from the other reading of a lone DC bore (``dc_swap_look``) now untrusts
    that pose with this on or off."""
    centre_sigma_correlated: int = 0
    """Robust, with ``weigh_centres``: 1 = every centre's σ times its frame's gain (``sigma.frame_gain``:
    the edge fits' points taken as correlated round the rim as far as their residuals show; PnP's
    weights, so its poses, unchanged); 0 = ``sigma.EDGE_GAIN`` for every fit. Off by default: it
    makes the centres' σ honest on soft real-looking and video frames (error/σ RMS 1.80 -> 1.37 and
    1.66 -> 1.04) but the residuals' correlation is as high on clean renders, where the σ was
    already honest (1.07 -> 0.67), and without depth the no-plane rules then untrust good poses."""
    spot_exclusion: int = 1
    """Robust: 1 = on a crop that is not dark, the circles still missing after the narrow looks from
    PnP's pose are measured again with the rays inside a bright spot in the J1772 ring not cast
    (``measure._spot``: a reflection or an indicator lamp, brighter than the face and its holes
    show; its flank outweighs a rim's 10-30 level edge on black plastic); 0 = not."""
    spot_clear_of_pins: int = 1
    """Robust, with ``spot_exclusion``: 1 = the spot is looked for everywhere in the ring but within a
    sleeve pin's glow (``measure._pin_glows``: the pin's tip at the pose, its radius, its depth's
    tolerance, a blur); 0 = but within a whole sleeve hole and a blur's width (a spot on a sleeve's
    rim, the one that takes that rim's edge, was then never looked for)."""
    spot_found_again: int = 1
    """Robust, with ``spot_exclusion``, on a frame without depth: 1 = after the looks from PnP's pose,
    the spot is looked for on every crop that is not dark, and a sleeve whose edge fit has its rim
    through the spot's core (``measure._through_spot``) holds in its centre's σ that the spot's
    flank, far steeper than a rim's 10-30 level step on black plastic, may have taken its edge on
    that side: its centre anywhere up to the core's radius r towards it, r/√6 per axis (a fit so
    pulled lies pixels off at the 0.15 px σ of its residuals, and with no face plane to check the
    tilt the pose follows it by degrees); then the pose is solved again. Not with depth: the face
    plane checks the tilt there, and the search would cost every lit frame; 0 = the spot is looked
    for only when circles are missing, and the sleeves it crosses keep their σ, as before it existed."""
    face_towards_camera: int = 1
    """Robust, trust: 1 = a pose that turns the socket's face away from the camera (its axis into the
    face pointing back at the camera: a face no camera could see) is untrusted; without depth such a
    pose can fit five centres within their σ (a planar pattern's mirrored and flipped readings);
    0 = not checked, as before it existed."""
    no_plane_rim_shape: int = 1
    """Robust, trust, with ``no_plane_false_alarm``: 1 = a pose no face plane checks is untrusted when
    the shapes of its large rims (the shroud, the DC bores), fitted freely to their edge points, and
    the ellipses the pose predicts for them differ beyond their σ at that rate (``robust.shape``):
    centres misread alike can fit a pose tens of degrees off, whose rims would look otherwise;
    0 = not checked, as before it existed."""
    plane_gate_bounded: int = 1
    """Robust, trust, with ``plane_disagreement_sigmas``, on a frame without a lower (DC) box: 1 = the gap
    allowed between the face plane's tilt and PnP's widens with their σ no further than
    ``max_plane_disagreement_deg`` plus that many of the plane's own σ (``trust._plane_disagreement_limit``):
    beyond it only PnP's σ widens the gate, which then passes any PnP tilt and vouches for nothing (with
    a lower box the detector placed the DC side); 0 = unbounded, as before it existed."""
    free_roll_false_alarm: float = 0.001
    """Robust, trust, without a lower (DC) box, on a crop whose pins are looked for as blobs: a pose is
    untrusted when the pins' glows, found in windows wide enough for a roll error of tens of degrees
    (``robust.roll``), turn it about the camera's axis beyond their σ at this false-alarm rate: with
    the upper box alone the DC side's fits are made where the pose's roll guess puts them, and a roll
    5-10° off fits them within their σ; 0 = not checked, as before it existed."""
    dark_dc_ring_sigma: int = 1
    """Robust, with ``weigh_centres``: 1 = on a dark crop, a DC pin's ring fitted on its edges (circle
    3, 4, or a DC bore's fit no larger than its pin's ring can be) holds, in its centre's σ, that the
    pin is lit from one side: its bright crescent's edge is the pin's rim on the lit side and the
    shadow's terminator on the other, so the fit's centre lies anywhere up to the ring's radius
    towards the light (``sigma.of_lit_ring``); 0 = its σ from its residuals and the crop's CNR alone."""
    dark_bore_glow: int = 1
    """Robust, with ``dark_dc_ring_sigma``: 1 = a DC bore's fit is told from its pin's ring by the
    pin's glow, not its bare rim: the pin's radius widened by the blur (twice the crop's smoothing,
    as ``measure`` clears a pin's glow), at the scale of the crop's depth where it has one (the
    sleeves' fits, the scale otherwise, shrink alike in the dark: about 0.7 of their rims on a
    smoothed dark crop); 0 = the bare pin's radius at the sleeves' and shroud's fits' scale."""
    dark_sleeve_glow: int = 1
    """Robust, with ``weigh_centres``, on a dark crop with depth: 1 = a sleeve's edge fit nearer its
    pin's glow than its rim (``dark_bore_glow``'s test, the sleeve's pin ``measure.SLEEVE_PIN_RADIUS_MM``)
    holds in its centre's σ that the pin is lit from one side: its glow's centre anywhere up to the
    pin's radius towards the light (``sigma.of_sleeve_glow``); 0 = its σ from its residuals and the
    crop's CNR alone, as before it existed."""
    no_plane_bore_pin: int = 1
    """Robust, trust, with ``no_plane_false_alarm``: 1 = a pose no face plane checks, resting on a DC
    bore whose own pin was fitted too, is untrusted when the two centres lie apart otherwise than the
    pose's parallax puts a rim and a pin tip of their depths (``trust._bore_pin_doubts``: their σ, the
    rim's and the tip's depth tolerances) at that false-alarm rate: one bore fitted 3.5 px off at a σ
    of 0.34 px tilted an eight-centre pose by 21° while its pin's fit lay on the truth; 0 = not
    checked, as before it existed."""
    no_plane_pin_mirror: int = 1
    """Robust, trust, with ``no_plane_false_alarm``: 1 = a pose no face plane checks, with a PnP centre
    placed by a DC pin whose bore was not found, is untrusted unless its other centres alone rule
    out IPPE's mirror at that rate (``robust.mirror``): a pin's tip lies deeper than the face, so its
    parallax decides the mirror, and a pin's ring fitted on the bore's shadow 8-10 px off decided it
    wrongly (53°) with nothing to check it; 0 = not checked, as before it existed."""
    look_from_fused: int = 1
    """Robust, with the depth map's face plane: 1 = on a crop that is not dark, the circles still
    missing are looked for again from the pose the face plane corrected, and PnP and the plane's
    fusion run again when one is found (``measure.look_from_fused``: PnP's tilt on centres that
    leave the socket's far side out is off by degrees); 0 = not."""
    mirror_by_plane: int = 0
    """Robust, with the depth map's face plane: 1 = where PnP's tilt lies beyond
    ``plane_disagreement_sigmas`` of the plane's on a crop that is not dark, IPPE's mirrored
    solution, refined on the same centres, is fused instead if its tilt lies within them
    (``fuse.fused``: a planar pattern's tilt is ambiguous in its sign, the face's depth is not);
    0 = PnP's branch stands. Off by default: it takes a trusted pose 5.6° off to 1.5° on a wide view
    of our own, but on the held-out set the one frame it changed came out further off than PnP's
    branch fused (its roll and distance are the mirror's, which the plane does not check). Measured
    again on four other sets of our own (608 frames): two frames change, one pose gained at 0.64°,
    one 1.60 -> 1.25° with a wrong correspondence made and the position 0.55 -> 0.79 mm."""
    outliers_at_fused_pose: int = 0
    """Robust, with the depth map's face plane: 1 = once the plane has fixed the tilt, the outlier
    rule of PnP (``outlier_factor``, ``outlier_min_px``, each centre in its own scatter) is applied
    again to the centres' residuals at the fused pose, and a centre standing out there is dropped
    and PnP and the fusion run again (``fuse.fused``): PnP alone tilts by degrees to half-fit a
    wrong centre, hiding it, and the plane then turns the pose back while the roll keeps the
    wrong centre's pull; 0 = only PnP's own test. Off by default: on four sets of our own it moved the
    rotation RMS 0.531 -> 0.526, 0.544 -> 0.537, 0.847 -> 0.826 and 0.734 -> 0.742 deg (position RMS
    better on all four; a wide real view 1.60 -> 0.25 deg), but dropped right centres on two lit
    frames of the tuning set (all 8 77.1 -> 76.0 %) and trusted one dark frame with wrong centres."""
    lit_rims_by_step: int = 1
    """Robust, with ``faint_rims``: 1 = on a frame with depth, on a crop clear of its noise
    (``darkness.CLEAN_CNR``; not dim, dark nor smoothed), the shroud or a sleeve whose PnP centre
    no fit gives after the looks from PnP's pose is placed by its step integrated along the
    ellipse the pose predicts, as a dark crop's rims are (``measure.rims_by_step``: soft edges on
    black plastic leave the shroud a dozen edge points the sleeves' wells pull off, and a small
    sleeve too few edges over the threshold); 0 = not."""
    dim_rims_by_step: int = 1
    """Robust, with ``lit_rims_by_step``: 1 = on a dim crop too (lit, its contrast 2-6 noise σ), its
    step held to the noise at the rims' scale (``darkness.rim_scale_noise``), under the same
    ``faint_false_alarm``; 0 = only on a crop clear of its noise, as before it existed."""
    tilt_fits: int = 3
    """Robust: how many times the boxes' shortcut, with both boxes, fits the face plane for the tilt
    its first look is predicted with, each time sampled where the tilt so far puts the face, while
    the tilt still moves more than ``tilt.TILT_SETTLED_DEG`` (``tilt.tilted_box_pose``); beyond
    them, up to three, only while the tilt moved the J1772 ring's top off its samples
    (``tilt.ring_top_missed``). 1: the plane sampled where the frontal guess puts the face, and again
    only for a face so steep that the guess missed the ring's top. That look only places the
    pattern for PnP, which every circle is then measured again from, and it searches each rim over
    1.5 px and a fifth of its minor semi-axis either side: a tilt a degree or two off moves the rims
    by a fraction of a pixel there. 3: sampled again whenever the tilt moved, as the upper box
    alone still is (its roll and scale are rougher guesses, ``robust._tilt_fits``) and the pose
    from two centres and the plane (``tilt.plane_pose``: there the plane is the pose's tilt itself).
    3 is the default: on steep, far views (250–600 mm, ±22°) the one fit's first look, a degree or
    two off, placed the sleeves a circle over on one lit frame (trusted 4.9° off) and moved the
    pose of others, for about 4 % of a frame's CPU."""

    extra: Mapping[str, Any] = field(default_factory=dict)
    """Free-form, for experiments; stored with the recording like every other field."""

    def __post_init__(self) -> None:
        problems = list(_problems(self))
        if problems:
            raise ValueError("invalid parameters: " + "; ".join(problems))

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["extra"] = dict(self.extra)
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Params:
        if not isinstance(d, Mapping):
            raise ValueError(f"parameters must be a JSON object of name: value, got {type(d).__name__}")
        names = {f.name for f in fields(cls)}
        unknown = sorted(str(k) for k in set(d) - names)
        if unknown:
            raise ValueError(f"unknown parameter(s): {', '.join(unknown)}")
        return cls(**{k: _coerce(k, v) for k, v in d.items()})

    @classmethod
    def from_json(cls, text: str) -> Params:
        try:
            return cls.from_dict(json.loads(text))
        except RecursionError:
            raise ValueError("parameters: JSON nested too deep") from None

    @classmethod
    def from_recorded(cls, text: str) -> Params:
        """A recording's parameters: those it does not name (it predates them) as they were
        before they existed (``BEFORE_THEY_EXISTED``), so an old recording replays exactly."""
        try:
            d = json.loads(text)
        except RecursionError:
            raise ValueError("parameters: JSON nested too deep") from None
        if isinstance(d, Mapping):
            d = {**{k: v for k, v in BEFORE_THEY_EXISTED.items() if k not in d}, **d}
        return cls.from_dict(d)

    def replace(self, **changes: Any) -> Params:
        return dataclasses.replace(self, **{k: _coerce(k, v) for k, v in changes.items()})

    def with_overrides(self, assignments: Iterable[str]) -> Params:
        """Apply ``name=value`` strings as given to ``--set``."""
        changes: dict[str, Any] = {}
        for a in assignments:
            if "=" not in a:
                raise ValueError(f"--set expects name=value, got {a!r}")
            k, v = (s.strip() for s in a.split("=", 1))
            changes[k] = v
        return self.replace(**changes)


def field_names() -> list[str]:
    return [f.name for f in fields(Params) if f.name != "extra"]


def _coerce(name: str, value: Any) -> Any:
    """Turn a string from the command line (or a JSON number) into the field's type."""
    types = {f.name: f.type for f in fields(Params)}
    if name not in types:
        raise ValueError(f"unknown parameter {name!r}; known: {', '.join(field_names())}")
    t = str(types[name])
    try:
        if name == "extra":
            return dict(json.loads(value) if isinstance(value, str) else value)
        if isinstance(value, (bool, list, dict)) or value is None:
            raise TypeError  # JSON's true, [..], {..}, null are no parameter's value
        if t == "int":
            f = float(value)
            if not abs(f) <= MAX_MAGNITUDE or f != int(f):
                raise ValueError
            return int(f)
        if t == "float":
            f = float(value)
            if not math.isfinite(f):
                raise ValueError
            return f
        return str(value)
    except (TypeError, ValueError, OverflowError, RecursionError):
        what = {"float": "float (finite)", "int": f"int (within ±{MAX_MAGNITUDE:g})"}.get(t, t)
        raise ValueError(f"parameter {name} must be {what}, got {_short(value)}") from None


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


MAX_MAGNITUDE = 1e6
"""No parameter is meaningful beyond this (kernel sizes, thresholds, pixels, mm): a larger value
from a stranger's file or a typo only buys an overflow or an hour-long filter downstream."""


def _problems(p: Params) -> Iterable[str]:
    for f in fields(p):
        v = getattr(p, f.name)
        if str(f.type) in ("int", "float") and (isinstance(v, bool) or not isinstance(v, (int, float))):
            yield f"{f.name} must be {f.type}, got {type(v).__name__}"
            return
        if str(f.type) == "float" and not math.isfinite(v):
            yield f"{f.name} must be finite, got {v}"
        elif str(f.type) in ("int", "float") and abs(v) > MAX_MAGNITUDE:
            yield f"{f.name} must be within ±{MAX_MAGNITUDE:g}, got {v}"
    if p.method not in METHODS:
        yield f"method must be one of {', '.join(METHODS)}, got {p.method!r}"
    if p.median_ksize < 3 or p.median_ksize % 2 == 0:
        yield f"median_ksize must be odd and >= 3, got {p.median_ksize}"
    if not p.gamma > 0:
        yield f"gamma must be > 0, got {p.gamma}"
    if p.block_size < 3 or p.block_size % 2 == 0:
        yield f"block_size must be odd and >= 3, got {p.block_size}"
    if p.canny_low < 0 or p.canny_high < 0:
        yield f"Canny thresholds must be >= 0, got {p.canny_low}, {p.canny_high}"
    if p.canny_low > p.canny_high:
        yield f"canny_low must not exceed canny_high, got {p.canny_low} > {p.canny_high}"
    if p.canny_aperture not in (3, 5, 7):
        yield f"canny_aperture must be 3, 5 or 7, got {p.canny_aperture}"
    if p.min_contour_points < 5:
        yield f"min_contour_points must be >= 5 (a conic has 5 degrees of freedom), got {p.min_contour_points}"
    if not p.max_residual > 0:
        yield f"max_residual must be > 0, got {p.max_residual}"
    for name in ("axis_ratio_tol", "size_tol", "one_rect_min_fraction"):
        v = getattr(p, name)
        if not 0 <= v < 1:
            yield f"{name} must be in [0, 1), got {v}"
    for name in ("one_rect_medium_ratio", "one_rect_xlarge_ratio"):
        if not getattr(p, name) > 0:
            yield f"{name} must be > 0, got {getattr(p, name)}"
    if not 4 <= p.min_points <= 8:
        yield f"min_points must be between 4 and 8, got {p.min_points}"
    for name in ("candidate_max_edge_rms", "match_tol", "max_reprojection_px", "candidate_axis_ratio"):
        if not getattr(p, name) > 0:
            yield f"{name} must be > 0, got {getattr(p, name)}"
    if p.candidate_min_points < 5:
        yield f"candidate_min_points must be >= 5, got {p.candidate_min_points}"
    if p.candidate_axis_ratio < 1:
        yield f"candidate_axis_ratio must be >= 1, got {p.candidate_axis_ratio}"
    if not (-20 <= p.rim_depth_mm <= 20 and -20 <= p.pin_depth_mm <= 20):
        yield "rim_depth_mm and pin_depth_mm must be within ±20 mm"
    if not 1 <= p.depth_noise_cell_px <= 64:
        yield "depth_noise_cell_px must be within 1..64"
    if not 0 <= p.depth_plane_corr_px <= 64:
        yield "depth_plane_corr_px must be within 0..64"
    if not 0 <= p.depth_plane_window_px <= 64:
        yield f"depth_plane_window_px must be within 0..64, got {p.depth_plane_window_px}"
    if not 0 <= p.face_textureless_bias_mm <= 20:
        yield f"face_textureless_bias_mm must be within 0..20, got {p.face_textureless_bias_mm}"
    if p.depth_plane_sigma_floor_deg < 0 or p.max_plane_disagreement_deg < 0 or p.depth_plane_sigma_mm < 0:
        yield "depth_plane_sigma_floor_deg and max_plane_disagreement_deg must be >= 0"
    if not (p.track_process_mm > 0 and p.track_process_deg > 0):
        yield "track_process_mm and track_process_deg must be > 0"
    if not (0 <= p.track_still_process_mm <= 100 and 0 < p.track_still_process_deg <= 90):
        yield "track_still_process_mm must be within 0..100 and track_still_process_deg within (0, 90]"
    if not 0 <= p.track_restart_after <= 10:
        yield f"track_restart_after must be within 0..10, got {p.track_restart_after}"
    for name in ("refine_edges", "correct_centres", "fuse_depth_plane", "rim_depth_from_depth", "dark_adapt",
                 "dark_pins", "faint_rims", "stack_still_by_mean", "weigh_centres", "depth_plane_flange", "track",
                 "rectify", "stack_still_by_source", "stack_still_robust", "stack_by_crop", "stack_moved_by_corners",
                 "faint_scale_from_run", "faint_widen", "faint_exact_noise", "dark_pins_plane_pose",
                 "stack_hold_unseen", "stack_confirm_move", "faint_confirm_in_run",
                 "track_skip_candidates", "boxes_first", "sleeve_pin_check", "depth_plane_distance_from_fit",
                 "depth_plane_cell_dof", "depth_plane_keeps_roll", "weigh_prediction_centres",
                 "outlier_leverage_alike", "noisy_needs_face_plane",
                 "gated_distance_needs_ring", "rim_depth_boss", "dark_rim_statistics",
                 "dark_floor_by_cnr", "noisy_at_rim_scale", "rival_looks", "no_plane_edge_depth", "rim_depth_by_cells",
                 "no_depth_edge_doubt", "sleeve_by_pin", "centre_sigma_correlated", "spot_exclusion",
                 "dc_swap_look", "failed_solve_restores", "rim_depth_fit",
                 "first_look_unsolvable", "no_plane_correlated_sigma", "spot_clear_of_pins",
                 "look_from_fused", "dark_dc_ring_sigma", "mirror_by_plane",
                 "lit_rims_by_step", "spot_found_again",
                 "face_towards_camera", "faint_arc_sigma", "outliers_at_fused_pose", "dark_bore_glow",
                 "dark_sleeve_glow", "no_plane_bore_pin", "no_plane_rim_shape", "plane_gate_bounded",
                 "no_plane_pin_mirror", "dim_rims_by_step", "stack_depth", "upper_box_rivals",
                 "prior_own_look"):
        if getattr(p, name) not in (0, 1):
            yield f"{name} must be 0 or 1, got {getattr(p, name)}"
    if not 0 <= p.depth_smoothing_px <= 20:
        yield f"depth_smoothing_px must be within 0..20, got {p.depth_smoothing_px}"
    if not 0 < p.min_edge_support <= 1:
        yield f"min_edge_support must be in (0, 1], got {p.min_edge_support}"
    if not 0 <= p.pnp_sigma_floor_px <= 5:
        yield f"pnp_sigma_floor_px must be within 0..5, got {p.pnp_sigma_floor_px}"
    if not 0 <= p.sleeve_min_support <= 1:
        yield f"sleeve_min_support must be in [0, 1], got {p.sleeve_min_support}"
    if not 0 <= p.shroud_min_support <= 1 or p.large_rim_max_rms_px < 0:
        yield "shroud_min_support must be in [0, 1] and large_rim_max_rms_px >= 0 (0: as every circle)"
    for name in ("edge_min_contrast", "edge_min_contrast_last_look", "edge_max_rms_px", "plane_pose_tol_mm",
                 "depth_distance_gate_sigma", "stack_still_px", "dark_pin_sigmas", "faint_rim_sigmas"):
        if not getattr(p, name) > 0:
            yield f"{name} must be > 0, got {getattr(p, name)}"
    for name in ("rim_depth_prior_sigma_mm", "outlier_min_px", "max_depth_disagreement_mm", "max_rotation_sigma_deg",
                 "max_position_sigma_mm",
                 "plane_disagreement_sigmas", "edge_rms_relative", "dark_smoothed_contrast", "stack_still_image_px"):
        if getattr(p, name) < 0:
            yield f"{name} must be >= 0, got {getattr(p, name)}"
    if not 0 <= p.faint_false_alarm < 0.5:
        yield f"faint_false_alarm must be in [0, 0.5), got {p.faint_false_alarm}"
    if not 0 <= p.outlier_false_alarm < 0.5:
        yield f"outlier_false_alarm must be in [0, 0.5), got {p.outlier_false_alarm}"
    if not 0 <= p.dark_pin_false_alarm < 0.5:
        yield f"dark_pin_false_alarm must be in [0, 0.5), got {p.dark_pin_false_alarm}"
    if not 4 <= p.narrow_look_until <= 8:
        yield f"narrow_look_until must be within 4..8, got {p.narrow_look_until}"
    if not 1 <= p.tilt_fits <= 3:
        yield f"tilt_fits must be within 1..3, got {p.tilt_fits}"
    if not 0 <= p.edge_rms_pose_false_alarm < 1:
        yield f"edge_rms_pose_false_alarm must be in [0, 1), got {p.edge_rms_pose_false_alarm}"
    for name in ("edge_rays", "edge_rays_first_look"):
        if not 8 <= getattr(p, name) <= 720:
            yield f"{name} must be within 8..720, got {getattr(p, name)}"
    for name in ("edge_max_size_change", "pair_size_tol"):
        if not 0 < getattr(p, name) < 1:
            yield f"{name} must be in (0, 1), got {getattr(p, name)}"
    if not p.outlier_factor > 1:
        yield f"outlier_factor must be > 1, got {p.outlier_factor}"
    if not 0 <= p.max_outliers <= 4:
        yield f"max_outliers must be within 0..4, got {p.max_outliers}"
    if not 0 <= p.no_plane_false_alarm < 1:
        yield f"no_plane_false_alarm must be in [0, 1), got {p.no_plane_false_alarm}"
    if not 0 <= p.plane_fit_false_alarm < 1:
        yield f"plane_fit_false_alarm must be in [0, 1), got {p.plane_fit_false_alarm}"
    if not 0 <= p.free_roll_false_alarm < 1:
        yield f"free_roll_false_alarm must be in [0, 1), got {p.free_roll_false_alarm}"
    if not 0 <= p.no_plane_sigma_chamfer <= 2:
        yield f"no_plane_sigma_chamfer must be within 0..2, got {p.no_plane_sigma_chamfer}"
    if not 0 <= p.centre_sigma_chamfer <= 2:
        yield f"centre_sigma_chamfer must be within 0..2, got {p.centre_sigma_chamfer}"
    if not 4 <= p.min_points_without_depth <= 8:
        yield f"min_points_without_depth must be between 4 and 8, got {p.min_points_without_depth}"
    if not 1 <= p.stack_frames <= 64:
        yield f"stack_frames must be within 1..64, got {p.stack_frames}"
    if not -20 <= p.sleeve_pin_depth_mm <= 20:
        yield "sleeve_pin_depth_mm must be within ±20 mm"
    if p.min_ambiguity_ratio < 1:
        yield f"min_ambiguity_ratio must be >= 1, got {p.min_ambiguity_ratio}"
