"""The image the rims' edges are measured on, adapted to how far the crop's contrast stands out of its noise.

A dark frame's crop is a few gray levels of contrast under a sensor noise of several (the
gain is high): each pixel's contrast-to-noise ratio is well below 1, yet a person still
sees a bore, because the eye integrates over its area. The edge measurement integrates
along rays, but only over the few pixels its fixed 1 px smoothing spans, and its contrast
threshold is in gray levels: in the dark every edge falls under it.

So the crop's noise σ is estimated (Immerkær's Laplacian estimator, robust to the image's
structure) and its contrast (the spread of the heavily smoothed crop); from their ratio a
smoothing σ is chosen, growing as the contrast sinks into the noise (a circle's centre is
unbiased by symmetric smoothing; its edges only soften), and the smoothed crop is scaled so
that the edge threshold stands at a fixed multiple of the gradient noise left after it.
A crop whose contrast stands clear of its noise (every well-lit frame) is measured exactly
as before: 1 px smoothing, no gain.

A camera's denoising or a video encoder takes the noise out of a dark crop, not the darkness:
its noise estimate then reads a fraction of a gray level and its CNR that of a clean crop, while
its whole face-to-hole contrast spans a handful of gray levels (the sensor's noise became the
encoder's blocks and smeared texture, which no per-pixel estimator sees). So a crop that shows
less noise than an 8-bit sensor ever keeps (``NOISE_FLOOR``) and whose contrast is that low too
(``Params.dark_smoothed_contrast``) is dark whatever its CNR reads, and is measured against the
floor: both read the crop's gray levels, neither what a renderer does. A smoothed crop of more
contrast (a lit frame through the same encoder) is measured as before.

Two statistics of a photograph's crop mislead both ways (``Params.dark_rim_statistics``). Its
contrast: a bright reflection or an indicator in the J1772 ring fills the upper tail of the
crop's levels, so the spread between its 90th and 10th percentiles is the spot's, not the rims'.
The rims are the face (the crop's median) against its darker holes, so that contrast is read off
the lower tail alone: no more than twice the median's height over the 10th percentile
(``rim_contrast``; a crop without a spot, whose upper tail spans less, reads as before). Its
noise: a camera's denoiser flattens the noise pixel to pixel and leaves it as blotches a few
pixels wide, the scale of the rims' edges, where the per-pixel estimate no longer sees it. So
the noise is also measured on the crop binned 2 × 2 (the median absolute Laplacian there, which
edges do not set, scaled back to one pixel's white noise) and the larger of the two is taken
(``rim_scale_noise``: white noise reads the same at both scales). A crop that reads lit but
these two find dark (``DARK_CNR``) is measured by them; any other as before (the two only ever
lower the CNR: what they do not find dark keeps its reading and treatment, and so does a crop
already dark). And a crop dark only by
``NOISE_FLOOR`` (its smoothing seen through) is held to its CNR against that floor like any other
(``Darkness.floored``, ``Params.dark_floor_by_cnr``): a lit photograph through a denoiser shows
a few gray levels of contrast and no noise, which is no dark frame's.

A denoised crop the rims' scale does not find dark may still not stand clear there: its pixels
read a noise of one or two gray levels, its blotches several, and a contrast of some 25 levels
is then clear of the first and only 4-5 σ of the second. Its edges' points err together over
the blotches' width, which the rays' scatter (whence a centre's σ) does not show, so what a
clear crop's pose is trusted on is not so there. ``Darkness.rim_scale_cnr`` is the crop's contrast
over the noise at the rims' scale wherever that noise is correlated over it
(``CORRELATED_NOISE_RATIO``) and puts the crop under ``CLEAN_CNR`` (``Params.
noisy_at_rim_scale``); ``Darkness.clear_at_rim_scale`` then reads it not clear. Only the trust
rules for a crop not clear of its noise read it (``robust.trust``): its smoothing, gain and
every measurement stay as the per-pixel reading set them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

BASE_SIGMA_PX = 1.0
"""The smoothing of a clean crop (what the edge measurement has always used)."""
MAX_SIGMA_PX = 5.0
"""The most smoothing: a sleeve hole at 450 mm is about 5 px in radius."""
CLEAN_CNR = 6.0
"""Crop contrast-to-noise ratio from which the crop is clean (no extra smoothing, no gain)."""
EDGE_CONTRAST = 3.0
"""The edge measurement's threshold (gray levels per px) that the gain is matched to."""
THRESHOLD_SIGMAS = 3.5
"""The threshold, in units of the gradient noise left after smoothing."""
LOW_CONTRAST = 20.0
"""A crop whose contrast (gray levels) is under this gets the gain even when it is not noisy:
black plastic in a photograph, holes 10–30 levels darker than the face behind soft edges."""
NOISE_FLOOR = 1.0
"""The least noise σ (gray levels) the gain assumes: a camera's denoising and compression leave
an estimate far below what they leave in the image (blocks, smeared texture)."""

_LAPLACE = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)


def noise_sigma(gray: np.ndarray) -> float:
    """Immerkær (1996): σ of additive noise from the mean |Laplacian-difference| (gray levels)."""
    h, w = gray.shape[:2]
    if h < 3 or w < 3:
        return 0.0
    r = cv2.filter2D(np.asarray(gray, np.float32), -1, _LAPLACE)[1:-1, 1:-1]  # (a float32 crop not copied)
    return float(math.sqrt(math.pi / 2.0) * float(np.abs(r).mean()) / 6.0)


def crop_contrast(gray: np.ndarray) -> float:
    """Spread (90th − 10th percentile) of the crop smoothed by 3 px: face against holes (on the
    crop halved, which a 3 px smoothing loses nothing to)."""
    return _contrasts(gray)[0]


def _contrasts(gray: np.ndarray) -> tuple[float, float]:
    """(``crop_contrast``, ``rim_contrast``) from one smoothing and one partition."""
    h, w = gray.shape[:2]
    half = cv2.resize(gray, (max(1, w // 2), max(1, h // 2)), interpolation=cv2.INTER_AREA).astype(np.float32)
    b = cv2.GaussianBlur(half, (0, 0), 1.5)[::2, ::2].ravel()  # smooth: every other sample suffices
    k = len(b)
    part = np.partition(b, (k // 10, k // 2, (9 * k) // 10))
    lo, mid, hi = part[k // 10], part[k // 2], part[(9 * k) // 10]
    return float(hi - lo), float(min(hi - lo, 2.0 * (mid - lo)))


def rim_contrast(gray: np.ndarray) -> float:
    """The crop's contrast as its rims show it (see the module): the smoothed crop's 90th − 10th
    percentile spread, but no more than twice its median's height over the 10th percentile (the
    face over its holes), which no bright spot sets."""
    return _contrasts(gray)[1]


_MAD_SIGMA = 0.6745
"""The median absolute value of a unit Gaussian."""


def rim_scale_noise(gray: np.ndarray, sigma1: float | None = None, laplacian: np.ndarray | None = None) -> float:
    """σ of the noise at the rims' scale, as one pixel's white noise (see the module): the median
    |Laplacian| (robust to the structure's edges) of the crop binned 2 × 2, times 2 (binning 4
    pixels halves white noise); at least the per-pixel estimate ``noise_sigma`` (``sigma1``, when
    already made; ``laplacian``: ``_binned_laplacian``'s, when already made)."""
    sigma1 = noise_sigma(gray) if sigma1 is None else sigma1
    r = _binned_laplacian(gray) if laplacian is None else laplacian
    if r is None:
        return sigma1
    sigma2 = 2.0 * float(np.median(r)) / (_MAD_SIGMA * 6.0)
    return max(sigma1, sigma2)


def _binned_laplacian(gray: np.ndarray) -> np.ndarray | None:
    """|Laplacian| of the crop binned 2 × 2 (``rim_scale_noise``), None for a crop under 6 px."""
    h, w = gray.shape[:2]
    if h < 6 or w < 6:
        return None
    binned = cv2.resize(np.asarray(gray, np.float32), (w // 2, h // 2), interpolation=cv2.INTER_AREA)
    return np.abs(cv2.filter2D(binned, -1, _LAPLACE)[1:-1, 1:-1])


def _lit_at_rim_scale(laplacian: np.ndarray, sigma1: float, rim_c: float) -> bool:
    """Whether the crop reads lit at the rims' scale (``edge_image``: ``rim_c`` at least ``DARK_CNR``
    times ``rim_scale_noise``) without that median: it holds when fewer than half of the binned
    |Laplacian| exceed the median that would make it dark (with a margin far above the float
    rounding), a count where the median needs a partition several times dearer (the same
    decision, so the same image; else the median decides)."""
    if rim_c < DARK_CNR * max(sigma1, 0.05):
        return False
    return _rim_noise_under(laplacian, rim_c / DARK_CNR)


def _rim_noise_under(laplacian: np.ndarray, sigma: float) -> bool:
    """Whether ``rim_scale_noise``'s binned estimate (its median |Laplacian|, ``laplacian``) lies
    under ``sigma``: fewer than half of the |Laplacian| exceed the median that σ gives (with a
    margin far above the float rounding), a count where the median needs a dearer partition."""
    limit = sigma * (_MAD_SIGMA * 6.0) / 2.0 * (1.0 - 1e-6)  # the median |Laplacian| at that σ
    return 2 * int(np.count_nonzero(laplacian > limit)) < laplacian.size - 1


def smoothing_for(cnr: float) -> float:
    """Smoothing σ (px) for a crop of this contrast-to-noise ratio: 1 px when clean, growing
    as √(CLEAN_CNR / cnr) below (the noise on an edge falls as the smoothing area grows)."""
    if not cnr < CLEAN_CNR:
        return BASE_SIGMA_PX
    return float(min(MAX_SIGMA_PX, BASE_SIGMA_PX * math.sqrt(CLEAN_CNR / max(cnr, 1e-3))))


@dataclass(frozen=True)
class Darkness:
    """What ``edge_image`` found in a crop and did to it, rounded as shown to people (the
    dark crop's rules read ``cnr`` as shown)."""

    noise_sigma: float
    """The noise σ the crop is measured against: the estimate, at least ``NOISE_FLOOR`` on a
    crop the camera smoothed."""
    contrast: float
    cnr: float
    smoothing_px: float
    gain: float
    smoothed: bool = False
    """The crop shows less noise than ``NOISE_FLOOR`` (a camera's denoising, a video encoder) and
    less contrast than ``edge_image``'s ``smoothed_contrast`` gray levels: measured against the
    floor (and dark, unless ``floored``)."""
    floored: bool = False
    """A smoothed crop is dark only when its CNR against ``NOISE_FLOOR`` is under ``DARK_CNR``
    (``Params.dark_floor_by_cnr``), not whatever it reads."""
    rim_scale_cnr: float | None = None
    """The contrast over the noise at the rims' scale (``rim_scale_noise``, at least ``noise_sigma``)
    when that is under ``CLEAN_CNR`` on a crop ``cnr`` reads clear (``Params.noisy_at_rim_scale``);
    None: not asked, or clear there too."""

    @property
    def dark(self) -> bool:
        """The crop's contrast is under ``DARK_CNR`` noise σ, or it is a smoothed crop of a few
        gray levels of contrast (not ``floored``): the dark crop's rules apply."""
        return self.cnr < DARK_CNR or (self.smoothed and not self.floored)

    @property
    def clear(self) -> bool:
        """The crop stands clear of its noise (``CLEAN_CNR``): what scatter its edges show is not
        noise's, and no rule for a noisy crop applies."""
        return not self.dark and self.cnr >= CLEAN_CNR

    @property
    def clear_at_rim_scale(self) -> bool:
        """``clear``, and at the rims' scale too (``rim_scale_cnr``): a denoised crop's blotches err its
        edges' points together, which no rule for a clear crop allows for."""
        return self.clear and self.rim_scale_cnr is None

    def to_note(self) -> dict[str, float]:
        note = {"noise_sigma": self.noise_sigma, "contrast": self.contrast, "cnr": self.cnr,
                "smoothing_px": self.smoothing_px, "gain": self.gain}
        if self.smoothed:
            note["smoothed"] = 1.0
        if self.floored:
            note["floored"] = 1.0
        if self.rim_scale_cnr is not None:
            note["rim_scale_cnr"] = self.rim_scale_cnr
        return note


def edge_image(gray: np.ndarray, smoothed_contrast: float = 0.0, rim_statistics: bool = False,
               floor_by_cnr: bool = False, clear_at_rim_scale: bool = False) -> tuple[np.ndarray, Darkness]:
    """The float32 crop the edges are measured on (see the module), and what was done to it.

    smoothed_contrast: ``Params.dark_smoothed_contrast`` (0: the noise estimate is taken as it
    reads, as before it existed); rim_statistics: ``Params.dark_rim_statistics`` (the contrast
    and noise at the rims' scale, ``rim_contrast`` and ``rim_scale_noise``); floor_by_cnr:
    ``Params.dark_floor_by_cnr`` (a smoothed crop ``floored``); clear_at_rim_scale:
    ``Params.noisy_at_rim_scale`` (``Darkness.rim_scale_cnr``)."""
    g = gray.astype(np.float32)  # the noise's and the binned Laplacian's input too (the same values, one copy)
    sigma_n, (contrast, rim_c) = noise_sigma(g), _contrasts(gray)
    lap = None
    if rim_statistics and contrast >= DARK_CNR * max(sigma_n, 0.05):  # reads lit: is it, as its rims show it?
        lap = _binned_laplacian(g)
        rim_sigma = sigma_n if lap is not None and _lit_at_rim_scale(lap, sigma_n, rim_c) else \
            rim_scale_noise(g, sigma_n, lap)
        if rim_c < DARK_CNR * max(rim_sigma, 0.05):  # dark as the rims show it: measured so
            sigma_n, contrast = rim_sigma, rim_c
    smoothed = smoothed_contrast > 0 and sigma_n < NOISE_FLOOR and contrast < smoothed_contrast
    if smoothed:
        sigma_n = NOISE_FLOOR
    cnr = contrast / max(sigma_n, 0.05)
    rim_scale_cnr = _rim_scale_cnr(g, lap, sigma_n, contrast) if clear_at_rim_scale and cnr >= CLEAN_CNR else None
    s = smoothing_for(cnr)
    out = cv2.GaussianBlur(g, (0, 0), s)
    gain = 1.0
    if s > BASE_SIGMA_PX or contrast < LOW_CONTRAST:
        sigma_grad = _gradient_noise(sigma_n, s)
        gain = max(1.0, EDGE_CONTRAST / (THRESHOLD_SIGMAS * max(sigma_grad, 1e-6)))
        out *= np.float32(gain)
    return out, Darkness(noise_sigma=round(sigma_n, 2), contrast=round(contrast, 1), cnr=round(cnr, 2),
                         smoothing_px=round(s, 2), gain=round(gain, 2), smoothed=smoothed,
                         floored=smoothed and floor_by_cnr,
                         rim_scale_cnr=None if rim_scale_cnr is None or rim_scale_cnr >= CLEAN_CNR
                         else round(rim_scale_cnr, 2))


CORRELATED_NOISE_RATIO = 2.0
"""How many times the per-pixel noise the rims' scale must show before a crop's noise counts as
correlated over it (``Darkness.rim_scale_cnr``): white noise reads the same at both scales, and noise
that does not average down at all over the 2 × 2 bin, as a denoiser's blotches, reads twice.
Below it the two estimates differ by what the binned Laplacian picks up of a clean crop's own
edges and mildly smoothed noise (a lens's rectification), which the centres' scatter still shows."""


def _rim_scale_cnr(gray: np.ndarray, lap: np.ndarray | None, sigma_n: float, contrast: float) -> float | None:
    """``contrast`` over the noise at the rims' scale (``rim_scale_noise``), or None where that
    stands ``CLEAN_CNR`` clear or the noise there is not ``CORRELATED_NOISE_RATIO`` times
    ``sigma_n`` (the noise the crop is measured against): told by a count
    (``_rim_noise_under``), the median made only for a crop it does not clear."""
    lap = _binned_laplacian(gray) if lap is None else lap
    if lap is None:
        return None
    if _rim_noise_under(lap, max(contrast / CLEAN_CNR, CORRELATED_NOISE_RATIO * sigma_n)):
        return None
    return contrast / max(rim_scale_noise(gray, sigma_n, lap), 0.05)  # (at least sigma_n already)


def _gradient_noise(sigma_n: float, s: float) -> float:
    """σ of the edge image's gradient (gray levels a pixel) from white noise of σ ``sigma_n`` (at
    least ``NOISE_FLOOR``) smoothed by a Gaussian of σ ``s`` px: the central difference of
    Gaussian-smoothed white noise."""
    return max(sigma_n, NOISE_FLOOR) / (2.0 * math.sqrt(2.0 * math.pi) * s * s) * math.sqrt(2.0)


def gradient_noise(d: Darkness) -> float:
    """σ of the gradient noise in the edge image ``edge_image`` made (its gain included), in the
    units of the edge threshold."""
    return d.gain * _gradient_noise(d.noise_sigma, d.smoothing_px)


DARK_CNR = 2.0
"""A crop whose contrast is under this many noise σ is dark: there the edges' sizes and the
pose are held to the dark crop's rules below (a dim but lit crop, 2–6 σ, is only smoothed)."""
DARK_SIZE_TOLERANCE = 0.4
"""How far a measured circle's size may differ from the predicted one's on a dark crop (a
fraction; a lit crop's is ``Params.edge_max_size_change``): there the lit chamfers and the face's shading next to a rim
sink into the noise, and the strongest gradient left lies further inside the rim (on the
simulator's dark frames 0.71–0.77 of the predicted size, against 0.89–0.93 when lit)."""


def size_tolerance(darkness: Darkness | None, clean: float) -> float:
    """How far a measured circle's size may differ from the predicted one's: ``clean`` (the
    parameters' ``edge_max_size_change``) unless ``edge_image`` found the crop dark."""
    return DARK_SIZE_TOLERANCE if darkness is not None and darkness.dark else clean


DARK_MIN_CENTRES = 6
"""Centres a pose from a smoothed dark crop needs. It also needs the face plane from the depth
map: the smoothed edges agree with the shape they were measured around, so the centres' fit
looks better than it is (on the simulator's dark frames without a face plane, 3 of 3 poses
were 2.7-16° off with reprojection errors of 0.02-0.2 px)."""
DARK_MAX_DISTANCE_GAP_MM = 6.0
"""The most the face plane's distance may differ from the circles' on a smoothed dark crop (the
plane's own distance errs by a few mm: its flange offset is fitted and a dark face loses
most of its depth)."""
DARK_MAX_ROTATION_SIGMA_DEG = 1.0
"""The most rotation uncertainty (1σ, PnP's covariance) trusted on a smoothed dark crop. The
covariance comes from the fit's residuals, which smoothing makes look small: on the simulator's
dark frames the rotation errors ran at 2–4 times it."""


def dark_reasons(darkness: Darkness | None, n_points: int, has_plane: bool, rotation_sigma_deg: float,
                 rim_mm: float | None = None, distance_gap_mm: float | None = None,
                 by_blobs: bool = False) -> list[str]:
    """Why a pose measured on a smoothed dark crop is not to be trusted (empty: trusted). A crop
    smoothed below ``NOISE_FLOOR`` but not dark by its CNR (``Darkness.floored``) is held to them
    too: what its camera took away may have been a dark frame's noise.

    rim_mm: the edge depth the depth map gave (``rim_depth``), when it is beyond what any rim's
    is (not used); distance_gap_mm: the face plane's distance minus the circles' (``fuse``);
    by_blobs: some centres were placed by pins' blobs (``robust.pins``), which are held to the
    same rules on a crop that is not dark.
    """
    if darkness is None or not (darkness.dark or darkness.floored or by_blobs):
        return []
    what = "dark crop" if darkness.dark else "smoothed crop" if darkness.floored else "pins seen as blobs"
    out = []
    if n_points < DARK_MIN_CENTRES:
        out.append(f"{what} (CNR {darkness.cnr:g}): {n_points} centres, needs {DARK_MIN_CENTRES}")
    if not has_plane:
        out.append(f"{what}: no face plane from the depth to check the tilt")
    if rim_mm is not None:
        out.append(f"{what}: the depth map puts the face {-rim_mm:+.1f} mm from where the circles do")
    if distance_gap_mm is not None and abs(distance_gap_mm) > DARK_MAX_DISTANCE_GAP_MM:
        out.append(f"{what}: the face plane's distance differs from the circles' by {distance_gap_mm:+.1f} mm")
    if not rotation_sigma_deg <= DARK_MAX_ROTATION_SIGMA_DEG:
        out.append(f"{what}: rotation uncertain by {rotation_sigma_deg:.1f}° > {DARK_MAX_ROTATION_SIGMA_DEG:g}°")
    return out
