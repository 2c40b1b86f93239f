"""Params: thesis defaults, validation with clear messages, exact round trips, --set overrides."""

import json

import pytest

from ccs_pose.params import BEFORE_THEY_EXISTED, Params


def test_params_defaults_are_the_thesis_values():
    p = Params()
    assert (p.median_ksize, p.gamma, p.block_size, p.thresh_c) == (5, 0.7, 13, 0.0)
    assert (p.canny_low, p.canny_high, p.canny_aperture) == (200, 300, 7)
    assert (p.max_residual, p.axis_ratio_tol, p.size_tol, p.min_points) == (700, 0.3, 0.2, 4)


@pytest.mark.parametrize("changes,words", [
    (dict(block_size=12), "block_size must be odd"),
    (dict(gamma=0), "gamma must be > 0"),
    (dict(gamma=-0.5), "gamma must be > 0"),
    (dict(canny_aperture=4), "canny_aperture must be 3, 5 or 7"),
    (dict(size_tol=-0.1), "size_tol must be in [0, 1)"),
    (dict(axis_ratio_tol=-1), "axis_ratio_tol"),
    (dict(median_ksize=4), "median_ksize must be odd"),
    (dict(canny_low=400), "canny_low must not exceed canny_high"),
    (dict(method="magic"), "method must be one of"),
    (dict(min_points=3), "min_points"),
    (dict(edge_min_contrast=0), "edge_min_contrast must be > 0"),
    (dict(edge_rays=4), "edge_rays must be within 8..720"),
    (dict(edge_max_size_change=1.0), "edge_max_size_change must be in (0, 1)"),
    (dict(outlier_factor=1.0), "outlier_factor must be > 1"),
    (dict(max_outliers=5), "max_outliers must be within 0..4"),
    (dict(pair_size_tol=0.0), "pair_size_tol must be in (0, 1)"),
])
def test_params_rejects_impossible_values(changes, words):
    with pytest.raises(ValueError, match="invalid parameters") as e:
        Params(**changes)
    assert words in str(e.value) and "\n" not in str(e.value)


def test_params_json_round_trip_is_exact():
    p = Params(gamma=0.8123456789, block_size=11, method="robust", extra={"k": [1, 2]})
    assert Params.from_json(p.to_json()) == p


def test_params_overrides_from_strings():
    p = Params().with_overrides(["gamma=0.8", "block_size=11", "method=robust", "canny_low=150"])
    assert (p.gamma, p.block_size, p.method, p.canny_low) == (0.8, 11, "robust", 150.0)
    with pytest.raises(ValueError, match="unknown parameter 'gama'"):
        Params().with_overrides(["gama=0.8"])
    with pytest.raises(ValueError, match="block_size must be int"):
        Params().with_overrides(["block_size=11.5"])
    with pytest.raises(ValueError, match="name=value"):
        Params().with_overrides(["gamma"])


def test_a_recording_made_before_the_robust_thresholds_were_parameters_replays_with_todays_values():
    """Params stored before a field existed restore with its default: the value the code used."""
    old = {k: v for k, v in Params().to_dict().items() if not k.startswith(("edge_", "outlier_"))}
    restored = Params.from_dict(old)
    assert restored == Params()
    assert (restored.edge_rays, restored.outlier_min_px, restored.max_outliers) == (96, 0.75, 2)


def test_a_recording_that_predates_a_switch_replays_with_the_method_as_it_was():
    old = Params().to_dict()
    for name in BEFORE_THEY_EXISTED:
        del old[name]
    p = Params.from_recorded(json.dumps(old))
    assert all(getattr(p, k) == v for k, v in BEFORE_THEY_EXISTED.items())
    assert Params.from_recorded(Params().to_json()) == Params()  # a new recording names them all
