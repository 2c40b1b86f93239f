"""The crop's darkness read as its rims show it: a bright spot, a camera's denoiser, a smoothed lit photograph."""

import cv2
import numpy as np

from ccs_pose import darkness
from ccs_pose.params import BEFORE_THEY_EXISTED, Params

YY, XX = np.mgrid[0:120, 0:160]
HOLES = ((XX - 50) ** 2 + (YY - 60) ** 2 < 18 ** 2) | ((XX - 110) ** 2 + (YY - 60) ** 2 < 18 ** 2)
SPOT = 200.0 * np.exp(-((XX - 80) ** 2 + (YY - 25) ** 2) / (2 * 9.0 ** 2))
"""A reflection in the ring: brighter than anything else, over about a tenth of the crop."""


def _photo(face: float, step: float, noise: float, seed: int, camera: bool = False) -> np.ndarray:
    """Black plastic: a face of ``face`` gray levels, holes ``step`` darker, the spot, sensor noise
    of σ ``noise``, then (camera) a camera's processing: an edge-preserving denoiser and JPEG."""
    rng = np.random.default_rng(seed)
    img = np.clip(np.where(HOLES, face - step, face) + rng.normal(0, noise, HOLES.shape) + SPOT, 0, 255)
    img = img.round().astype(np.uint8)
    if camera:
        img = cv2.bilateralFilter(img, 5, 12.0, 3.0)
        img = cv2.imdecode(cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 70])[1], cv2.IMREAD_GRAYSCALE)
    return img


def test_a_dark_photograph_is_dark_though_its_spot_and_its_denoiser_hide_it():
    # rims 6 levels deep under a sensor noise of 10: a rim CNR of 0.6, the denoiser's blotches left
    crop = _photo(60.0, 6.0, 10.0, seed=3, camera=True)
    _, before = darkness.edge_image(crop, smoothed_contrast=6.0)
    assert not before.dark and before.cnr > 2 * darkness.DARK_CNR, "the spot and the smoothed noise read it lit"
    _, d = darkness.edge_image(crop, smoothed_contrast=6.0, rim_statistics=True)
    assert d.dark and d.cnr < darkness.DARK_CNR and d.smoothing_px > 1.0
    assert d.noise_sigma > 2 * before.noise_sigma, "the noise measured where the denoiser left it"
    assert abs(darkness.rim_contrast(crop) - 6.0) < 1.5 < darkness.crop_contrast(crop) - 6.0, \
        "the rims' 6 levels, which the spot does not set"


def test_a_crop_clear_of_its_noise_reads_as_before_spot_or_not():
    for seed, spot in ((4, True), (5, False)):
        crop = _photo(60.0, 25.0, 2.0, seed=seed)
        if not spot:
            crop = np.clip(crop.astype(np.float64) - SPOT, 0, 255).astype(np.uint8)
        img0, before = darkness.edge_image(crop, smoothed_contrast=6.0)
        img1, d = darkness.edge_image(crop, smoothed_contrast=6.0, rim_statistics=True, floor_by_cnr=True)
        assert d == before and np.array_equal(img0, img1) and not d.dark


def test_white_noise_reads_the_same_at_the_rims_scale():
    for sigma in (2.0, 6.0):
        crop = np.clip(_photo(90.0, 30.0, sigma, seed=6).astype(np.float64) - SPOT, 0, 255).astype(np.uint8)
        assert abs(darkness.rim_scale_noise(crop) / darkness.noise_sigma(crop) - 1) < 0.15


def test_a_smoothed_lit_photograph_is_held_to_its_cnr_against_the_floor():
    # a lit photograph through a denoiser: 5 levels of contrast, no noise left to see
    crop = np.clip(cv2.GaussianBlur(np.where(HOLES, 40.0, 45.0).astype(np.float32), (0, 0), 1.5), 0, 255)
    crop = crop.round().astype(np.uint8)
    _, before = darkness.edge_image(crop, smoothed_contrast=6.0)
    assert before.smoothed and before.dark
    _, d = darkness.edge_image(crop, smoothed_contrast=6.0, floor_by_cnr=True)
    assert d.smoothed and d.floored and not d.dark and d.noise_sigma == darkness.NOISE_FLOOR
    assert d.cnr >= darkness.DARK_CNR and not d.clear
    # a smoothed crop of under DARK_CNR levels stays dark
    faint = np.clip(cv2.GaussianBlur(np.where(HOLES, 40.0, 41.5).astype(np.float32), (0, 0), 1.5), 0, 255)
    _, d = darkness.edge_image(faint.round().astype(np.uint8), smoothed_contrast=6.0, floor_by_cnr=True)
    assert d.dark


def test_the_switches_replay_old_recordings_as_they_ran():
    old = Params.from_recorded("{}")
    assert old.dark_rim_statistics == BEFORE_THEY_EXISTED["dark_rim_statistics"] == 0
    assert old.dark_floor_by_cnr == BEFORE_THEY_EXISTED["dark_floor_by_cnr"] == 0
    assert Params().dark_rim_statistics == 1 and Params().dark_floor_by_cnr == 1


def test_the_count_that_spares_the_median_decides_as_the_median_does(monkeypatch):
    # crops from clean to dark, odd and even sizes, spot or not, real camera or not: the image and the
    # reading are those the binned |Laplacian|'s median gives, bit for bit
    crops = [_photo(60.0, step, noise, seed=s, camera=cam)[: 120 - s % 2, : 160 - s % 3]
             for s, (step, noise, cam) in enumerate([(25.0, 2.0, False), (12.0, 3.0, False), (8.0, 4.0, True),
                                                     (6.0, 10.0, True), (20.0, 6.0, False), (9.0, 2.5, True)])]
    for c in crops[:2]:  # where the count says lit, the median does too; well clear of it, the count says so
        lap = darkness._binned_laplacian(c)
        sigma2 = 2.0 * float(np.median(lap)) / (darkness._MAD_SIGMA * 6.0)
        for k in np.linspace(0.5, 2.0, 61):
            rim_c = darkness.DARK_CNR * sigma2 * k
            assert not darkness._lit_at_rim_scale(lap, 0.0, rim_c) or rim_c >= darkness.DARK_CNR * sigma2
        assert darkness._lit_at_rim_scale(lap, 0.0, darkness.DARK_CNR * sigma2 * 1.5)
    got = [darkness.edge_image(c, 6.0, rim_statistics=True, floor_by_cnr=True) for c in crops]
    monkeypatch.setattr(darkness, "_lit_at_rim_scale", lambda *_: False)  # the median, always
    for c, (img, d) in zip(crops, got):
        img0, d0 = darkness.edge_image(c, 6.0, rim_statistics=True, floor_by_cnr=True)
        assert d == d0 and np.array_equal(img, img0)
