"""The recording format (format 3): a replay of what was recorded equals the live run, for both
methods, with and without tracking and depth, on every lighting condition; a replay that
needs pixels the recording lacks says so instead of computing on them; depth steps."""

from __future__ import annotations

import dataclasses
import json
import zlib
from pathlib import Path

import numpy as np
import pytest
from sessions import record_to

from ccs_pose import Params, run
from ccs_pose.frame import DEPTH_STEP_MM, Frame, quantise_depth
from ccs_pose.geometry import rotation_from_euler_deg
from ccs_pose.reach import OUTSIDE_RECORDING, read_region
from ccs_pose.sim import render
from ccs_pose.sim.lighting import CONDITIONS
from ccs_viz.reading.rrd import open_recording
from ccs_viz.recording import log
from ccs_viz.recording.recorder import record_recording, run_pipeline
from ccs_viz.recording.sinks import SinkOptions, open_session
from ccs_viz.reports.diff import diff_runs


@pytest.fixture(scope="module")
def frames() -> list[Frame]:
    """Six frames of a short approach, every lighting condition among them."""
    out = []
    for k in range(6):
        R = rotation_from_euler_deg(4.0 - k, 8.0 - 2.5 * k, 3.0)
        t = np.array([6.0 - k, -4.0 + 0.5 * k, 420.0 - 12.0 * k])
        out.append(render(R, t, CONDITIONS[k % len(CONDITIONS)], 100 + k, name=f"f{k}", index=k,
                          timestamp_s=k / 30))
    return out


def _record(path: Path, frames: list[Frame], params: Params):
    return record_to(path, frames, params)


def _replay(path: Path, params: Params):
    s = open_session(SinkOptions(save=path.with_suffix(".replay.rrd")), "test", None)
    try:
        with open_recording(path) as rec:
            return record_recording(rec, s.rec, params)
    finally:
        s.close()


@pytest.mark.parametrize("method", ["robust", "thesis"])
@pytest.mark.parametrize("track", [0, 1])
@pytest.mark.parametrize("depth", [True, False])
def test_replay_equals_live(tmp_path, frames, method, track, depth):
    conds = {f.truth.condition for f in frames}
    assert conds == set(CONDITIONS)
    if not depth:
        frames = [dataclasses.replace(f, depth_mm=None) for f in frames]
    params = Params(method=method, track=track)
    live = _record(tmp_path / "live.rrd", frames, params)
    again = _replay(tmp_path / "live.rrd", params)
    assert again.frames == live.frames == len(frames)
    if method == "robust" and depth:
        assert live.status["ok"] >= 4, live.status  # the frames exercise the depth samplers
    diffs = diff_runs(live.results, again.results)
    assert all(d.agree for d in diffs), [d.changes for d in diffs if not d.agree]
    for s in live.results:  # the tracker's state too, when tracking
        assert live.results[s].get("track") == again.results[s].get("track")


def test_recording_of_the_compressed_forms_still_replays_exactly(tmp_path, frames, monkeypatch):
    """The recordings made before the raw forms (the image region a PNG, the depth's bytes
    zlib'd: ``steps-u16d8-zlib``) replay exactly, and their frames read back bit for bit."""
    encode_raw = log.encode_raw

    def compressed(frame, *args):
        row = encode_raw(frame, *args)
        v = dict(row.values)
        meta = json.loads(v["meta"])
        x1, y1, x2, y2 = meta["image_region"]
        v.pop("image_bgr")
        v["image_png"] = log._arrow_bytes(log.encode_png(frame.image[y1:y2, x1:x2]))
        x1, y1, x2, y2 = meta["depth_region"]
        enc, (blob,) = log.encode_depth(frame.depth_mm[y1:y2, x1:x2], frame.depth_step_mm)
        assert enc.startswith("steps-u16d8-raw:")
        counts, marks = log._unpack_d8(blob, x2 - x1, y2 - y1, compressed=False)
        v["depth_encoding"] = enc.replace("-raw:", "-zlib:")
        v["depth_zlib"] = log._arrow_bytes(log._pack_d8(counts, marks, compress=True))
        return log.RawRow(v, row.context)

    monkeypatch.setattr(log, "encode_raw", compressed)
    params = Params(track=1)
    live = _record(tmp_path / "old.rrd", frames, params)
    monkeypatch.undo()
    with open_recording(tmp_path / "old.rrd") as rec:
        by_name = {f.name: f for f in frames}
        for got in rec.frames():  # a frame the writer was too busy for is not among them
            f = by_name[got.frame.name]
            st = got.frame.stored
            assert set(st.blobs) >= {"image_png", "depth_zlib"} and "image_bgr" not in st.blobs
            r = st.image
            assert got.frame.image[r.y1:r.y2, r.x1:r.x2].tobytes() == f.image[r.y1:r.y2, r.x1:r.x2].tobytes()
            r = st.depth
            assert got.frame.depth_mm[r.y1:r.y2, r.x1:r.x2].tobytes() == f.depth_mm[r.y1:r.y2, r.x1:r.x2].tobytes()
    again = _replay(tmp_path / "old.rrd", params)
    assert again.frames >= 3  # the slower encoding here may leave the writer a frame behind
    diffs = diff_runs({s: live.results[s] for s in again.results}, again.results)
    assert all(d.agree for d in diffs), [d.changes for d in diffs if not d.agree]


def test_recording_is_small(tmp_path, frames):
    """Everything logged, 1280×720 with depth: well under half a megabyte a frame."""
    path = tmp_path / "live.rrd"
    _record(path, frames, Params())
    assert path.stat().st_size / len(frames) < 500_000


def test_watching_the_reads_changes_no_result(frames):
    p = Params()
    for f in frames[:3]:
        a, b = run(f, p).to_result(), run_pipeline(f, p).to_result()
        a.pop("timings_ms"), b.pop("timings_ms")
        assert a == b


def test_reads_lie_inside_the_a_priori_region(frames):
    """``read_region`` bounds what both methods read, the flange's samples included."""
    for method in ("robust", "thesis"):
        p = Params(method=method)
        for f in frames:
            need = read_region(f.rects, *f.size, p)
            reads = run_pipeline(f, p).reads
            for key, got, have in (("image", reads.image, need.image), ("depth", reads.depth, need.depth)):
                if got is not None:
                    x1, y1, x2, y2 = got.as_list()
                    assert have.x1 <= x1 and have.y1 <= y1 and x2 <= have.x2 and y2 <= have.y2, (method, key)


def test_other_parameters_replay_as_live_or_report_the_frame_outside(tmp_path, frames, monkeypatch):
    """Recorded with no margin beyond what the run read, a replay whose pose (so whose depth
    samples) moves either finds every pixel it reads and gives the live run's result with the
    new parameters, or fails the frame as outside the recording with where it read."""
    def reads_only(frame, trace):
        return trace.reads.image, trace.reads.depth

    monkeypatch.setattr(log, "stored_regions", reads_only)
    path = tmp_path / "tight.rrd"
    _record(path, frames, Params(track=0))  # no tracker: each frame's result is its own
    monkeypatch.undo()
    changed = Params(track=0, rim_depth_mm=4.0, depth_noise_cell_px=8)
    again = _replay(path, changed)
    truth = {k: run_pipeline(f, changed).to_result() for k, f in enumerate(frames)}
    outside = [s for s, r in again.results.items() if r["status"] == OUTSIDE_RECORDING]
    assert outside, "the moved samples should leave a recording of the reads alone"
    for s, r in again.results.items():
        if s in outside:
            assert "the recording holds" in r["reason"]
        else:
            assert all(d.agree for d in diff_runs({s: truth[s]}, {s: r}))
    same = _replay(path, Params(track=0))  # with the recorded parameters it reads what was read
    assert all(r["status"] != OUTSIDE_RECORDING for r in same.results.values())


def test_depth_is_in_steps_once_and_stays_so(frames):
    d = frames[0].depth_mm
    ok = np.isfinite(d)
    k = d[ok] / np.float32(DEPTH_STEP_MM)
    assert np.array_equal(np.rint(k), np.rint(k)) and np.max(np.abs(k - np.rint(k))) < 1e-3
    again = quantise_depth(d.copy())
    assert again.tobytes() == d.tobytes()  # a second rounding changes no bit
    g = dataclasses.replace(frames[0], name="again")
    assert g.depth_mm.tobytes() == d.tobytes()


def test_depth_encoding_gives_back_every_bit():
    rng = np.random.default_rng(3)
    d = quantise_depth((rng.random((40, 60)) * 900 + 100).astype(np.float32))
    d[0, :4] = [np.nan, np.inf, -np.inf, 0.0]
    d[1, :2] = [-3.2, 5e7]
    enc, blobs = log.encode_depth(d, DEPTH_STEP_MM)
    assert enc.startswith("steps-i32-zlib")  # a negative depth: not a uint16 count
    assert log.decode_depth(enc, blobs, 60, 40).tobytes() == d.tobytes()
    d[1, :2] = [np.nan, 6553.5]
    enc, blobs = log.encode_depth(d, DEPTH_STEP_MM)
    assert enc.startswith("steps-u16d8-raw") and log.decode_depth(enc, blobs, 60, 40).tobytes() == d.tobytes()
    raw = (rng.random((10, 10)) * 900).astype(np.float32)  # not in steps (a format-2 frame): the float's bits
    enc, blobs = log.encode_depth(raw, 0.0)
    assert enc == "float32-zlib" and log.decode_depth(enc, blobs, 10, 10).tobytes() == raw.tobytes()
    with pytest.raises(ValueError, match="needs"):
        log.decode_depth(enc, blobs, 11, 10)


def test_depth_in_one_byte_differences_gives_back_every_bit_and_old_blobs_still_read():
    """The byte-per-difference form: smooth depth, steps of every size (escaped ones), holes,
    a -0.0 (which no count gives back: the float's form), and the two-byte form of the
    recordings made before it; a damaged blob is a ValueError, never a wrong depth."""
    rng = np.random.default_rng(5)
    for shape in ((1, 1), (3, 200), (97, 61)):
        d = quantise_depth((400 + np.cumsum(rng.normal(0, 0.4, shape), axis=1)).astype(np.float32))
        d.flat[rng.integers(0, d.size, d.size // 7)] = np.nan
        d.flat[rng.integers(0, d.size, 3)] = quantise_depth(rng.uniform(0, 6500, 3).astype(np.float32))
        d.flat[0] = 6553.5
        enc, blobs = log.encode_depth(d, DEPTH_STEP_MM)
        assert enc.startswith("steps-u16d8-raw:")
        assert log.decode_depth(enc, blobs, shape[1], shape[0]).tobytes() == d.tobytes()
        counts = np.rint(np.nan_to_num(d) * np.float32(1 / DEPTH_STEP_MM)).astype(np.uint16)
        marks = np.isnan(d).astype(np.uint8)
        zenc, zblobs = log.encode_depth(d, DEPTH_STEP_MM, compress=True)  # --raw full, and the recordings before
        assert zenc.startswith("steps-u16d8-zlib:") and (d.size < 1000 or len(zblobs[0]) < len(blobs[0]))
        assert log.decode_depth(zenc, zblobs, shape[1], shape[0]).tobytes() == d.tobytes()
        with pytest.raises(ValueError, match="needs"):
            log.decode_depth(enc, [blobs[0][:-1]], shape[1], shape[0])
        old = log._pack(counts, marks)  # what recordings before the one-byte form hold
        assert log.decode_depth(f"steps-u16-zlib:{DEPTH_STEP_MM!r}", [old], shape[1], shape[0]).tobytes() == d.tobytes()
    d[0, 0] = -0.0
    enc, blobs = log.encode_depth(d, DEPTH_STEP_MM)
    assert enc == "float32-zlib" and log.decode_depth(enc, blobs, 61, 97).tobytes() == d.tobytes()
    enc, (blob,) = log.encode_depth(np.abs(d), DEPTH_STEP_MM)
    for bad in (blob[:-5], blob[:9], b"\xff\xff\xff\x7f" + blob[4:]):
        with pytest.raises((ValueError, zlib.error)):
            log.decode_depth(enc, [bad], 61, 97)


# ----------------------------------------------------------------------------- clip and folders
def _invoke(*args: str):
    from click.testing import CliRunner

    from ccs_viz.cli import cli

    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


@pytest.fixture(scope="module")
def session(tmp_path_factory, frames) -> Path:
    """Six frames, robust with tracking and the thesis method beside it."""
    path = tmp_path_factory.mktemp("session") / "session.rrd"
    _record(path, frames, Params(track=1))
    return path


def test_clip_is_self_contained_and_replays_exactly(tmp_path, session):
    out = tmp_path / "bug.rrd"
    res = _invoke("clip", str(session), "--frames", "2:5", "-o", str(out))
    assert res.exit_code == 0 and "3 of 6 frames (2..4)" in res.output, res.output
    with open_recording(session) as a, open_recording(out) as b:
        full, part = [r.frame for r in a.frames()], [r.frame for r in b.frames()]
        assert b.params == a.params and b.runtime == a.runtime and "clip: frames 2:5" in b.properties["note"]
        assert [r["frame"] for r in b.results().values()] == ["f2", "f3", "f4"]
    assert [f.name for f in part] == ["f2", "f3", "f4"]
    assert part[0].stored.context == full[2].stored.context  # the JPEG as recorded, not re-encoded
    assert part[0].stored.tracker == full[2].stored.tracker and part[0].stored.tracker["x"] is not None
    res = _invoke("replay", str(out), "-o", str(tmp_path / "again.rrd"), "--compare")
    assert res.exit_code == 0 and "3 frames: 0 differ, 3 agree" in res.output, res.output
    res = _invoke("clip", str(session), "--frames", "-2:", "-o", str(tmp_path / "last.rrd"))
    assert res.exit_code == 0 and "2 of 6 frames (4..5)" in res.output, res.output


@pytest.mark.parametrize("spec, message", [("4:2", "selects none of the 6 frames"), ("a:b", "as in Python slices"),
                                           ("::0", "step cannot be 0"), ("99", "selects none")])
def test_clip_bad_slice_is_one_line_error(tmp_path, session, spec, message):
    from ccs_viz.errors import UserError
    from ccs_viz.reading.clip import clip as write_clip

    with pytest.raises(UserError, match=message):
        write_clip(session, tmp_path / "x.rrd", spec)
    assert not (tmp_path / "x.rrd").exists()


def test_replay_folder_compare_is_a_regression_suite(tmp_path, session):
    suite = tmp_path / "suite"
    suite.mkdir()
    _invoke("clip", str(session), "--frames", ":3", "-o", str(suite / "a.rrd"))
    (suite / "old.rrd").write_bytes((Path(__file__).parent / "data" / "format2.rrd").read_bytes())
    from ccs_viz.reading.rrd import open_recording
    from ccs_viz.runtime import runtime

    with open_recording(suite / "old.rrd") as rec:  # the fixture's libraries may not be these
        tol = [] if rec.runtime == runtime() else ["--tol-mm", "0.5", "--tol-deg", "0.5", "--tol-px", "0.5"]
    res = _invoke("replay", str(suite), "--compare", *tol)
    assert res.exit_code == 0 and "2 recordings, 5 frames: all agree" in res.output, res.output
    res = _invoke("replay", str(suite), "--compare", *tol, "--set", "method=thesis")  # --set applies to every one
    assert res.exit_code == 1 and "(a.rrd, old.rrd)" in res.output, res.output
    (suite / "broken.rrd").write_bytes(b"not a recording")
    res = _invoke("replay", str(suite), "--compare")
    assert res.exit_code == 1, res.output
    row = next(line for line in res.output.splitlines() if line.startswith("broken.rrd"))
    assert "unreadable: not a Rerun 0.41 recording" in row
    from ccs_viz.errors import UserError

    with pytest.raises(UserError, match="with --compare"):  # one line, exit 2, from ccs-viz's main
        _invoke("replay", str(suite))
