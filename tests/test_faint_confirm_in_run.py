"""A faint rim the still run has found is held on its next stacked frames to one cell's gate
(hysteresis): the same window, a lower gate, more finds of a rim that is there, at its centre."""

from __future__ import annotations

from statistics import NormalDist
from types import SimpleNamespace

import numpy as np
from test_visibility_faint_gate import _disc

from ccs_pose.params import Params
from ccs_pose.robust.faint import _run_found, find_rim, measure_rim, search_and_gate
from ccs_pose.stack import Stack


def test_a_confirmed_rim_gets_one_cells_gate_over_the_same_window():
    shift, gate = search_and_gate(30.0, 30.0, 0.8, 1e-3)
    c_shift, c_gate = search_and_gate(30.0, 30.0, 0.8, 1e-3, confirmed=True)
    assert c_shift == shift
    assert abs(c_gate - NormalDist().inv_cdf(1 - 1e-3)) < 1e-12 and c_gate < gate - 0.5


def test_a_confirmed_faint_rim_is_found_more_often_and_where_it_is():
    p = Params()
    centre = np.array([80.3, 79.6])  # the pose's prediction, a fraction of a pixel off
    found = {False: [], True: []}
    for s in range(24):
        img = _disc(1.05, 8.0, 40 + s)  # a step of about 3.5 σ on its true ellipse
        for confirmed in found:
            found[confirmed].append(find_rim(img, (0, 0), (centre, (30.0, 30.0), 0.0), 8.0, 0.8, p,
                                             confirmed=confirmed))
    hits = {k: [f for f in v if f is not None] for k, v in found.items()}
    assert len(hits[True]) >= len(hits[False]) + 4
    assert all(np.hypot(*(f[0] - 80.0)) < 2.5 for f in hits[True])


def test_only_a_rim_the_run_found_is_confirmed():
    def look(stack, frames=8):
        return SimpleNamespace(scene=SimpleNamespace(stack=stack), p=Params(stack_frames=frames))

    crops = ((0, 0, np.zeros((4, 4), np.uint8)),)
    run = Stack(crops, ((10, 40.0, 1.0, 2),))
    assert _run_found(look(run), 10) and not _run_found(look(run), 1)
    assert not _run_found(look(run, frames=1), 10)  # a frame run alone
    assert not _run_found(look(None), 10) and not _run_found(look(Stack(crops)), 10)


def test_noise_alone_passes_one_cells_gate_at_about_the_searchs_cells_times_the_rate():
    """What a confirmed search costs where no rim is: the window's max passes one cell's gate as often
    as the search's cells make it (here asked at 5 %: every trial or nearly); it is asked only of a rim
    the run has already found at the whole search's gate."""
    shift, gate = search_and_gate(30.0, 30.0, 0.3, 0.05, confirmed=True)
    hits = sum(measure_rim(_disc(0.0, 8.0, 300 + s), (0, 0), np.array([80.0, 80.0]), (30.0, 30.0), 0.0, 8.0,
                           gate, None, shift) is not None for s in range(30))
    assert 1 <= hits <= 20
