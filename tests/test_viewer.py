"""The Rerun viewer: live sessions to .rrd, exact raw inputs, replay, compare, truncation, foreign files.

Headless throughout (files only, no viewer). One short simulated session is recorded once
per module and reused; each test copies what it cuts or rewrites.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from ccs_pose import Params, run
from ccs_pose.frame import Frame, Rect, Rectangles, Truth
from ccs_pose.sim import SimSource
from ccs_viz.cli import cli
from ccs_viz.errors import UserError
from ccs_viz.reading.rrd import is_complete, open_recording
from ccs_viz.recording import paths
from ccs_viz.recording.log import log_frame, log_session
from ccs_viz.recording.pointcloud import CloudSettings, socket_cloud
from ccs_viz.recording.sinks import SinkOptions, open_session
from ccs_viz.runtime import runtime, runtime_note

from drawing import draw_socket

FRAMES = 5


def invoke(*args: str):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


def cli_main(*args: str) -> subprocess.CompletedProcess:
    """The installed entry point, as a user runs it (one-line errors, exit codes)."""
    return subprocess.run([sys.executable, "-c", "from ccs_viz.cli import main; main()", *args],
                          capture_output=True, text=True, timeout=120, check=False)


def entities(path: Path) -> set[str]:
    from rerun.chunk import RrdReader

    return {c.entity_path.lstrip("/") for c in RrdReader(str(path)).stream()}


def results_without_timings(res: dict[int, dict]) -> dict[int, dict]:
    return {k: {kk: vv for kk, vv in v.items() if kk != "timings_ms"} for k, v in res.items()}


def stage_image(path: Path, stage: str) -> dict[int, bytes]:
    """Raw bytes of one crop stage image per frame, read back from a recording (an 8-bit gray
    ``Image``, or the PNG of the recordings made before)."""
    import cv2
    from rerun.chunk import RrdReader

    out: dict[int, bytes] = {}
    for c in RrdReader(str(path)).stream().filter(content="/" + paths.STAGES[stage]):
        rb = c.to_record_batch()
        seqs = rb.column("frame").to_pylist()
        if "Image:buffer" in rb.schema.names:
            for seq, buf in zip(seqs, rb.column("Image:buffer").to_pylist()):
                if buf:
                    out[seq] = bytes(buf[0])
        elif "EncodedImage:blob" in rb.schema.names:
            for seq, blob in zip(seqs, rb.column("EncodedImage:blob").to_pylist()):
                if blob:
                    out[seq] = cv2.imdecode(np.asarray(blob[0], np.uint8), cv2.IMREAD_UNCHANGED).tobytes()
    return out


@pytest.fixture(scope="module")
def session(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("live") / "session.rrd"
    res = invoke("live", "sim", "protocol", "--frames", str(FRAMES), "--save", str(out))
    assert res.exit_code == 0, res.output
    return out


# ----------------------------------------------------------------------------- live
def test_live_logs_every_stage_entity(session):
    found = entities(session)
    expected = {paths.CONTEXT, paths.RECTS, paths.IMAGE_ELLIPSES, paths.IMAGE_REPROJECTED, paths.IMAGE_DEPTH_SAMPLES,
                *paths.STAGES.values(),
                paths.CONTOURS, paths.ACCEPTED, paths.REJECTED, paths.SUBRECTS, paths.CENTRES, paths.REPROJECTED,
                paths.WORLD, paths.CAMERA, paths.POINTS, paths.SOCKET, paths.SOCKET_MODEL,
                *paths.POSITION.values(), *paths.ROTATION.values(), paths.CENTRES_FOUND, paths.REPROJECTION,
                paths.STAGE_MS, paths.STATUS_LOG, paths.RESULT, paths.NOTES,
                paths.DEPTH_VIEW, paths.RAW_FRAME,
                "__properties/" + paths.PROPERTY}
    assert expected <= found, f"missing: {sorted(expected - found)}"


def context_images(path: Path) -> list[tuple[np.ndarray, list[float]]]:
    """Each frame's context image (decoded) and its Transform3D scale, read back from a recording."""
    import cv2
    from rerun.chunk import RrdReader

    out = []
    for c in RrdReader(str(path)).stream().filter(content="/" + paths.CONTEXT):
        rb = c.to_record_batch()
        scales = rb.column("Transform3D:scale").to_pylist()
        for blob, scale in zip(rb.column("EncodedImage:blob").to_pylist(), scales):
            out.append((cv2.imdecode(np.asarray(blob[0], np.uint8), cv2.IMREAD_COLOR), scale[0]))
    return out


def test_context_image_is_half_size_and_scaled_onto_the_full_image(session, tmp_path):
    """The views' whole image is a JPEG of half the width and height, scaled by 2 so that it lies
    under the overlays in full-image pixels; ``--raw full`` keeps it at full size (scale 1); a
    replay of a recording made before (its context full size on camera/image) keeps its size."""
    w, h = 1280, 720  # the simulator's frames
    got = context_images(session)
    assert len(got) == FRAMES
    assert all(img.shape[:2] == (h // 2, w // 2) and scale == [2.0, 2.0, 2.0] for img, scale in got)
    full = tmp_path / "full.rrd"
    assert invoke("live", "sim", "protocol", "--frames", "2", "--raw", "full", "--save", str(full)).exit_code == 0
    assert all(img.shape[:2] == (h, w) and scale == [1.0, 1.0, 1.0] for img, scale in context_images(full))
    again = tmp_path / "again.rrd"
    res = invoke("replay", str(Path(__file__).parents[1] / "recordings" / "example.rrd"), "-o", str(again))
    assert res.exit_code == 0, res.output
    assert [(img.shape[1], scale) for img, scale in context_images(again)] == [(1280, [1.0, 1.0, 1.0])] * 2


def test_live_recording_carries_params_version_and_blueprint(session):
    from rerun.chunk import RrdReader

    from ccs_pose import __version__

    with open_recording(session) as rec:
        assert rec.params == Params()
        assert rec.version == __version__
        assert rec.runtime == runtime() and {"numpy", "opencv", "simd"} <= rec.runtime.keys()
        assert rec.truncated_at is None
        res = rec.results()
    assert sorted(res) == list(range(FRAMES))
    assert any(r["status"] == "ok" for r in res.values()), "the sim approach should give poses"
    assert RrdReader(str(session)).blueprints(), "the default layout must travel with the file"


def test_live_frames_replayed_are_the_frames_seen(session):
    """Raw inputs are exact: re-running the pipeline on the recorded frames gives the logged results."""
    with open_recording(session) as rec:
        logged = results_without_timings(rec.results())
        again = {r.seq: run(r.frame, rec.params).to_result() for r in rec.frames()}
    assert results_without_timings(again) == logged


def test_live_missing_dataset_is_one_line_error(tmp_path):
    p = cli_main("live", "folder", str(tmp_path / "nope"), "--frames", "1", "--save", str(tmp_path / "x.rrd"))
    assert p.returncode == 2
    assert p.stderr.count("\n") == 1 and p.stderr.startswith("ccs-viz: error:"), p.stderr


def test_live_without_sink_or_display_saves_into_recordings(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    p = subprocess.run([sys.executable, "-c", "from ccs_viz.cli import main; main()", "live", "--frames", "1"],
                       capture_output=True, text=True, cwd=tmp_path, env=env, timeout=120, check=False)
    assert p.returncode == 0, p.stderr
    files = list((tmp_path / "recordings").glob("session-*.rrd"))
    assert len(files) == 1 and str(files[0].relative_to(tmp_path)) in p.stdout + p.stderr


def test_live_ctrl_c_leaves_complete_file(tmp_path):
    out = tmp_path / "cut.rrd"
    proc = subprocess.Popen([sys.executable, "-c", "from ccs_viz.cli import main; main()", "live", "sim",
                             "--save", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline and (not out.exists() or out.stat().st_size < 2_000_000):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert "interrupted" in err
    with open_recording(out) as rec:
        assert rec.truncated_at is None, "Ctrl-C must leave the footer written"
        assert sum(1 for _ in rec.frames()) >= 1 and rec.incomplete == 0


# ----------------------------------------------------------------------------- raw inputs
def _odd_frames() -> list[Frame]:
    """Frames that stress the round trip: NaN/inf depth, no depth, a lower box alone, no boxes, truth."""
    a = draw_socket(rx=8, t=(5, -10, 350), name="nan-depth")
    d = a.depth_mm.copy()
    d[:40, :] = np.nan
    d[40:50, :7] = np.inf
    truth = Truth(np.eye(3), np.array([5.0, -10.0, 350.0]), "drawn", extra={"note": "x"})
    a = dataclasses.replace(a, depth_mm=d, truth=truth, index=7, timestamp_s=12.25)
    b = dataclasses.replace(draw_socket(name="no-depth"), depth_mm=None,
                            rects=Rectangles(lower=Rect(500, 400, 700, 480)))
    c = dataclasses.replace(draw_socket(name="no-rects"), rects=Rectangles(), index=9)
    return [a, b, c]


def test_raw_inputs_round_trip_exactly(tmp_path):
    """``--raw full``: the whole image and depth come back bit for bit (NaN, inf), and the rest."""
    out = tmp_path / "raw.rrd"
    frames, params = _odd_frames(), Params(gamma=0.6)
    s = open_session(SinkOptions(save=out), "test", None)
    log_session(s.rec, params, source="drawn")
    for seq, f in enumerate(frames):
        log_frame(s.rec, seq, f, run(f, params), 40_000_000 * seq, raw="full")
    s.close()
    with open_recording(out) as rec:
        back = list(rec.frames())
        assert rec.params == params
    assert [r.seq for r in back] == [0, 1, 2]
    for r, f in zip(back, frames):
        g = r.frame
        assert g.image.tobytes() == f.image.tobytes()
        assert (g.depth_mm is None) == (f.depth_mm is None)
        if f.depth_mm is not None:
            assert g.depth_mm.dtype == np.float32 and g.depth_mm.tobytes() == f.depth_mm.tobytes()  # NaNs too
        assert (g.name, g.index, g.timestamp_s, g.intrinsics, g.rects) == (f.name, f.index, f.timestamp_s,
                                                                          f.intrinsics, f.rects)
        assert (g.truth is None) == (f.truth is None)
    assert np.array_equal(back[0].frame.truth.t_mm, frames[0].truth.t_mm) and back[0].frame.truth.extra == {"note": "x"}
    assert back[2].capture_ns == 80_000_000


def test_region_recording_holds_exactly_what_the_run_read(tmp_path):
    """The default recording keeps image and depth exactly over regions that hold every pixel
    the run read (NaN and inf depth included), and nothing of a frame without boxes."""
    from ccs_viz.recording.recorder import run_pipeline

    out = tmp_path / "region.rrd"
    frames, params = _odd_frames(), Params()
    s = open_session(SinkOptions(save=out), "test", None)
    log_session(s.rec, params, source="drawn")
    traces = [run_pipeline(f, params) for f in frames]
    for seq, (f, tr) in enumerate(zip(frames, traces)):
        log_frame(s.rec, seq, f, tr, 0)
    s.close()
    with open_recording(out) as rec:
        back = [r.frame for r in rec.frames()]
    for f, g, tr in zip(frames, back, traces):
        st, reads = g.stored, tr.reads
        for got, have in ((reads.image, st.image), (reads.depth, st.depth)):
            if got is not None:
                x1, y1, x2, y2 = got.as_list()
                assert have.x1 <= x1 and have.y1 <= y1 and x2 <= have.x2 and y2 <= have.y2
        r = st.image
        if r is not None:
            assert g.image[r.y1:r.y2, r.x1:r.x2].tobytes() == f.image[r.y1:r.y2, r.x1:r.x2].tobytes()
        if f.depth_mm is not None and st.depth is not None:
            r = st.depth
            assert g.depth_mm[r.y1:r.y2, r.x1:r.x2].tobytes() == f.depth_mm[r.y1:r.y2, r.x1:r.x2].tobytes()
    assert back[0].stored.image is not None and back[0].stored.depth is not None and back[1].depth_mm is None
    for g in back[1:]:  # a lower box alone, no boxes: no crop, nothing read, nothing stored
        assert g.stored.image is None and g.stored.depth is None


def test_recordings_of_format_2_still_replay_exactly(tmp_path):
    """Recordings attached to bug reports before format 3 held the whole frame losslessly
    (tests/data/format2.rrd: two drawn frames, written by that version): they replay to their
    recorded results, and the replay's own recording replays again."""
    fixture = Path(__file__).resolve().parent / "data" / "format2.rrd"
    with open_recording(fixture) as rec:
        assert int(rec.properties["format"]) == 2
        (a, _) = [r.frame for r in rec.frames()]
    assert a.stored is None and a.depth_step_mm == 0.0 and a.image.shape == (720, 1280, 3)
    with open_recording(fixture) as rec:
        # exact under the libraries it was recorded with; another OpenCV/NumPy rounds otherwise
        tol = [] if rec.runtime == runtime() else ["--tol-mm", "0.5", "--tol-deg", "0.5", "--tol-px", "0.5"]
    again = tmp_path / "again.rrd"
    res = invoke("replay", str(fixture), "-o", str(again), "--compare", *tol)
    assert res.exit_code == 0 and "2 frames: 0 differ, 2 agree" in res.output, res.output
    res = invoke("replay", str(again), "-o", str(tmp_path / "third.rrd"), "--compare")
    assert res.exit_code == 0 and "2 frames: 0 differ, 2 agree" in res.output, res.output


# ----------------------------------------------------------------------------- replay / compare
def test_replay_reproduces_results_bit_for_bit(session, tmp_path):
    out = tmp_path / "replay.rrd"
    res = invoke("replay", str(session), "-o", str(out), "--compare")
    assert res.exit_code == 0, res.output
    assert "the runs agree" in res.output
    with open_recording(session) as a, open_recording(out) as b:
        assert results_without_timings(a.results()) == results_without_timings(b.results())
    assert stage_image(session, "gamma") == stage_image(out, "gamma")
    assert paths.ACCEPTED in entities(out), "the replay must have the same layout"


def test_replay_onto_its_own_recording_is_refused_and_the_recording_kept(session, tmp_path):
    own = tmp_path / "own.rrd"
    own.write_bytes(session.read_bytes())
    p = cli_main("replay", str(own), "-o", str(own))
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "being replayed" in p.stderr, p.stderr
    assert own.read_bytes() == session.read_bytes()


def test_saving_over_a_recording_replaces_it_and_a_reader_keeps_the_old_one(session, tmp_path):
    """A new file, not the old one truncated: whoever still reads the old recording (a viewer,
    a replay) is not cut off, and ext4 does not write the whole file back inside its close."""
    out = tmp_path / "again.rrd"
    out.write_bytes(session.read_bytes())
    with open(out, "rb") as old_reader:
        res = invoke("live", "sim", "--frames", "1", "--save", str(out))
        assert res.exit_code == 0, res.output
        assert old_reader.read() == session.read_bytes()
    with open_recording(out) as rec:
        assert len(rec.results()) == 1


def test_live_stops_before_the_disk_is_full_and_leaves_a_complete_file(tmp_path, monkeypatch, capfd):
    import shutil as real_shutil

    from ccs_viz.recording import sinks

    calls = []

    def disk_usage(path):  # the disk fills up after the second frame
        calls.append(path)
        total = 10 * 2**30
        free = 2**30 if len(calls) < 2 else 60 * 2**20
        return real_shutil._ntuple_diskusage(total, total - free, free)

    monkeypatch.setattr(sinks.shutil, "disk_usage", disk_usage)
    out = tmp_path / "full.rrd"
    res = CliRunner().invoke(cli, ["live", "sim", "--frames", "10", "--save", str(out)])
    assert isinstance(res.exception, UserError), res.output  # main() prints it as one line, exit status 2
    assert str(res.exception).startswith(f"stopped after 2 frames: 60 MB left on the disk of {out}")
    assert str(res.exception).endswith("is complete")
    assert "Traceback" not in capfd.readouterr().err, "the render process, stopped early, must go quietly"
    with open_recording(out) as rec:
        assert rec.truncated_at is None and len(rec.results()) == 2


def test_unwritable_recording_path_is_one_line_error():
    p = cli_main("live", "sim", "--frames", "1", "--save", "/proc/x.rrd")  # no file can be made there
    assert p.returncode == 2 and p.stderr == "ccs-viz: error: /proc/x.rrd: cannot write (No such file or directory)\n"


def test_result_document_reads_back_as_the_result_with_a_line_per_circle():
    from ccs_viz.recording.log import readable_json

    frame = next(iter(SimSource("random", frames=1, seed=3)))
    result = run(frame, Params()).to_result()
    text = readable_json(result)
    assert json.loads(text) == json.loads(json.dumps(result))
    lines = text.splitlines()
    for cid in result["circles"]:
        assert sum(line.lstrip().startswith(f'"{cid}": {{"center"') for line in lines) == 1
    assert len(lines) < 60, "a screenful, not one number per line"


def test_replay_with_other_gamma_gives_different_trace(session, tmp_path):
    out = tmp_path / "gamma.rrd"
    res = invoke("replay", str(session), "-o", str(out), "--set", "gamma=0.3")
    assert res.exit_code == 0, res.output
    with open_recording(out) as rec:
        assert rec.params.gamma == 0.3
    a, b = stage_image(session, "gamma"), stage_image(out, "gamma")
    assert set(a) == set(b) and all(a[k] != b[k] for k in a), "gamma=0.3 must change the gamma image"
    assert stage_image(session, "equalized") == stage_image(out, "equalized"), "stages before gamma unchanged"


def test_compare_exit_status_says_whether_runs_agree(session, tmp_path):
    same, other = tmp_path / "same.rrd", tmp_path / "other.rrd"
    assert invoke("replay", str(session), "-o", str(same)).exit_code == 0
    assert invoke("replay", str(session), "-o", str(other), "--set", "min_points=8").exit_code == 0
    agree = invoke("compare", str(session), str(same))
    assert agree.exit_code == 0 and "0 differ" in agree.output
    differ = invoke("compare", str(session), str(other))
    assert differ.exit_code == 1, differ.output
    lines = differ.output.splitlines()
    first_row = lines[lines.index(next(line for line in lines if line.startswith("-----"))) + 1]
    assert "agree" not in first_row.split("  ")[-1], "differing frames come first"


def test_replay_and_compare_name_another_machines_libraries_and_cpu(tmp_path, monkeypatch):
    # a recording made elsewhere: another NumPy, another CPU (what changes the last digits);
    # values no real machine reports, so that they differ from this one's wherever the test runs
    elsewhere = {**runtime(), "numpy": "0.0.0+elsewhere", "simd": "AVX1024"}
    monkeypatch.setattr("ccs_viz.recording.log.runtime", lambda: elsewhere)
    there, here = tmp_path / "there.rrd", tmp_path / "here.rrd"
    assert invoke("live", "sim", "--frames", "2", "--save", str(there)).exit_code == 0
    monkeypatch.undo()
    p = cli_main("replay", str(there), "-o", str(here), "--compare", "--tol-mm", "1e-3", "--tol-deg", "1e-3",
                 "--tol-px", "1e-3")
    assert p.returncode == 0, p.stderr
    here_rt = runtime()
    assert f"note: recorded → replaying: numpy 0.0.0+elsewhere → {here_rt['numpy']}, simd AVX1024 → {here_rt['simd']}" \
        in p.stderr
    assert "--tol-mm" in p.stderr, "the note says how to let such differences agree"
    p = cli_main("compare", str(there), str(here))
    assert "note: A → B: numpy 0.0.0+elsewhere → " in p.stderr
    assert runtime_note({}, runtime(), "old") is None, "a recording from before runtimes were kept says nothing"
    assert runtime_note(runtime(), runtime(), "same") is None


def test_rerun_internals_hold_for_the_installed_rerun():
    """What ccs_viz.rerun_internals takes from Rerun without Rerun promising it: this fails first
    on a Rerun upgrade (the recovery and round-trip tests exercise the file framing)."""
    import rerun as rr
    from rerun.components import ImageBufferBatch, LineStrip2DBatch

    from ccs_viz.rerun_internals import RERUN_CHECKED, arrow_type

    assert rr.__version__.startswith(RERUN_CHECKED + "."), "re-check ccs_viz/rerun_internals.py for this Rerun"
    # the Arrow columns log.py builds itself are of the very types Rerun builds
    assert arrow_type(ImageBufferBatch) == ImageBufferBatch([np.zeros(4, np.uint8)]).as_arrow_array().type
    assert arrow_type(LineStrip2DBatch) == LineStrip2DBatch([np.zeros((2, 2), np.float32)]).as_arrow_array().type


def test_replay_recovers_truncated_file(session, tmp_path):
    data = session.read_bytes()
    assert is_complete(session)
    with open_recording(session) as rec:
        full = results_without_timings({r.seq: run(r.frame, rec.params).to_result() for r in rec.frames()})
    recovered = []
    for frac in (0.35, 0.7, 0.97):
        cut = tmp_path / f"cut{frac}.rrd"
        cut.write_bytes(data[: int(len(data) * frac)])
        assert not is_complete(cut)
        out = tmp_path / f"rep{frac}.rrd"
        p = cli_main("replay", str(cut), "-o", str(out))
        assert p.returncode == 0, p.stderr
        assert "truncated" in p.stderr and "recovered" in p.stderr
        with open_recording(out) as rec:
            got = results_without_timings(rec.results())
        assert all(got[k] == full[k] for k in got), "a recovered frame must replay as the original"
        recovered.append(len(got))
    assert recovered == sorted(recovered) and recovered[-1] >= FRAMES - 2, recovered


def test_replay_rejects_foreign_rrd_in_one_line(tmp_path):
    import rerun as rr

    foreign = tmp_path / "foreign.rrd"
    rec = rr.RecordingStream("someone_else", recording_id=uuid.uuid4())
    rec.save(str(foreign))
    rec.log("points", rr.Points3D([[0, 0, 0]]))
    rec.flush()
    rec.disconnect()
    garbage = tmp_path / "garbage.rrd"
    garbage.write_bytes(b"not a recording at all" * 10)
    for path, words in ((foreign, "not a ccs-viz recording"), (garbage, "not a Rerun")):
        p = cli_main("replay", str(path), "-o", str(tmp_path / "x.rrd"))
        assert p.returncode == 2
        assert p.stderr.count("\n") == 1 and words in p.stderr, p.stderr


def test_replay_of_recording_without_frames_is_clear_error(tmp_path):
    empty = tmp_path / "empty.rrd"
    s = open_session(SinkOptions(save=empty), "test", None)
    log_session(s.rec, Params(), source="nothing")
    s.close()
    with open_recording(empty) as rec, pytest.raises(UserError, match="no raw inputs"):
        rec.require_frames()
    p = cli_main("replay", str(empty), "-o", str(tmp_path / "x.rrd"))
    assert p.returncode == 2 and "no raw inputs" in p.stderr and p.stderr.count("\n") == 1


# ----------------------------------------------------------------------------- point cloud
def test_pointcloud_backprojects_plane_at_its_depth():
    f = draw_socket(t=(0, 0, 400))
    crop = Rect(560, 280, 720, 440)
    pts, cols = socket_cloud(f.depth_mm, f.image, f.intrinsics, crop, None, CloudSettings(voxel_m=0.002))
    assert len(pts) > 100 and cols.shape == pts.shape and cols.dtype == np.uint8
    assert np.allclose(pts[:, 2], 0.4, atol=0.002), "a fronto-parallel plane at 400 mm"
    span = pts[:, :2].max(0) - pts[:, :2].min(0)
    assert np.all(span > 0.08), "crop plus margin covers about 230 px ≈ 0.13 m"


def test_pointcloud_numpy_fallback_matches_open3d(monkeypatch):
    from ccs_viz.recording import pointcloud

    f = draw_socket(rx=20, t=(10, 0, 380))
    crop = Rect(560, 260, 760, 460)
    a, ca = socket_cloud(f.depth_mm, f.image, f.intrinsics, crop, None)
    monkeypatch.setattr(pointcloud, "load_open3d", lambda: None)
    b, cb = socket_cloud(f.depth_mm, f.image, f.intrinsics, crop, None)
    # the same voxel grid: points on a voxel's boundary fall either side by rounding (open3d's
    # float32 image against numpy's float64), about 2 % of the voxels at the default 3 mm
    assert len(a) > 1000 and abs(len(a) - len(b)) <= 0.03 * len(a), (len(a), len(b))
    for k in range(3):
        assert abs(np.median(a[:, k]) - np.median(b[:, k])) < 0.001
    assert abs(float(ca.mean()) - float(cb.mean())) < 2.0


def test_live_tracks_and_shows_a_second_method(tmp_path):
    """Live: the tracker's smoothed pose and, with --also, the thesis method's result sit beside
    the robust one in the same recording, and a replay reproduces both (priors included)."""
    out = tmp_path / "both.rrd"
    res = invoke("live", "sim", "--frames", "6", "--also", "thesis", "--save", str(out))
    assert res.exit_code == 0, res.output
    ents = entities(out)
    for path in (paths.TRACK, paths.OTHER, paths.IMAGE_OTHER, paths.RESULT_OTHER, paths.TRACKED["x"],
                 paths.TRACK_SIGMA["x"], paths.OTHER_SERIES["centres"]):
        assert path in ents, path
    again = tmp_path / "again.rrd"
    res = invoke("replay", str(out), "-o", str(again), "--compare")
    assert res.exit_code == 0, res.output
    assert "6 agree" in res.output


def test_bench_live_reports_fps_bytes_replay_and_where_the_cpu_goes(tmp_path):
    """The benchmark's rows, from a real (short) sim → pipeline → .rrd → replay run."""
    keep = tmp_path / "live.rrd"
    res = invoke("bench", "live", "--frames", "12", "--warmup", "2", "--keep", str(keep))
    assert res.exit_code == 0, res.output
    rows = dict(m.groups() for m in map(re.compile(r"^\s*(.+?)\s{2,}(.*)$").match, res.output.splitlines()) if m)
    fps = float(rows["live fps (until the file is complete)"])
    assert fps > 0
    logged, dropped = (int(v) for v in rows["frames logged / dropped from the log"].split()[:3:2])
    assert (logged, dropped) == (12, 0)  # the simulator waits for the loop: every frame logged
    target = rows["target: live fps >= 30 (until complete), every frame logged"]
    assert target.split()[0] == ("met" if fps >= 30 else "NOT")
    assert float(rows["replay fps (read + pipeline + log)"].split()[0]) > 0
    assert 0 <= float(rows["last frame to file complete ms"]) < 1e3 * 12 / fps
    assert int(rows[".rrd bytes per frame"].split()[0].replace(",", "")) * 12 <= keep.stat().st_size + 12
    if sys.platform.startswith("linux"):  # per-thread CPU from /proc, in 10 ms ticks: over 12 frames only
        assert "main" in rows["by thread"]  # the writer threads may not reach a tick; the main thread does
    with open_recording(keep) as rec:
        assert len(list(rec.frames())) == 12


def test_the_committed_example_replays_to_its_recorded_poses(tmp_path):
    """recordings/example.rrd is what a new user replays first: a pipeline change that moves its
    poses must come with the example re-recorded. Under the runtime it was recorded with, the
    replay must agree to 1e-3 (another machine's rounding moved it by 3e-4); elsewhere, where a
    borderline edge can also move a centre, to half a millimetre and degree."""
    example = Path(__file__).resolve().parent.parent / "recordings" / "example.rrd"
    with open_recording(example) as rec:
        tol = "1e-3" if rec.runtime == runtime() else "0.5"
    res = invoke("replay", str(example), "-o", str(tmp_path / "again.rrd"), "--compare",
                 "--tol-mm", tol, "--tol-deg", tol, "--tol-px", tol)
    assert res.exit_code == 0, res.output
    assert "2 frames: 0 differ, 2 agree" in res.output, res.output
