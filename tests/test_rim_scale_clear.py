"""A denoised crop is clear of its noise pixel to pixel and not at the rims' scale, where its
blotches err the edges' points together (``darkness.Darkness.rim_scale_cnr``, ``noisy_at_rim_scale``)."""

import cv2
import numpy as np

from ccs_pose.darkness import CLEAN_CNR, edge_image, noise_sigma, rim_scale_noise
from ccs_pose.params import BEFORE_THEY_EXISTED, Params

HOLES = ((60, 60, 18), (140, 60, 18), (100, 110, 25), (50, 120, 8), (150, 120, 8))
"""(x, y, radius) px of the dark holes in the synthetic face."""


def _crop(seed: int, noise: float, blotch_px: int = 1) -> np.ndarray:
    """A face of 45 gray levels with holes 25 darker behind soft edges, plus noise of σ ``noise``
    that varies only every ``blotch_px`` pixels (interpolated between: what a denoiser that
    flattens the noise pixel to pixel leaves of it; 1 = white noise)."""
    rng = np.random.default_rng(seed)
    img = np.full((160, 200), 45.0)
    for x, y, r in HOLES:
        cv2.circle(img, (x, y), r, 20.0, -1)
    img = cv2.GaussianBlur(img, (0, 0), 1.2)
    n = rng.normal(0.0, noise, (160 // blotch_px, 200 // blotch_px))
    if blotch_px > 1:
        n = cv2.resize(n, (200, 160), interpolation=cv2.INTER_CUBIC)
    return np.clip(np.round(img + n), 0, 255).astype(np.uint8)


def test_a_blotchy_crop_reads_clear_pixel_to_pixel_and_not_at_the_rims_scale():
    for seed in range(3):
        g = _crop(seed, 4.0, blotch_px=2)
        assert rim_scale_noise(g) > 4 * noise_sigma(g)  # the pixels hide what the blotches hold
        _, d = edge_image(g, 6.0, True, True, clear_at_rim_scale=True)
        assert d.clear and not d.dark  # as the per-pixel noise has it: measured as before
        assert d.rim_scale_cnr is not None and d.rim_scale_cnr < CLEAN_CNR and not d.clear_at_rim_scale
        assert d.to_note()["rim_scale_cnr"] == d.rim_scale_cnr
        _, old = edge_image(g, 6.0, True, True)
        assert old.rim_scale_cnr is None and old.clear_at_rim_scale  # not asked: as before it existed
        assert (old.noise_sigma, old.cnr, old.smoothing_px, old.gain) == (d.noise_sigma, d.cnr, d.smoothing_px,
                                                                          d.gain)


def test_white_noise_reads_the_same_at_both_scales():
    for seed in range(3):
        _, d = edge_image(_crop(seed, 2.0), 6.0, True, True, clear_at_rim_scale=True)
        assert d.clear and d.rim_scale_cnr is None and d.clear_at_rim_scale
        assert "rim_scale_cnr" not in d.to_note()


def test_recordings_before_the_switch_replay_without_it():
    assert Params().noisy_at_rim_scale == 1
    assert BEFORE_THEY_EXISTED["noisy_at_rim_scale"] == 0
    assert Params.from_recorded("{}").noisy_at_rim_scale == 0


def test_a_denoised_crop_read_clear_gives_no_trusted_gross_pose_without_depth():
    """Frame 406 of ``simulate --seed 3905 --frames 416 --family real --family real+processing
    --family processing --family video`` (real+processing, dark): the crop reads CNR 6.7 pixel to
    pixel and 2.1 at the rims' scale; its eight centres fit a pose 6.6° off within their σ."""
    from ccs_pose.sim.simulate import frames_alone
    from ccs_viz.commands.eval import _as_if

    from drawing import assert_rule_untrusts_a_gross_pose

    frame = _as_if(next(frames_alone(416, 3905, [406], ("real", "real+processing", "processing", "video"))),
                   False, True)
    assert_rule_untrusts_a_gross_pose(frame, "not clear of its noise at the rims' scale", noisy_at_rim_scale=0)
