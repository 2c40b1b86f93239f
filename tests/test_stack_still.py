"""A still socket's stack (live) is not ended by how its circles were measured: a circle measured
another way, one wrong circle, and a frame whose crop jumped (a socket that moved) runs alone."""

from __future__ import annotations

import numpy as np

from ccs_pose import Params
from ccs_pose import trace as T
from ccs_pose.frame import Rect
from ccs_pose.stack import Stack, Stacker, make_stacker

from drawing import stack_sizes

SPOTS = ((10.0, 10.0), (20.0, 10.0), (15.0, 20.0), (8.0, 22.0), (24.0, 22.0))


def _look(moves: dict[int, tuple[float, float]] | None = None, sources: dict[int, str] | None = None,
          dx: float = 0.0) -> T.Trace:
    """A dim crop with five circles at SPOTS (+ dx), each σ 0.3 px; ``moves`` shifts single circles,
    ``sources`` says how each was measured (else 'edges')."""
    tr = T.Trace(frame="f", params=Params(), crop=Rect(5, 5, 35, 35))
    tr.images = {"gray": np.zeros((30, 30), np.uint8)}
    for cid, (u, v) in enumerate(SPOTS, start=5):
        du, dv = (moves or {}).get(cid, (0.0, 0.0))
        tr.fits.append(T.EllipseFit(-1, 0, (u + dx + du, v + dv), (3.0, 3.0), 0.0, None, None, None, None,
                                    (sources or {}).get(cid, "edges")))
        tr.circles[cid] = len(tr.fits) - 1
    tr.notes = {"centre_sigma_px": {str(c): 0.3 for c in tr.circles}}
    return tr


def test_a_circle_measured_another_way_does_not_end_the_stack():
    # two sleeves found by their pins' blobs for three frames, then on their rims' edges 3 px away
    # (each way has its own offset from the true centre): the socket has not moved
    blob = {5: "pin", 6: "pin"}
    looks = [_look(sources=blob) for _ in range(3)] + [_look(moves={5: (3.0, 0.0), 6: (3.0, 0.0)})] * 3
    assert stack_sizes(Stacker(8, 1.0, by_mean=True, by_source=True), looks) == [0, 0, 2, 3, 4, 5]
    assert stack_sizes(Stacker(8, 1.0, by_mean=True), looks)[4] == 0, "one mean a circle: a restart"


def test_one_wrong_circle_neither_ends_the_stack_nor_drags_its_mean():
    looks = [_look() for _ in range(3)] + [_look(moves={7: (40.0, -30.0)})] + [_look() for _ in range(2)]
    robust = Stacker(8, 1.0, by_mean=True, by_source=True, robust=True)
    assert stack_sizes(robust, looks) == [0, 0, 2, 3, 4, 5]
    assert np.allclose(robust._centres["7:edges"], SPOTS[2]), "the wrong circle was averaged in"
    assert stack_sizes(Stacker(8, 1.0, by_mean=True, by_source=True), looks)[4] == 0


def test_a_socket_that_moved_still_ends_the_stack_with_the_robust_test():
    # every circle moved 3 px: no circle is an outlier of the others' motion
    looks = [_look() for _ in range(3)] + [_look(dx=3.0)] * 2
    assert stack_sizes(Stacker(8, 1.0, by_mean=True, by_source=True, robust=True), looks) == [0, 0, 2, 3, 0]


def test_a_crop_that_jumped_by_more_than_a_bore_radius_is_not_averaged():
    stack = Stack(((100, 200, np.zeros((120, 160), np.float32)),))
    assert not stack.moved(104, 197, 150, 126, radius_px=15.0), "the boxes of a still socket wander a few px"
    assert stack.moved(130, 200, 160, 120, radius_px=15.0)


def test_a_stack_held_by_source_is_restored_from_its_recorded_state():
    p = Params(stack_frames=8)
    live = make_stacker(p)
    assert live is not None and live.by_source and live.robust
    looks = [_look(sources={5: "pin"}) for _ in range(4)]
    stack_sizes(live, looks)
    state = live.state(4)
    assert state is not None and "5:pin" in state["centres"] and state["counts"]["5:pin"] == 4
    again = make_stacker(p)
    grays = {m[0]: np.zeros((m[4], m[3]), np.uint8) for m in state["members"]}
    assert again.restore(state, 4, grays)
    assert again.state(4) == state
    tr = _look(sources={5: "pin"}, moves={5: (0.2, 0.0)})
    assert again.after(tr, 4) is not None and live.after(tr, 4) is not None
    assert again.state(5) == live.state(5)
