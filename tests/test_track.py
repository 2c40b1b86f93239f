"""The live tracker: smoother than single frames, rejects a misread frame, follows a real move."""

import numpy as np

from ccs_pose.geometry import R_from_rvec, rotation_angle_deg, rotation_from_euler_deg
from ccs_pose.params import Params
from ccs_pose.trace import Pose, Trace
from ccs_pose.track import Tracker


def _trace(i: int, R, t, cov=None, ok=True) -> Trace:
    tr = Trace(frame=f"{i:04d}", params=Params(method="robust"))
    if ok:
        cov = np.diag([np.radians(0.3) ** 2] * 3 + [0.5**2] * 3) if cov is None else cov
        tr.pose = Pose(R=R, t_mm=np.asarray(t, float), reprojection_px=0.1, robot={}, covariance=cov)
        tr.status = "ok"
    return tr


def _noisy(rng, R, t):
    dR = R_from_rvec(rng.normal(0, np.radians(0.3), 3))
    return dR @ R, t + rng.normal(0, 0.5, 3)


def _tracking(trk: Tracker, rng, R, t, n: int) -> Tracker:
    """``trk`` after ``n`` noisy frames (0 .. n-1) of a socket standing at (R, t)."""
    for i in range(n):
        trk.update(_trace(i, *_noisy(rng, R, t)))
    return trk


def test_track_is_smoother_than_single_frames():
    rng = np.random.default_rng(1)
    R0, t0 = rotation_from_euler_deg(3, -2, 1), np.array([5.0, -3.0, 350.0])
    trk = Tracker(process_t_mm=0.05, process_rot_deg=0.02)
    raw, smooth = [], []
    for i in range(60):
        R, t = _noisy(rng, R0, t0)
        st = trk.update(_trace(i, R, t))
        raw.append(np.linalg.norm(t - t0))
        smooth.append(np.linalg.norm(st.t_mm - t0))
    assert np.mean(smooth[20:]) < 0.5 * np.mean(raw[20:])
    assert rotation_angle_deg(st.R, R0) < 0.2
    assert np.all(st.sigma_t_mm < 0.5)


def test_track_rejects_a_misread_frame_and_follows_a_real_move():
    rng = np.random.default_rng(2)
    R0, t0 = np.eye(3), np.array([0.0, 0.0, 300.0])
    trk = _tracking(Tracker(max_misses=3), rng, R0, t0, 10)
    jump = trk.update(_trace(10, R0, t0 + [0, 0, 40.0]))
    assert jump.status == "outlier" and jump.mahalanobis2 > 22
    assert abs(jump.t_mm[2] - 300) < 1.5, "the outlier is not fused"
    assert trk.update(_trace(11, R0, t0, ok=False)).status == "coasting"
    states = [trk.update(_trace(12 + k, R0, t0 + [0, 0, 40.0])).status for k in range(5)]
    assert "lost" in states and states[-1] in ("started", "tracking")
    assert abs(trk.x[5] - 340) < 1.5


def test_tracked_frames_skip_the_search_and_keep_the_accuracy():
    """Live: the tracked pose predicts the circles, so the contours and the match are skipped."""
    from ccs_pose import run
    from ccs_pose.sim import SimSource

    params = Params()
    with SimSource(trajectory="approach", frames=12, seed=5) as src:
        frames = list(src)
    trk, prior, skipped, errs = Tracker(params.track_process_mm, params.track_process_deg), None, 0, []
    for f in frames:
        tr = run(f, params, prior)
        skipped += tr.notes.get("match") == "skipped: circles predicted from the tracked pose"
        if tr.ok:
            errs.append(np.linalg.norm(tr.pose.t_mm - f.truth.t_mm))
        st = trk.update(tr)
        prior = st.prior
    assert skipped >= 8
    assert len(errs) >= 10 and np.median(errs) < 1.5


def test_two_agreeing_outliers_restart_the_track_and_a_lone_misread_does_not():
    """A socket that moved (two poses in a row that agree with each other, not with the track) is
    followed from the second; a single misread frame is still rejected, and a gap between the two
    (a frame with no pose) does not stop them confirming each other."""
    rng = np.random.default_rng(3)
    R0, t0 = np.eye(3), np.array([0.0, 0.0, 300.0])
    trk = _tracking(Tracker(restart_after=2), rng, R0, t0, 10)
    assert trk.update(_trace(10, R0, t0 + [0, 0, 40.0])).status == "outlier"  # a misread frame
    assert trk.update(_trace(11, *_noisy(rng, R0, t0))).status == "tracking"  # and the socket where it was
    assert trk.update(_trace(12, R0, t0 + [0, 25.0, 0])).status == "outlier"  # it moved ...
    assert trk.update(_trace(13, R0, t0, ok=False)).status == "coasting"
    moved = trk.update(_trace(14, *_noisy(rng, R0, t0 + [0, 25.0, 0])))  # ... and stays there
    assert moved.status == "restarted" and abs(moved.t_mm[1] - 25.0) < 1.5
    assert trk.update(_trace(15, *_noisy(rng, R0, t0 + [0, 25.0, 0]))).status == "tracking"


def test_a_restarting_tracker_snapshot_replays_the_pending_outlier():
    """A clip that starts between the two outliers replays the restart the live run made."""
    rng = np.random.default_rng(4)
    R0, t0 = np.eye(3), np.array([0.0, 0.0, 300.0])
    live = _tracking(Tracker(restart_after=2), rng, R0, t0, 6)
    live.update(_trace(6, R0, t0 + [30.0, 0, 0]))
    clip = Tracker(restart_after=2)
    clip.restore(live.snapshot())
    nxt = _trace(7, R0, t0 + [30.2, 0, 0])
    a, b = live.update(nxt), clip.update(nxt)
    assert a.status == b.status == "restarted" and np.array_equal(a.t_mm, b.t_mm)


def test_without_restart_after_the_track_waits_for_its_misses_as_before():
    trk = Tracker(max_misses=3)
    R0, t0 = np.eye(3), np.array([0.0, 0.0, 300.0])
    trk.update(_trace(0, R0, t0))
    states = [trk.update(_trace(1 + k, R0, t0 + [0, 0, 40.0])).status for k in range(5)]
    assert states[:3] == ["outlier"] * 3 and "restarted" not in states


def test_a_still_socket_is_averaged_by_the_still_random_walk_and_a_moving_one_followed():
    """While the stacker sees the socket still (``still=True``) the track averages the frames' noise
    far more than the general random walk lets it; frames not marked still are followed as before."""
    rng = np.random.default_rng(5)
    R0, t0 = np.eye(3), np.array([0.0, 0.0, 300.0])
    frames = [_noisy(rng, R0, t0) for _ in range(40)]
    err = {}
    for still in (False, True):
        trk = Tracker(still_process=(0.2, 0.05))
        states = [trk.update(_trace(i, R, t), still=still) for i, (R, t) in enumerate(frames)]
        err[still] = np.mean([np.linalg.norm(s.t_mm - t0) for s in states[20:]])
    assert err[True] < 0.5 * err[False]
    plain, aware = Tracker(), Tracker(still_process=(0.2, 0.05))
    for i, (R, t) in enumerate(frames[:10]):  # not marked still: the same track as without a still walk
        assert np.array_equal(plain.update(_trace(i, R, t)).t_mm, aware.update(_trace(i, R, t)).t_mm)
