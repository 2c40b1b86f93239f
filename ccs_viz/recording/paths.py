"""The one tree of Rerun entity paths, used by the logging, the blueprint and the reader.

Overlays live under the image they annotate, so a view rooted at an image shows its
annotations and nothing else. Two coordinate systems appear:

* ``camera/image/**``: full-image pixels (u right, v down) of the left camera.
* ``crop/**``: pixels of the crop the pipeline processed (full-image minus the crop's
  top-left corner); the overlays on the gray crop are the pipeline's own geometry.
* ``world/**``: the 3-D view, the left camera frame in **metres** (x right, y down,
  z forward: RDF). The socket sits under ``world/socket`` with its PnP pose.

``raw/**`` holds exactly what a replay needs to rebuild each Frame where the pipeline reads
it; ``camera/image/context`` is the whole image (a JPEG, half size) for the views and the replay's context.
"""

from __future__ import annotations

from ccs_pose.trace import STAGE_IMAGES

# --- the left image and what annotates it (full-image pixels) -----------------------------
IMAGE = "camera/image"
"""The left image's 2-D space: its overlays and its context image (``CONTEXT``). The recordings
before held the image itself here: a JPEG of the whole frame (format 2: BGR uint8, lossless, the raw input too)."""
RECTS = "camera/image/rects"
"""Detector rectangles (upper J1772, lower DC)."""
IMAGE_ELLIPSES = "camera/image/ellipses"
"""Accepted, classified ellipses, labelled with their circle id."""
IMAGE_REPROJECTED = "camera/image/reprojected"
"""The socket model's PnP centres reprojected with the estimated pose."""
CONTEXT = "camera/image/context"
"""The whole image for the views, a JPEG at 1/``log.CONTEXT_SCALES`` resolution under a
``Transform3D`` scale that places it in full-image pixels (every overlay stays in those); the
recordings before held it at full resolution on ``camera/image`` itself (the reader takes either)."""
IMAGE_DEPTH_SAMPLES = "camera/image/depth_samples"
"""Where the face plane read the depth: on the face, on the flange, and what its fit trimmed."""
DEPTH_VIEW = "camera/depth"
"""Depth for viewing: quarter resolution, uint16 mm. The exact depth is in ``raw/frame``."""

# --- the crop: six stage images and the fitting overlays (crop pixels) --------------------
STAGES: dict[str, str] = {name: f"crop/{name}" for name in STAGE_IMAGES}
"""crop/gray, crop/median, crop/equalized, crop/gamma, crop/threshold, crop/canny."""
OVERLAY = STAGES["gray"]
"""The image the ellipse overlay is drawn on."""
CONTOURS = f"{OVERLAY}/contours"
ACCEPTED = f"{OVERLAY}/ellipses/accepted"
REJECTED = f"{OVERLAY}/ellipses/rejected"
SUBRECTS = f"{OVERLAY}/subrects"
CENTRES = f"{OVERLAY}/centres"
"""The image points PnP was given (detected centres), labelled with the centre index."""
REPROJECTED = f"{OVERLAY}/reprojected"

# --- 3-D, camera frame, metres ------------------------------------------------------------
WORLD = "world"
CAMERA = "world/camera"
"""Pinhole of the left camera (the frustum)."""
POINTS = "world/points"
"""Depth back-projected around the socket, voxel down-sampled."""
SOCKET = "world/socket"
"""Transform3D socket -> camera from PnP, with TransformAxes3D."""
SOCKET_MODEL = "world/socket/model"
"""The ten circles in the socket frame (static)."""
TRUTH = "world/truth"
"""Ground-truth pose of a simulated frame (absent for real cameras)."""
TRUTH_MODEL = "world/truth/model"

TRACK = "world/track"
"""The tracker's smoothed pose (Transform3D + axes): live and replay with ``track`` on."""
OTHER = "world/other"
"""The pose of the second method (``--also thesis``), to see both methods on one recording."""
OTHER_MODEL = "world/other/model"
IMAGE_OTHER = "camera/image/other"
"""The second method's classified ellipses and centres on the left image."""

# --- time series --------------------------------------------------------------------------
POSITION = {k: f"series/position_mm/{k}" for k in ("x", "y", "z")}
"""Robot (xArm TCP) frame position, mm."""
ROTATION = {k: f"series/rotation_deg/{k}" for k in ("roll", "pitch", "yaw")}
"""Robot frame angles, degrees."""
TRACKED = {k: f"series/tracked/{k}" for k in ("x", "y", "z", "roll", "pitch", "yaw")}
"""The tracker's smoothed pose, robot frame (mm, degrees)."""
TRACK_SIGMA = {k: f"series/tracked/sigma_{k}" for k in ("x", "y", "z")}
"""Its 1-σ uncertainty, mm."""
OTHER_SERIES = {k: f"series/other/{k}" for k in ("x", "y", "z", "roll", "pitch", "yaw", "centres")}
"""The second method's pose (robot frame) and centres found."""
CENTRES_FOUND = "series/quality/centres"
REPROJECTION = "series/quality/reprojection_px"
LOG_DROPPED = "series/quality/log_dropped"
"""Frames dropped from the log so far (the writer fell behind; the pipeline ran them): 0 when none."""
STAGE_MS = "series/stage_ms"
"""The pipeline stages' milliseconds: one series per ``STAGE_SERIES`` name on this entity (the recordings
before: one entity per stage, ``series/stage_ms/<stage>``, plus ``total``)."""


STAGE_SERIES = ("preprocess", "tilt", "predict", "darkness", "edges", "contours", "fit", "classify", "faint",
                "pins", "pnp", "fuse", "rim_depth", "trust", "total")
"""The stages timed (``Trace.timings_ms``) and their total, in the order a frame meets them: one
series each on ``STAGE_MS`` (one ``Scalars`` row a frame, NaN where a stage did not run). A stage
not named here gets an entity of its own (``stage_ms``), as every stage did in the recordings before."""


def stage_ms(stage: str) -> str:
    return f"{STAGE_MS}/{stage}"


# --- text ---------------------------------------------------------------------------------
STATUS_LOG = "log/status"
"""One TextLog line per frame: status and reason."""
RESULT = "results/frame"
"""The frame's ``Trace.to_result()`` as JSON (what ``compare`` reads)."""
RESULT_OTHER = "results/other"
"""The second method's result, same contract."""
NOTES = "results/notes"
"""The method's own account of the frame (``Trace.notes`` as JSON): the pattern match, each
circle's edge measurement, dropped outliers, the face plane and how far it moved the pose."""

# --- raw inputs (with IMAGE) --------------------------------------------------------------
RAW_IMAGE = IMAGE
"""Where the recordings before held the context JPEG (format 3) or the whole image (format 2); a
reader hands on ``CONTEXT``'s rows under this name."""
RAW_FRAME = "raw/frame"
"""Everything a replay needs of a frame, in one row per frame, so it reaches the file in one piece:
``meta`` (name, source index, timestamp, capture time, size, the regions kept exactly
``image_region``/``depth_region``, ``depth_step_mm``, the tracker's state before the frame,
ground truth: JSON), ``calibration`` and ``rects`` (JSON), ``image_bgr`` (the image region; ``image_png`` before) and
``depth_zlib`` with ``depth_encoding`` (the depth region, ``log.encode_depth``). Format 2 held
the whole depth as planes ``depth_plane0..`` with ``depth_width``, ``depth_height``."""
RAW_DROPPED = "raw/dropped"
"""``seqs``: the frames the live loop ran but did not log (the writer was behind), at the next
logged frame; a replay skips them instead of waiting for a frame that never comes."""
DEPTH_ENCODING = "float32-halves"
"""How format 2 stored the depth: its low and its high 16 bits as two uint16 planes."""
DEPTH_PLANES = {"float32-halves": 2, "float32-byte-planes": 4}
"""Format 2's depth encodings, with their plane counts (four byte planes: older recordings)."""

APPLICATION_ID = "ccs-viz"
"""The Rerun application id of every session recording (a reader refuses others)."""
PROPERTY = "ccs_viz"
"""Recording property (entity ``/__properties/ccs_viz``) carrying marker, version, Params."""
END_PROPERTY = "ccs_viz_end"
"""Recording property written when a session closes its file: Rerun's file sink writes no
footer (``sinks.WRITE_FOOTER``), so a file cut between two messages would read as whole without it."""
MARKER = "ccs-viz recording"
FORMAT_VERSION = 3
"""Bumped when the raw-input layout changes, so an old reader refuses a newer file. Format 3:
``camera/image`` is a JPEG for the views, ``raw/frame`` holds the image and the depth exactly
(PNG) over the regions in its ``meta`` (``image_region``, ``depth_region``)."""
READ_FORMATS = (2, 3)
"""Formats replay reads: 2 is the whole frame, lossless (``camera/image`` an rr.Image, the depth
as arrow planes), the format of the recordings made before format 3."""
