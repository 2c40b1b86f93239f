"""Temporal averaging of the crop while the socket stands still (live).

A dark crop's rims sink into the sensor's noise; N frames of a socket that does not move
average it down by √N, so circles too faint for one frame stand out of the mean of eight.
A robot that holds the camera in front of the socket, or a car parked under a wall box,
gives such frames.

The stack is derived from what the pipeline itself read: after each frame, the ``Stacker``
keeps that frame's gray crop (``Trace.images['gray']``, from pixels a recording holds) while
the circles it found stand where the stack's first frame found them (``still_px``, median
over the circles both found: a slow drift ends the stack too); a frame whose circles moved,
or that found too few, starts it again. Once the socket has stood still over two frames,
the next frame's robust run averages its own crop with the stack (``Scene.gray``), where the
crops overlap (a frame in which the socket starts to move is averaged once: its circles then
end the stack). Only a dim crop (its own contrast under ``darkness.CLEAN_CNR`` noise σ) has its
gray stacked: a clean one gains nothing from it.

The depth is another matter: a lit crop's circles are sharp, but its face plane, which sets the
pose's tilt (PnP alone tilts by degrees), carries the depth camera's frame-to-frame noise, and a
still socket's tilt then scatters by some 0.4° frame to frame. So with ``Params.stack_depth``
every frame the same tests call still, lit or dim, also keeps its depth map where its pipeline can
read it (``member_depth``: ``reach.read_region``, which a recording holds exactly), and the next
frame's face plane is fitted on the mean of those maps and its own, per pixel over their valid
samples (``with_mean_depth``, made where the robust run starts); only dim members' gray is
averaged. The plane's σ comes from the mean's own residuals, so it falls only where the noise did:
a depth noise that repeats on a static scene gives a mean as noisy as one frame and claims no gain.

What ends a still run must be the socket moving, not how its circles were measured: in the
dark a sleeve is found on its rim's edge in one frame and by its pin's blob in the next, each
with its own offset of a pixel or two, and now and then a blob lands on a glint. So each circle
is held to the run's mean of the centres measured the same way (``by_source``), a circle the
others' motion does not explain is left out (``robust``), and a frame whose crop jumped by more
than a DC bore's radius (the boxes say the socket moved) runs alone (``Stack.moved``) rather
than finding the socket where the stack still shows it.

Nor must a frame that cannot tell end the run: in the dark a frame alone, or one averaged with a
stack of two, often finds too few circles to test, and a run that started over on each such frame
stayed a run of frames alone. So such a frame, its crop where the stack's newest stood, joins the
stack untested (``hold_unseen``), and so does the first frame whose circles alone seem to move
(``confirm_move``: its sleeves found together a pixel or two off), for the next frame to test: a
socket that moved fails that test too and ends the run one frame later, and no more than
``MAX_UNSEEN`` untested frames join in a row.

Those circles are measured on the stacked crop, though, so they lag with the stack: a socket
drifting 0.4 px a frame reads as about 0.1 px a frame, and a robot's approach, whose every frame
moves, was averaged in. So each frame's own crop is also held to the mean of the stack's crops
(``image_motion``: their pixels, read as a shift, scale and roll; ``Params.stack_still_image_px``):
a frame they say moved runs alone (``Stack.moved_in_image``, asked by the pipeline before it
averages) and starts the run again (``Stacker.after``, which reads the same motion).

A replay runs the same frames through the same loop, so it builds the same stack and gets
the same results. A frame the live log dropped is missing from the replay: live drops the
stack with it, and a replay drops it at the gap, so both run the next frame alone. A clip
that starts while a stack was held gets it from the recording: each frame records the stack
it runs with (``Stacker.state``: its members' offsets and crops, the still run's reference
centres, a few hundred bytes), the clip carries the members' raw inputs as lead-in frames,
and the replay rebuilds the stack from them (``Stacker.restore``) before its first frame.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from .darkness import CLEAN_CNR, crop_contrast, noise_sigma
from .frame import valid_depth, with_fields
from .image_motion import Motion, image_motion
from .stats import median
from .trace import Trace

MIN_COMMON = 3
"""Circles two frames must both have found to tell whether the socket stood still."""
SHIFT_SIGMAS = 2.45
"""The fitted motion's noise allowance, in its σ: a 2-D Gaussian stays within 2.45 σ 19 times in 20."""
Key = int | str
"""A mean centre's key: the circle's id, or ``"cid:source"`` (``Stacker.by_source``)."""
FAINT_SOURCE = "faint"
"""``EllipseFit.source`` of a large rim found by integration along its ellipse (``robust.faint.SOURCE``)."""
MIN_STILL = 2
"""Frames the socket must have stood still over before the next is averaged with them: one
frame alone says nothing of whether the socket moves."""
MAX_UNSEEN = MIN_STILL
"""Frames in a row that found too few circles to tell whether the socket moved which a still run
takes in (``Stacker.hold_unseen``): no more than a run needs to start, so a socket that slowly
drifted while its frames showed nothing is averaged in for no longer than a fresh run would take
to find it again."""


@dataclass(frozen=True)
class Stack:
    """Earlier frames' gray crops of a still socket, each with its crop's top-left corner (full-image px)."""

    crops: tuple[tuple[int, int, np.ndarray], ...]
    rims: tuple[tuple[int, float, float, int], ...] = ()
    """The large rims the still run found by integration along their ellipses (``robust/faint.py``):
    (circle, mean major semi-axis px, the σ its finds claimed px, finds), for the next frame's
    search to look at the scale the run saw them at (``Params.faint_scale_from_run``)."""
    image_px: float = 0.0
    """The most the frame's own pixels may say the socket moved from the stack's mean for the frame
    to be averaged with the stack
    (``Params.stack_still_image_px``: ``image_motion``); 0 = not asked."""
    depths: tuple[tuple[int, int, np.ndarray, np.ndarray] | None, ...] = ()
    """Each member's depth map where its own frame's pipeline can read it (``member_depth``: top-left
    corner, full-image px, and the window's ``depth_sums``), aligned with ``crops`` (None: that frame
    had no depth);
    () when the stack keeps no depth (``Params.stack_depth`` off)."""
    dim: tuple[bool, ...] = ()
    """Whether each member's crop was dim (``_dim``), aligned with ``crops``: only those are averaged
    into the gray; () = every member is (without ``depths`` only dim crops are held)."""
    _motions: dict = field(default_factory=dict, compare=False, repr=False)
    """``motion`` once read for a crop (the pipeline asks first, the stacker after it)."""

    def __len__(self) -> int:
        return len(self.crops)

    def moved(self, x0: int, y0: int, width: int, height: int, radius_px: float, corners: bool = False) -> bool:
        """Whether the crop at (x0, y0) of this size is centred farther than ``radius_px`` (a DC bore's
        radius at the crop's depth) from the stack's newest crop: the boxes of a still socket wander by
        a few px, and a rim averaged with crops in which it stood a radius away no longer meets itself.
        Such a frame, averaged with where the socket stood, would find it there.

        corners: a corner of the crop farther than that from the newest crop's is a move too
        (``Params.stack_moved_by_corners``): a socket that came nearer or went farther keeps its
        crop's centre where it was but grows or shrinks it, and its rims with it."""
        if not self.crops:
            return False
        cx, cy, g = self.crops[-1]
        du = (x0 + 0.5 * width) - (cx + 0.5 * g.shape[1])
        dv = (y0 + 0.5 * height) - (cy + 0.5 * g.shape[0])
        if corners:
            dw, dh = 0.5 * (width - g.shape[1]), 0.5 * (height - g.shape[0])
            return bool(max(math.hypot(du + a, dv + b) for a in (-dw, dw) for b in (-dh, dh)) > radius_px)
        return bool(math.hypot(du, dv) > radius_px)

    def motion(self, gray: np.ndarray, x0: int, y0: int) -> Motion | None:
        """How far the socket moved from the stacked crops' mean to the crop ``gray`` at (x0, y0), as
        their pixels read it (``image_motion``), read once a crop; None when they cannot tell."""
        key = (x0, y0, gray.shape[:2])
        if key not in self._motions:
            self._motions[key] = image_motion(self.crops, gray, x0, y0)
        return self._motions[key]

    def moved_in_image(self, gray: np.ndarray, x0: int, y0: int) -> bool:
        """Whether the frame's own pixels say the socket moved by more than ``image_px`` since the
        stack's frames (False when not asked or they cannot tell): such a frame is run alone and
        starts a new still run."""
        if self.image_px <= 0 or not self.crops:
            return False
        m = self.motion(gray, x0, y0)
        return m is not None and m.beyond(self.image_px)

    def average(self, gray: np.ndarray, x0: int, y0: int) -> np.ndarray:
        """The crop ``gray`` (top-left at x0, y0) averaged, pixel by pixel, with every stacked dim crop
        that covers the pixel (float32; a pixel no earlier crop covers keeps its own value). A stack
        held for its depth alone (every member lit, ``dim``) leaves the crop as it is."""
        crops = [c for i, c in enumerate(self.crops) if not self.dim or self.dim[i]]
        if not crops:
            return gray
        total = gray.astype(np.float32)
        count = np.ones(gray.shape[:2], np.float32)
        h, w = gray.shape[:2]
        for cx, cy, g in crops:
            # the overlap, in the current crop's coordinates
            u1, v1 = max(0, cx - x0), max(0, cy - y0)
            u2, v2 = min(w, cx - x0 + g.shape[1]), min(h, cy - y0 + g.shape[0])
            if u2 <= u1 or v2 <= v1:
                continue
            total[v1:v2, u1:u2] += g[v1 + y0 - cy:v2 + y0 - cy, u1 + x0 - cx:u2 + x0 - cx]
            count[v1:v2, u1:u2] += 1.0
        return total / count

    def mean_depth(self, depth: np.ndarray, window: tuple[int, int, int, int],
                   cell_px: int = 24) -> tuple[np.ndarray, int]:
        """``depth`` (the frame's own map, left as it is) with the pixels of ``window`` (x1, y1, x2,
        y2) replaced by their mean over the frame and every member whose depth covers them and stands
        where the frame's does (``depth_moved``, its noise counted over ``cell_px`` cells), valid
        samples only (``frame.valid_depth``; NaN where none is), and the most frames a pixel averages.
        Outside the window the frame's own depth stays. The sums run in the members' order, so a
        replay that holds the same members gets the same map bit for bit."""
        x1, y1, x2, y2 = window
        own = np.asarray(depth[y1:y2, x1:x2])  # a watched map (``reach``) notes the read
        total, count = depth_sums(own)
        for member in self.depths:
            if member is None:
                continue
            mx, my, values, valid = member
            u1, v1 = max(x1, mx), max(y1, my)
            u2, v2 = min(x2, mx + values.shape[1]), min(y2, my + values.shape[0])
            if u2 <= u1 or v2 <= v1:
                continue
            part, ok = values[v1 - my:v2 - my, u1 - mx:u2 - mx], valid[v1 - my:v2 - my, u1 - mx:u2 - mx]
            if depth_moved(own[v1 - y1:v2 - y1, u1 - x1:u2 - x1], part, ok, cell_px):
                continue
            total[v1 - y1:v2 - y1, u1 - x1:u2 - x1] += part
            count[v1 - y1:v2 - y1, u1 - x1:u2 - x1] += ok
        out = np.array(np.asarray(depth), np.float32, copy=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            out[y1:y2, x1:x2] = total / count  # 0 / 0: NaN, no valid sample
        return out, int(count.max()) if count.size else 0


DEPTH_STILL_SIGMAS = 3.29
"""How far (in its σ) the median depth difference between a frame and a stack member may lie from 0
for the member to be averaged into the frame's depth (``depth_moved``): two-sided, a member of a
still socket is left out once in a thousand under Gaussian noise."""
DEPTH_TEST_STRIDE = 4
"""Every how many pixels (each way) the depth test samples the window: far finer than the noise's
cells, a sixteenth of the work."""


def depth_moved(own: np.ndarray, values: np.ndarray, valid: np.ndarray, cell_px: int) -> bool:
    """Whether a member's depth (``values`` where ``valid``, ``depth_sums``) stands off the frame's own
    ``own`` by more than their noise: the median of their differences beyond ``DEPTH_STILL_SIGMAS``
    of its σ, which is the differences' own spread (1.4826 MAD) over the independent cells they
    span (``cell_px``, as the face plane counts them) times 1.2533 (a median's). The circles and
    the crop's pixels barely see a socket move along the camera's axis (an approach of a third of
    a millimetre a frame scales its image by 0.1 %), the depth sees it whole: averaged in, it would
    lag the distance by half the stack's motion. No allowance beyond the noise, so what lag there
    is stays within it. True when they share too few valid samples to tell."""
    s = DEPTH_TEST_STRIDE
    a, b, ok = own[::s, ::s], values[::s, ::s], valid[::s, ::s] > 0
    both = ok & np.isfinite(a) & (a > 0)
    n = int(np.count_nonzero(both))
    cells = n * s * s / float(cell_px * cell_px)
    if n < 16 or cells < 2:
        return True
    d = np.compress(both.ravel(), np.subtract(a, b)).astype(np.float64)  # a[both] - b[both], one gather
    med = median(d)
    spread = 1.4826 * median(np.abs(d - med))
    return abs(med) > DEPTH_STILL_SIGMAS * 1.2533 * spread / math.sqrt(cells)


def depth_sums(depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A depth window as the sums a mean adds: its values with invalid ones 0, and 1 where valid
    (both float32: the sums of up to 64 depths in 0.1 mm steps are exact to well under a micron)."""
    valid = valid_depth(depth)
    return np.where(valid, depth, 0.0).astype(np.float32), valid.astype(np.float32)


class Stacker:
    """Keeps the still socket's last crops; ``after`` each frame gives the stack for the next."""

    def __init__(self, frames: int, still_px: float, by_mean: bool = False, by_source: bool = False,
                 robust: bool = False, rims: bool = False, hold_unseen: bool = False,
                 confirm_move: bool = False, by_corners: bool = False, image_px: float = 0.0,
                 depth_params=None) -> None:  # noqa: ANN001 - Params, imported lazily by its callers
        if frames < 1:
            raise ValueError(f"frames must be >= 1, got {frames}")
        self.still_px = still_px
        self.by_mean = by_mean
        """Whether stillness is judged against the mean of the still run's centres and by their common
        shift (``Params.stack_still_by_mean``), else against its first frame's, circle by circle."""
        self.by_source = by_mean and by_source
        """Whether each circle's mean is kept apart for each way it was measured (``"cid:source"`` keys,
        each with its own count: ``Params.stack_still_by_source``), else one a circle (``cid``)."""
        self._count = 1
        """Frames whose centres ``_centres`` averages (``by_mean``)."""
        self._counts: dict[Key, int] = {}
        """Frames each of ``_centres`` averages (``by_source``)."""
        self.robust = by_mean and robust
        """Whether a circle the others' motion does not explain is left out of the still test and the
        run's mean (``Params.stack_still_robust``)."""
        self._outliers: set[Key] = set()
        """The circles the last still test left out (``robust``)."""
        self.track_rims = rims
        """Whether the run's faint rims are kept for the next frame's search (``Stack.rims``)."""
        self._rims: dict[int, list[float]] = {}
        """Each faint rim the run found: [sum of major semi-axes, sum of σ², finds]."""
        self.hold_unseen = hold_unseen
        """Whether a frame that found too few circles to tell joins the run (``Params.stack_hold_unseen``)."""
        self.confirm_move = by_mean and confirm_move
        """Whether a still run ends only when a second frame in a row seems to move
        (``Params.stack_confirm_move``)."""
        self.by_corners = by_corners
        """Whether a crop whose corner moved by a DC bore's radius is a move (``Params.stack_moved_by_corners``)."""
        self._unseen = 0
        """Frames in a row the run took in without a still test (``hold_unseen``)."""
        self.image_px = image_px
        """The most each frame's own pixels may say the socket moved from the stack's mean
        (``Params.stack_still_image_px``; 0 = not asked): a frame beyond ends the run, whatever its
        circles say."""
        self.depth_params = depth_params
        """The parameters whose reach (``reach.read_region``) each member's depth is kept over, when
        the still run's depth is averaged too (``Params.stack_depth``: lit crops are then held as
        well); None = no depth is kept and only dim crops are held."""
        self._handed: Stack | None = None
        """The stack ``before`` gave the frame now running (its motion is read once)."""
        self._crops: deque[tuple[int, int, np.ndarray]] = deque(maxlen=max(frames - 1, 0))
        self._seqs: deque[int] = deque(maxlen=max(frames - 1, 0))
        """The frame each of ``_crops`` came from."""
        self._depths: deque[tuple[int, int, np.ndarray, np.ndarray] | None] = deque(maxlen=max(frames - 1, 0))
        """Each of ``_crops``' depth where its pipeline could read it (``depth_params``)."""
        self._dims: deque[bool] = deque(maxlen=max(frames - 1, 0))
        """Whether each of ``_crops`` was dim (``depth_params``: lit ones are held for their depth)."""
        self._centres: dict[Key, np.ndarray] = {}
        self._last_seq: int | None = None

    def before(self, seq: int) -> Stack | None:
        """The stack for frame ``seq``: None (and the stack dropped) unless the previous frame
        taken was ``seq - 1``. A replay lacks a frame the live log dropped; live drops the stack
        with it (``dropped``), so both run the next frame alone."""
        self._handed = None
        if self._last_seq is None or seq != self._last_seq + 1:
            self._reset({})
            return None
        if len(self._crops) >= MIN_STILL:
            self._handed = self._stack()
        return self._handed

    def dropped(self) -> None:
        """The frame just taken did not reach the log: the stack goes with it."""
        self._reset({})
        self._last_seq = None

    def after(self, trace: Trace, seq: int, frame=None) -> Stack | None:  # noqa: ANN001 - Frame
        """Take frame ``seq`` just run (its crop and the circles it found; ``frame``, its input, for its
        depth with ``depth_params``); the stack for the next frame, or None when the socket moved, the
        frame found too few circles or had no crop, or its crop was lit and no depth is kept."""
        self._last_seq = seq
        centres = {self._key(c, trace.fits[i].source): np.asarray(trace.fits[i].center, float)
                   for c, i in trace.circles.items() if trace.fits[i].center is not None}
        gray = trace.images.get("gray") if trace.images else None
        dim = gray is not None and _dim(gray)
        depth = member_depth(frame, self.depth_params) if self.depth_params is not None and frame is not None \
            else None
        if trace.crop is None or gray is None or self._crops.maxlen == 0 or not (dim or depth is not None):
            self._reset(centres)
            return None
        untested = False  # joins without its circles testing or moving the run (hold_unseen, confirm_move)
        if self._moved_in_image(trace, gray):
            self._reset(centres)  # its own pixels say the socket moved: this frame starts the run again
        elif len(centres) < MIN_COMMON:
            if not self._unseen_joins(trace, gray, self.hold_unseen and self._unseen < MAX_UNSEEN):
                self._reset(centres)
                return None
            untested = True
        elif not self._crops:
            self._reset(centres)  # the stack's first frame: where the socket stands
        elif not self._still(centres, self._by_key(_sigmas(trace), centres)):
            # a first frame that seems to move may join, for the next to confirm the move
            untested = self._unseen_joins(trace, gray, self.confirm_move and self._unseen == 0)
            if not untested:
                self._reset(centres)  # the socket moved: this frame starts the run again
        elif self.by_mean:
            self._average_in({c: v for c, v in centres.items() if c not in self._outliers})
        self._unseen = self._unseen + 1 if untested else 0
        if self.track_rims and not untested:
            self._add_rims(trace)
        self._crops.append((int(trace.crop.x1), int(trace.crop.y1), np.array(gray, copy=True)))
        self._seqs.append(seq)
        self._depths.append(depth)
        self._dims.append(dim)
        return self._stack()

    def _moved_in_image(self, trace: Trace, gray: np.ndarray) -> bool:
        """Whether the frame's own crop stands off the stack's mean by more than ``image_px``
        (``Stack.moved_in_image``, as the pipeline read it when the frame ran stacked)."""
        if self.image_px <= 0 or not self._crops:
            return False
        assert trace.crop is not None
        stack = self._handed if self._handed is not None else self._stack()
        return stack.moved_in_image(gray, int(trace.crop.x1), int(trace.crop.y1))

    def _unseen_joins(self, trace: Trace, gray: np.ndarray, allowed: bool) -> bool:
        """Whether a frame whose circles do not say the socket stood still joins the run untested
        (``hold_unseen``: too few of them, ``confirm_move``: the first that seems to move): it is
        ``allowed``, a run holds crops, and its crop stands within a DC bore's radius of the newest
        (``Stack.moved``; the bore's expected radius from the crop's depth, else no frame joins)."""
        radius = (trace.expected_radius_px or {}).get("large")
        if not allowed or not self._crops or not radius:
            return False
        assert trace.crop is not None
        return not self._stack().moved(int(trace.crop.x1), int(trace.crop.y1), gray.shape[1], gray.shape[0],
                                       float(radius), self.by_corners)

    def _stack(self) -> Stack:
        rims = tuple((c, m / n, math.sqrt(v / n), int(n)) for c, (m, v, n) in sorted(self._rims.items()))
        if self.depth_params is None:
            return Stack(tuple(self._crops), rims, self.image_px)
        return Stack(tuple(self._crops), rims, self.image_px, tuple(self._depths), tuple(self._dims))

    def _add_rims(self, trace: Trace) -> None:
        """The frame's faint rims (``robust/faint.py``'s source) into the run's."""
        sigmas = _sigmas(trace)
        for c, i in trace.circles.items():
            fit = trace.fits[i]
            if fit.source != FAINT_SOURCE or fit.axes is None or c not in sigmas:
                continue
            m, v, n = self._rims.get(c, [0.0, 0.0, 0.0])
            self._rims[c] = [m + float(max(fit.axes)), v + sigmas[c] ** 2, n + 1.0]

    def state(self, seq: int) -> dict | None:
        """What frame ``seq`` is about to run with, compactly (JSON), for the recording: each
        member's offset from ``seq`` and its crop (x0, y0, width, height), and the reference
        centres the next frames are held to; None when it runs alone and nothing is held (a
        fresh stacker then behaves the same). Called before ``before(seq)``."""
        if self._last_seq is None or seq != self._last_seq + 1 or not self._crops:
            return None
        members = [[s - seq, x, y, int(g.shape[1]), int(g.shape[0])] for s, (x, y, g) in zip(self._seqs, self._crops)]
        out = {"members": members, "centres": {str(c): [float(v[0]), float(v[1])] for c, v in self._centres.items()}}
        if self.by_mean:
            out["count"] = self._count
        if self.by_source:
            out["counts"] = {str(c): n for c, n in self._counts.items()}
        if self.track_rims:
            out["rims"] = {str(c): [float(x) for x in v] for c, v in self._rims.items()}
        if self.hold_unseen or self.confirm_move:
            out["unseen"] = self._unseen
        return out

    def restore(self, state: dict, seq: int, grays: dict[int, np.ndarray],
                depths: dict[int, tuple[int, int, np.ndarray, np.ndarray] | None] | None = None) -> bool:
        """Hold the stack ``state`` (``state(seq)`` as recorded) again, its members' crops given
        as ``grays`` by offset (``member_gray`` of the lead-in frames) and, with ``depth_params``,
        their depth as ``depths`` (``member_depth`` of the same frames): a clip's first frame then
        runs with the stack it ran with live. False, and nothing held, when a member's crop is
        missing or not of its recorded size, or the state is not one ``state`` writes."""
        try:
            members = [(int(d), int(x), int(y), int(w), int(h)) for d, x, y, w, h in state["members"]]
            centres = {_parse_key(c): np.asarray([float(u), float(v)], float) for c, (u, v) in state["centres"].items()}
            count = max(1, int(state.get("count", 1)))
            counts = {_parse_key(c): max(1, int(n)) for c, n in (state.get("counts") or {}).items()}
            rims = {int(c): [float(m), float(v), float(n)] for c, (m, v, n) in (state.get("rims") or {}).items()}
            unseen = max(0, int(state.get("unseen", 0)))
        except (KeyError, TypeError, ValueError, AttributeError):
            return False
        crops = []
        for d, x, y, w, h in members:
            g = grays.get(d)
            if d >= 0 or g is None or g.shape[:2] != (h, w):
                return False
            crops.append((seq + d, (x, y, g), (depths or {}).get(d), _dim(g)))
        self._reset(centres)
        self._count = count
        self._counts.update({c: n for c, n in counts.items() if c in self._centres})
        self._rims = rims if self.track_rims else {}
        self._unseen = unseen if self.hold_unseen or self.confirm_move else 0
        for s, c, depth, dim in crops[-self._crops.maxlen:] if self._crops.maxlen else ():
            self._seqs.append(s)
            self._crops.append(c)
            self._depths.append(depth if self.depth_params is not None else None)
            self._dims.append(dim)
        self._last_seq = seq - 1
        return True

    def _still(self, centres: dict[Key, np.ndarray], sigmas: dict[Key, float] | None = None) -> bool:
        """Whether the circles stand where the still run's stood. Circle by circle, a dark frame's
        centres scatter by about as much as ``still_px`` (each against one noisy first frame): the
        median move then passes half the time and a still socket's stack keeps restarting. With
        ``by_mean`` the reference is the run's mean centres, and the move is the similarity (shift,
        roll, scale: an approach spreads the circles apart without shifting them) that takes those
        to this frame's, at the circle it moves most; its noise falls with the circles' number, and
        the socket may move ``still_px`` beyond what that noise alone gives 19 times in 20
        (``SHIFT_SIGMAS`` of it, from the frame's own centres' σ: ``sigmas``)."""
        common = [c for c in centres if c in self._centres]
        if len(common) < MIN_COMMON:
            return False
        if self.by_mean:
            return self._similar(common, centres, sigmas or {})
        moved = [float(np.hypot(*(centres[c] - self._centres[c]))) for c in common]
        return float(np.median(moved)) <= self.still_px

    def _similar(self, common: list[Key], centres: dict[Key, np.ndarray], sigmas: dict[Key, float]) -> bool:
        """The least-squares similarity from the run's mean centres to ``centres`` moves no circle by
        more than ``still_px`` plus ``SHIFT_SIGMAS`` of what the centres' noise gives it there.

        With ``robust``, a circle the similarity leaves farther from where it moves the others than
        that allowance (a pin's blob found on a glint, a circle matched to the wrong model point) is
        left out of the fit, one at a time while more than half the circles remain, and out of the
        run's mean: one wrong circle then neither ends a still run nor drags its mean."""
        self._outliers = set()
        keep = list(common)
        while True:
            ref = np.array([self._centres[c] for c in keep])
            new = np.array([centres[c] for c in keep])
            z, w = ref[:, 0] + 1j * ref[:, 1], new[:, 0] + 1j * new[:, 1]
            zc, wc = z - z.mean(), w - w.mean()
            spread = float(np.sum(np.abs(zc) ** 2))
            a = complex(np.sum(np.conj(zc) * wc) / spread) if spread > 0 else 1.0
            moved = np.abs((a - 1.0) * zc + (w.mean() - z.mean()))
            if self.by_source:  # each mean's own count
                each = np.array([sigmas.get(c, 0.0) ** 2 * (1.0 + 1.0 / self._counts.get(c, 1)) for c in keep])
                s = [v for c, v in zip(keep, each) if c in sigmas]
                sigma = float(np.sqrt(np.mean(s))) if s else 0.0
            else:
                s = [sigmas[c] for c in keep if c in sigmas]
                sigma = float(np.sqrt(np.mean(np.square(s)))) * np.sqrt(1.0 + 1.0 / self._count) if s else 0.0
            # the fitted motion's noise at each circle: its shift's (σ/√n) and its roll and scale's, growing
            # with the circle's distance from the centroid
            noise = sigma * np.sqrt(1.0 / len(keep) + np.abs(zc) ** 2 / max(spread, 1e-9))
            if not self.robust or 2 * (len(keep) - 1) <= len(common) or len(keep) <= MIN_COMMON:
                break
            off = np.abs(wc - a * zc)  # each circle's own move beyond the fitted one
            own = np.sqrt(np.maximum(each, sigma ** 2)) if self.by_source else np.full(len(keep), sigma)
            worst = int(np.argmax(off - (self.still_px + SHIFT_SIGMAS * own)))
            if off[worst] <= self.still_px + SHIFT_SIGMAS * own[worst]:
                break
            self._outliers.add(keep.pop(worst))
        return bool(np.all(moved <= self.still_px + SHIFT_SIGMAS * noise))

    def _average_in(self, centres: dict[Key, np.ndarray]) -> None:
        """The run's mean centres with this frame's in (a circle it did not find keeps its mean; with
        ``by_source``, one measured in a way the run had not measured it yet starts a mean of its own)."""
        n = self._count
        if self.by_source:
            for c, v in centres.items():
                k = self._counts.get(c, 0)
                self._centres[c] = (self._centres[c] * k + v) / (k + 1) if k else v
                self._counts[c] = k + 1
        else:
            self._centres = {c: (v * n + centres[c]) / (n + 1) if c in centres else v
                             for c, v in self._centres.items()}
        self._count = n + 1

    def _reset(self, centres: dict[Key, np.ndarray]) -> None:
        self._crops.clear()
        self._seqs.clear()
        self._depths.clear()
        self._dims.clear()
        self._centres = centres
        self._count = 1
        self._counts = dict.fromkeys(centres, 1) if self.by_source else {}
        self._rims = {}
        self._unseen = 0

    def _key(self, cid: int, source: str) -> Key:
        """Where a circle's centre measured by ``source`` is averaged: its own mean per source with
        ``by_source``, else the circle's one mean."""
        return f"{cid}:{source}" if self.by_source else cid

    def _by_key(self, sigmas: dict[int, float], centres: dict[Key, np.ndarray]) -> dict[Key, float]:
        """Each circle's σ under the keys ``centres`` holds it by."""
        return {c: sigmas[_parse_cid(c)] for c in centres if _parse_cid(c) in sigmas}


def _parse_key(text: str) -> Key:
    """A ``state`` key back: ``"cid:source"`` as it is, a bare circle id as an int."""
    return text if ":" in str(text) else int(text)


def _parse_cid(key: Key) -> int:
    """The circle a key holds."""
    return key if isinstance(key, int) else int(str(key).split(":", 1)[0])


def _sigmas(trace: Trace) -> dict[int, float]:
    """Each PnP centre's σ (px) as the pipeline weighed it (``notes['centre_sigma_px']``)."""
    raw = (trace.notes or {}).get("centre_sigma_px") or {}
    out = {}
    for c, v in raw.items():
        try:
            out[int(c)] = float(v)
        except (TypeError, ValueError):
            continue
    return out


def _dim(gray: np.ndarray) -> bool:
    """Whether the frame's own crop is dim enough to gain from averaging (``darkness.CLEAN_CNR``:
    a clean crop is measured alone, at no cost)."""
    cnr = crop_contrast(gray) / max(noise_sigma(gray), 0.05)
    return cnr < CLEAN_CNR


def member_gray(frame, params, member: list[int]) -> np.ndarray | None:  # noqa: ANN001 - Frame, Params
    """The gray crop (x0, y0, width, height of ``member``, a ``Stacker.state`` member) of the
    image the robust method reads in ``frame`` (rectified first when it rectifies), as the
    pipeline made it (``preprocess``); None when it reaches outside the image."""
    import cv2

    _, x, y, w, h = (int(v) for v in member)
    if params.rectify and frame.intrinsics.distorted:
        from .rectify import rectified

        frame = rectified(frame)
    image = frame.image
    if x < 0 or y < 0 or w <= 0 or h <= 0 or x + w > image.shape[1] or y + h > image.shape[0]:
        return None
    return cv2.cvtColor(image[y:y + h, x:x + w], cv2.COLOR_BGR2GRAY)


def member_depth(frame, params) -> tuple[int, int, np.ndarray, np.ndarray] | None:  # noqa: ANN001 - Frame, Params
    """The depth map of ``frame`` (rectified first when the robust method rectifies it) where the
    pipeline with ``params`` can read it (``reach.read_region``, a pure function of the frame's
    boxes: a recording keeps exactly that, so a replay rebuilds the same window from the frame's
    raw inputs), as (x1, y1, and the window's ``depth_sums``); None without depth or a crop."""
    if frame is None or frame.depth_mm is None:
        return None
    if params.rectify and frame.intrinsics.distorted:
        from .rectify import rectified

        frame = rectified(frame)
    window = depth_window(frame, params)
    if window is None:
        return None
    x1, y1, x2, y2 = window
    return x1, y1, *depth_sums(np.asarray(frame.depth_mm[y1:y2, x1:x2]))


def depth_window(frame, params) -> tuple[int, int, int, int] | None:  # noqa: ANN001 - Frame, Params
    """(x1, y1, x2, y2) of the depth the pipeline with ``params`` can read of ``frame``
    (``reach.read_region``); None when it reads none."""
    from .reach import read_region

    w, h = frame.size
    r = read_region(frame.rects, w, h, params, frame.depth_mm is not None).depth
    if r is None:
        return None
    x1, y1 = max(0, math.floor(r.x1)), max(0, math.floor(r.y1))
    x2, y2 = min(w, math.ceil(r.x2)), min(h, math.ceil(r.y2))
    return (x1, y1, x2, y2) if x2 > x1 and y2 > y1 else None


def with_mean_depth(frame, stack: Stack, params):  # noqa: ANN001, ANN201 - Frame, Params; (Frame, int)
    """``frame`` with its depth the still run's mean (``Stack.mean_depth``) where the pipeline reads
    it, and the most frames a pixel averages; ``frame`` itself and 1 when the stack holds no depth.

    Camera and socket stand still, so the members' maps are pixel-aligned and their mean is the
    same face with its frame-to-frame noise averaged down. The face plane's σ is then the mean's own
    (``plane.fit_face_plane``: from its residuals, one sample per correlated cell), so it falls only
    as far as the noise did: a camera whose depth errors repeat on a static scene (a stereo
    matcher's on the same texture) gives a mean as noisy as one frame, and claims no better.
    A frame read through ``reach.watch`` keeps noting its reads on the mean (the same extent)."""
    window = depth_window(frame, params)
    if frame.depth_mm is None or window is None or not any(d is not None for d in stack.depths):
        return frame, 1
    mean, frames = stack.mean_depth(frame.depth_mm, window, int(params.depth_noise_cell_px))
    extent = getattr(frame.depth_mm, "extent", None)
    if extent is not None:  # reach.Watched: the pipeline's reads of the mean are the frame's reads
        mean = mean.view(type(frame.depth_mm))
        mean.extent = extent
    return with_fields(frame, depth_mm=mean), frames  # the mean as it is, not rounded to steps


def make_stacker(params) -> Stacker | None:  # noqa: ANN001 - Params, imported lazily by its callers
    """The live stacker when the parameters ask for one (robust method, ``stack_frames`` > 1), else None."""
    if params.method != "robust" or params.stack_frames <= 1:
        return None
    return Stacker(params.stack_frames, params.stack_still_px, bool(params.stack_still_by_mean),
                   bool(params.stack_still_by_source), bool(params.stack_still_robust),
                   bool(params.faint_scale_from_run), bool(params.stack_hold_unseen),
                   bool(params.stack_confirm_move), bool(params.stack_moved_by_corners),
                   float(params.stack_still_image_px), params if params.stack_depth else None)


def restore_stack(stacker: Stacker, frame, seq: int, params) -> bool:  # noqa: ANN001 - Frame, Params
    """Hold again the stack ``frame`` ran with live (``frame.stored.stack``), from the lead-in
    frames its recording carries (``frame.stored.lead_in``, a clip's); False when they are not
    all there (the frame then runs alone, as before clips carried them)."""
    stored = frame.stored
    state, lead = getattr(stored, "stack", None), getattr(stored, "lead_in", None) or {}
    if not isinstance(state, dict) or not isinstance(state.get("members"), list):
        return False
    grays: dict[int, np.ndarray] = {}
    depths: dict[int, tuple[int, int, np.ndarray, np.ndarray] | None] = {}
    for member in state["members"]:
        try:
            d = int(member[0])
            g = member_gray(lead[d], params, member) if d in lead else None
        except (TypeError, ValueError, IndexError, KeyError):
            return False
        if g is not None:
            grays[d] = g
            if stacker.depth_params is not None:
                depths[d] = member_depth(lead[d], stacker.depth_params)
    return stacker.restore(state, seq, grays, depths)
