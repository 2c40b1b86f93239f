"""A still run ends when the frame's own pixels say the socket moved (``image_motion``), not only
when the circles found on the stacked crop do (they lag with the stack): a slow drift and an
approach are caught, a still socket's frames (each its own noise, under a light that stays with
the camera) keep their stack."""

from __future__ import annotations

import numpy as np

from ccs_pose import Params
from ccs_pose import trace as T
from ccs_pose.frame import Rect
from ccs_pose.image_motion import image_motion
from ccs_pose.stack import make_stacker

from drawing import stack_sizes

SIZE = 160
RINGS = ((80.0, 80.0, 50.0), (60.0, 70.0, 9.0), (100.0, 70.0, 9.0), (80.0, 105.0, 12.0), (80.0, 50.0, 6.0))
"""(u, v, radius) px of the dark holes in a dim face: a shroud and four smaller bores."""


def _crop(seed: int, shift: tuple[float, float] = (0.0, 0.0), scale: float = 1.0) -> np.ndarray:
    """A dim crop (holes 8 grey levels under the face, noise σ 3: CNR under 3) of a socket moved by
    ``shift`` px and scaled about the crop's centre, lit by a lamp whose falloff stays in place."""
    v, u = np.mgrid[0:SIZE, 0:SIZE].astype(np.float64)
    img = 40.0 + 8.0 * np.exp(-((u - 40.0) ** 2 + (v - 120.0) ** 2) / (2 * 70.0 ** 2))  # the lamp's falloff
    c = SIZE / 2
    for x, y, r in RINGS:
        x, y, r = c + (x - c) * scale + shift[0], c + (y - c) * scale + shift[1], r * scale
        d = np.hypot(u - x, v - y) - r
        img -= 8.0 / (1.0 + np.exp(d / 0.6))  # a rim blurred by about a pixel
    img += np.random.default_rng(seed).normal(0.0, 3.0, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def _members(n: int = 7) -> list[tuple[int, int, np.ndarray]]:
    return [(100, 50, _crop(seed)) for seed in range(n)]


def test_a_still_frame_reads_still_and_a_moved_one_moved():
    members = _members()
    for seed in range(10, 16):
        m = image_motion(members, _crop(seed), 100, 50)
        assert m is not None and m.px < 0.5 and not m.beyond(0.5), (seed, m)
    m = image_motion(members, _crop(20, shift=(1.2, 0.0)), 100, 50)
    assert m is not None and m.beyond(0.5), m
    assert 0.6 < m.shift[0] < 1.4 and abs(m.shift[1]) < 0.3, m  # read short (the module says why)


def test_a_crop_placed_elsewhere_reads_the_socket_in_full_image_pixels():
    # the same socket, its crop's box 5 px to the right: the crops overlap where the pixels agree
    members = _members()
    socket_still = image_motion(members, _crop(30)[:, 5:], 105, 50)
    assert socket_still is not None and not socket_still.beyond(0.5), socket_still


def test_an_approach_that_spreads_the_rims_apart_reads_moved():
    # 1.5 % nearer: the rims move apart by up to about a pixel, the crop's centre stays
    m = image_motion(_members(), _crop(40, scale=1.015), 100, 50)
    assert m is not None and m.beyond(0.5), m
    assert abs(m.shift[0]) < 0.3 and abs(m.shift[1]) < 0.3, m


def test_an_overlap_too_small_to_tell_says_nothing():
    assert image_motion(_members(), _crop(50)[:40, :40], 100, 50) is None
    assert image_motion([], _crop(50), 100, 50) is None


def _look(gray: np.ndarray) -> T.Trace:
    """A frame whose five circles stand exactly where the run's did (as stacked frames' circles,
    which lag with the stack, read a slow drift), its own crop ``gray``."""
    tr = T.Trace(frame="f", params=Params(), crop=Rect(100, 50, 100 + SIZE, 50 + SIZE))
    tr.images = {"gray": gray}
    for cid, (u, v, r) in enumerate(RINGS, start=5):
        tr.fits.append(T.EllipseFit(-1, 0, (100 + u, 50 + v), (r, r), 0.0, None, None, None, None, "edges"))
        tr.circles[cid] = len(tr.fits) - 1
    tr.notes = {"centre_sigma_px": {str(c): 0.3 for c in tr.circles}}
    return tr


def test_a_slow_drift_the_circles_miss_ends_the_run_and_a_still_socket_keeps_it():
    p = Params(stack_frames=8)
    still = [_crop(seed) for seed in range(10)]
    assert stack_sizes(make_stacker(p), [_look(g) for g in still]) == [0, 0, 2, 3, 4, 5, 6, 7, 7, 7]
    # 0.3 px a frame sideways after four still frames: the circles say still, the pixels do not
    drift = still[:4] + [_crop(60 + i, shift=(0.3 * (i + 1), 0.0)) for i in range(6)]
    sizes = stack_sizes(make_stacker(p), [_look(g) for g in drift])
    assert 0 in sizes[5:9], f"the drift (a pixel behind the stack's mean by the 4th frame) was stacked: {sizes}"
    blind = make_stacker(p.replace(stack_still_image_px=0.0))
    assert stack_sizes(blind, [_look(g) for g in drift]) == [0, 0, 2, 3, 4, 5, 6, 7, 7, 7], \
        "without the image test the drift is stacked"

