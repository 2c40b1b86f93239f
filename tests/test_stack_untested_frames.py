"""A still run keeps its stack through a frame that cannot tell (too few circles) and through one
frame whose circles alone seem to move; two such in a row, or a jumped crop, still end it."""
import numpy as np

from ccs_pose.params import Params
from ccs_pose.stack import MAX_UNSEEN, Stacker, make_stacker
from ccs_pose.trace import Trace

from drawing import dim_trace

TRUTH = {c: np.array([100.0 + 10 * c, 200.0 - 7 * c]) for c in range(3, 10)}


def _trace(centres: dict[int, np.ndarray], x0: int = 0, sigma: float = 0.7) -> Trace:
    """A dim frame's trace: its crop at x0, these circles found, a DC bore of 15 px expected."""
    return dim_trace(centres, sigma, x0, large_px=15.0)


def _stacker(**switches: int) -> Stacker:
    s = make_stacker(Params(method="robust", stack_frames=8, **switches))
    assert s is not None
    return s


def _run(s: Stacker, frames: list[Trace]) -> list[int]:
    """Each frame's stack length for the next frame (0: none)."""
    out = []
    for seq, tr in enumerate(frames):
        s.before(seq)
        st = s.after(tr, seq)
        out.append(len(st) if st else 0)
    return out


def test_a_frame_that_found_nothing_keeps_a_still_run():
    """In the dark a frame alone finds no circles: the run takes its crop and goes on; before the
    switch the run started over, and a crop that jumped by more than a bore's radius still ends it."""
    still = [_trace(TRUTH), _trace({}), _trace(TRUTH), _trace(TRUTH)]
    assert _run(_stacker(), still) == [1, 2, 3, 4]
    assert _run(_stacker(stack_hold_unseen=0), still) == [1, 0, 1, 2]
    jumped = [_trace(TRUTH), _trace({}, x0=20), _trace(TRUTH)]
    assert _run(_stacker(), jumped) == [1, 0, 1]


def test_no_more_than_max_unseen_frames_in_a_row_join():
    blind = [_trace(TRUTH)] + [_trace({})] * (MAX_UNSEEN + 1) + [_trace(TRUTH)]
    assert _run(_stacker(), blind) == [1, *range(2, MAX_UNSEEN + 2), 0, 1]


def test_one_frame_that_seems_to_move_keeps_the_run_and_two_end_it():
    """The sleeves found together 2.5 px off (a dark frame's now and then): one such frame joins
    untested and leaves the run's mean alone, so the next still frame passes; two in a row are a move."""
    off = {c: v + ((2.5, 0.0) if c >= 5 else (0.0, 0.0)) for c, v in TRUTH.items()}
    once = [_trace(TRUTH), _trace(TRUTH), _trace(off), _trace(TRUTH), _trace(TRUTH)]
    assert _run(_stacker(), once) == [1, 2, 3, 4, 5]
    assert _run(_stacker(stack_confirm_move=0), once) == [1, 2, 1, 1, 2]  # before: two restarts
    moved = {c: v + (4.0, 0.0) for c, v in TRUTH.items()}
    twice = [_trace(TRUTH), _trace(TRUTH), _trace(moved), _trace(moved), _trace(moved)]
    assert _run(_stacker(), twice) == [1, 2, 3, 1, 2]


def test_a_restored_stack_carries_its_untested_frames():
    s = _stacker()
    _run(s, [_trace(TRUTH), _trace({})])
    state = s.state(2)
    assert state is not None and state["unseen"] == 1
    grays = {m[0]: np.zeros((m[4], m[3]), np.uint8) for m in state["members"]}
    r = _stacker()
    assert r.restore(state, 2, grays) and r.state(2) == state
    for x in (s, r):  # a second blind frame still joins, a third would not
        x.before(2)
        assert len(x.after(_trace({}), 2)) == 3
