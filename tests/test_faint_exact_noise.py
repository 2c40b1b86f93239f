"""A faint rim's step in units of its own noise σ, and a still run ended by a crop that grew."""

import numpy as np

from ccs_pose.params import BEFORE_THEY_EXISTED, Params
from ccs_pose.robust.faint import measure_rim, rim_step, search_and_gate
from ccs_pose.stack import Stack


def _noise(seed: int) -> np.ndarray:
    return np.random.default_rng(seed).standard_normal((140, 140)).astype(np.float32)


def test_the_exact_noise_makes_a_rim_free_step_scatter_by_one_sigma():
    """On white noise the step on a fixed ellipse scatters by 1 σ when held to its exact norm; counted
    as if every sample's pixel were independent, it scatters by about 0.9 (the gate claims more σ
    than the step has)."""
    centre = np.array([70.3, 69.6])
    exact = [rim_step(_noise(s), (0, 0), centre, (28.0, 22.0), 15.0, 1.0, exact_noise=True)[0] for s in range(150)]
    counted = [rim_step(_noise(s), (0, 0), centre, (28.0, 22.0), 15.0, 1.0)[0] for s in range(150)]
    assert 0.9 < np.std(exact) < 1.1
    assert np.std(counted) < 0.95 * np.std(exact)


def test_the_exact_noise_holds_the_search_to_its_false_alarm_rate():
    """Pure noise passes the gate of a search set for a 5 % false-alarm rate no more than that often."""
    shift, gate = search_and_gate(22.0, 28.0, 0.4, 0.05)
    hits = sum(measure_rim(_noise(500 + s), (0, 0), np.array([70.0, 70.0]), (28.0, 22.0), 15.0, 1.0, gate, None,
                           shift, None, True) is not None for s in range(60))
    assert hits <= 6


def test_a_crop_grown_about_its_centre_is_a_move_by_its_corners():
    """A socket that came nearer keeps its crop's centre but grows its crop: the centre alone does not
    see it, its corners do; a still socket's few px of box jitter is no move either way."""
    stack = Stack(((100, 100, np.zeros((80, 100), np.uint8)),))
    assert not stack.moved(75, 80, 150, 120, 25.0)  # centre unchanged, 25 px wider each way
    assert stack.moved(75, 80, 150, 120, 25.0, corners=True)
    assert not stack.moved(102, 99, 97, 82, 25.0, corners=True)


def test_the_new_switches_are_off_before_they_existed():
    """Recordings made before them replay with each off (``BEFORE_THEY_EXISTED``)."""
    for name in ("faint_exact_noise", "dark_pins_plane_pose", "stack_moved_by_corners"):
        assert BEFORE_THEY_EXISTED[name] == 0 and getattr(Params(), name) == 1


def test_a_pin_blob_gate_rises_with_its_window_and_is_the_fixed_one_without_a_rate():
    """A pin looked for in a small window needs less than the fixed 5 σ at a 1e-3 false-alarm rate,
    one looked for in a wider window more than a narrow one; with no rate the fixed gate stands."""
    from types import SimpleNamespace

    from ccs_pose.robust.pins import gate

    def look(rate: float) -> SimpleNamespace:
        return SimpleNamespace(p=Params(dark_pin_false_alarm=rate), scene=SimpleNamespace(large_px=20.0))

    narrow, wide = gate(look(1e-3), 3.0), gate(look(1e-3), 8.0)
    assert 3.0 < narrow < wide < Params().dark_pin_sigmas
    assert gate(look(0.0), 3.0) == Params().dark_pin_sigmas
