"""Reliability and security end to end: bad dataset files cost only their frame, strangers'
recordings end in a message, failing sources end the session in time, children die with
their parent, the servers listen on loopback unless told otherwise.

Recordings here are made by ``ccs-viz live folder DATASET --save`` (whatever the per-frame
format is), never built by hand; damage is done to the bytes of such a file.
"""

from __future__ import annotations

import json
import random
import signal
import struct
import subprocess
import sys
import time
import zlib
from pathlib import Path

import numpy as np
import psutil
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ccs_pose.dataset import write_calibration, write_frame
from ccs_pose.frame import Frame, Intrinsics, Rectangles
from ccs_pose.source_protocol import SourceError
from ccs_viz.errors import UserError
from ccs_viz.reading.rrd import open_recording
from ccs_viz.sources import open_source

from drawing import draw_socket

DATA = Path(__file__).parent / "data"


def cli(*args: str, timeout: float = 180) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", "from ccs_viz.cli import main; main()", *args],
                          capture_output=True, text=True, timeout=timeout, check=False)


def no_traceback(proc: subprocess.CompletedProcess) -> None:
    assert "Traceback" not in proc.stderr and "panicked" not in proc.stderr, proc.stderr[-2000:]


# ------------------------------------------------------------------------ dataset: one bad file, one bad frame
def _png_claiming(w: int, h: int) -> bytes:
    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(b"\0" * 64)) + chunk(b"IEND", b""))


def test_run_gives_every_frame_a_line_whatever_is_wrong_with_its_files(tmp_path):
    ds = tmp_path / "ds"
    good = draw_socket(name="a_good")
    write_calibration(ds, good.intrinsics)
    bad = {"b_overflow": "(1e308, 1e308) (inf, -inf)", "c_digits": "(" + "9" * 400 + ", 1) (2, 3)",
           "d_png_bomb": None, "e_million_rows": None, "f_npy_shape": None}
    for name in ["a_good", *bad, "z_good"]:
        write_frame(ds, Frame(name, good.image, good.depth_mm, good.intrinsics, good.rects))
    for name in ("b_overflow", "c_digits"):
        (ds / f"{name}.txt").write_text(bad[name])
    (ds / "d_png_bomb.png").write_bytes(_png_claiming(60000, 60000))
    (ds / "e_million_rows_depth.npy").unlink()
    (ds / "e_million_rows_depth.txt").write_text("1\n" * 1_000_000)
    header = (ds / "f_npy_shape_depth.npy").read_bytes()[:128].replace(b"(720, 1280)", b"(10000000, 10000000)")
    (ds / "f_npy_shape_depth.npy").write_bytes(header)
    proc = cli("run", str(ds), "--out", str(tmp_path / "r.jsonl"), "--quiet")
    no_traceback(proc)
    assert proc.returncode == 0, proc.stderr
    lines = {r["frame"]: r for r in map(json.loads, (tmp_path / "r.jsonl").read_text().splitlines())}
    assert sorted(lines) == sorted(["a_good", *bad, "z_good"])
    for name in bad:
        assert lines[name]["status"] == "error" and "\n" not in lines[name]["reason"], lines[name]
    assert "finite" in lines["b_overflow"]["reason"] and "cap" in lines["d_png_bomb"]["reason"]
    assert "rows" in lines["e_million_rows"]["reason"] and "cap" in lines["f_npy_shape"]["reason"]
    assert lines["z_good"]["status"] == "ok" and lines["a_good"]["status"] == "ok"


# ------------------------------------------------------------------------ recordings from strangers
@pytest.fixture(scope="module")
def tiny_rrd(tmp_path_factory) -> Path:
    """Four 64×48 frames recorded as a user would: ``ccs-viz live folder DATASET --save``."""
    tmp = tmp_path_factory.mktemp("tiny")
    rng = np.random.default_rng(0)
    intr = Intrinsics(70.0, 70.0, 32.0, 24.0)
    write_calibration(tmp / "ds", intr)
    for i in range(4):
        write_frame(tmp / "ds", Frame(f"f{i}", rng.integers(0, 255, (48, 64, 3), dtype=np.uint8),
                                      rng.uniform(300, 900, (48, 64)).astype(np.float32), intr,
                                      Rectangles.from_numbers([10, 5, 50, 30])))
    out = tmp / "tiny.rrd"
    proc = cli("live", "folder", str(tmp / "ds"), "--save", str(out))
    assert proc.returncode == 0, proc.stderr
    return out


def frames_or_message(path: Path) -> int | str:
    """What ccs-viz makes of a file: the complete frames it replays, or its one-line refusal."""
    try:
        with open_recording(path) as rec:
            return sum(1 for _ in rec.frames())
    except UserError as e:
        assert "\n" not in str(e)
        return str(e)


def test_a_longer_prefix_never_replays_fewer_frames(tiny_rrd, tmp_path):
    data = tiny_rrd.read_bytes()
    counts = []
    for frac in (0.3, 0.6, 0.9, 1.0):
        cut = tmp_path / f"cut{frac}.rrd"
        cut.write_bytes(data[: int(len(data) * frac)])
        got = frames_or_message(cut)
        counts.append(got if isinstance(got, int) else 0)
    assert counts == sorted(counts) and counts[-1] == 4, counts


@settings(max_examples=6, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.floats(0, 1), st.integers(0, 7)), min_size=1, max_size=12),
       st.sampled_from(["flip", "zero"]))
def test_damaged_recordings_replay_their_frames_or_say_why(tiny_rrd, tmp_path_factory, hits, how):
    data = bytearray(tiny_rrd.read_bytes())
    for where, bit in hits:
        i = min(int(where * len(data)), len(data) - 1)
        if how == "flip":
            data[i] ^= 1 << bit
        else:
            data[i:i + 256 * (bit + 1)] = bytes(len(data[i:i + 256 * (bit + 1)]))
    path = tmp_path_factory.mktemp("dmg") / "d.rrd"
    path.write_bytes(bytes(data))
    got = frames_or_message(path)
    assert isinstance(got, str) or 0 <= got <= 4


def test_an_input_that_aborts_rerun_reader_is_a_message_not_a_crash(tmp_path):
    # found by `ccs-viz bench fuzz rrd`: Rerun 0.41's reader panics and aborts the process on it
    proc = cli("replay", str(DATA / "rerun_reader_abort.rrd"), "-o", str(tmp_path / "o.rrd"))
    no_traceback(proc)
    assert proc.returncode in (0, 1, 2) and proc.returncode != -signal.SIGABRT
    assert proc.stderr.strip().splitlines()[-1].startswith(("ccs-viz: error:", "replayed")), proc.stderr


def test_replay_of_a_bit_flipped_recording_exits_with_a_message(tiny_rrd, tmp_path):
    data = bytearray(tiny_rrd.read_bytes())
    rng = random.Random(3)
    for _ in range(40):
        data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
    (tmp_path / "f.rrd").write_bytes(bytes(data))
    t = time.monotonic()
    proc = cli("replay", str(tmp_path / "f.rrd"), "-o", str(tmp_path / "o.rrd"))
    no_traceback(proc)
    assert proc.returncode in (0, 1, 2) and time.monotonic() - t < 120


@pytest.mark.parametrize("content", [b"", b"RRF2", b"RRF2" + bytes(400), b"\x89PNG\r\n\x1a\n" + bytes(100),
                                     b"RRF2\x00\x00\x00\x00" + b"\xff" * 200])
def test_foreign_and_zero_filled_files_are_one_line(tmp_path, content):
    (tmp_path / "x.rrd").write_bytes(content)
    proc = cli("replay", str(tmp_path / "x.rrd"))
    no_traceback(proc)
    assert proc.returncode == 2 and proc.stderr.startswith("ccs-viz: error:") and proc.stderr.count("\n") == 1


def test_a_message_declaring_a_huge_chunk_is_refused_before_reading(tiny_rrd, tmp_path):
    data = bytearray(tiny_rrd.read_bytes())
    struct.pack_into("<Q", data, 12 + 8, 1 << 40)  # the first message's length: 1 TB
    (tmp_path / "h.rrd").write_bytes(bytes(data))
    with pytest.raises(UserError, match="declares"):
        open_recording(tmp_path / "h.rrd")


def _recording_with_properties(path: Path, **props) -> None:
    """A recording whose ccs-viz properties say what the test wants (nothing else in it)."""
    import rerun as rr

    from ccs_viz.recording import paths
    from ccs_viz.recording.sinks import APPLICATION_ID

    rec = rr.RecordingStream(APPLICATION_ID, recording_id="t")
    rec.save(str(path))
    rec.send_property(paths.PROPERTY, rr.AnyValues(**{"marker": paths.MARKER, "format": paths.FORMAT_VERSION,
                                                      "version": "0", **props}))
    rec.flush()
    rec.disconnect()


@pytest.mark.parametrize("params,match", [('{"gamma": -1}', "gamma"), ('{"gamma": NaN}', "gamma"),
                                          ('{"block_size": 1e300}', "block_size"), ("[1, 2]", "JSON object"),
                                          ('{"rm -rf": 1}', "unknown")])
def test_recorded_parameters_are_validated_on_open(tmp_path, params, match):
    _recording_with_properties(tmp_path / "p.rrd", params=params, runtime="{}")
    with pytest.raises(UserError, match=match) as e:
        open_recording(tmp_path / "p.rrd")
    assert "\n" not in str(e.value)


def test_a_runtime_block_that_lies_is_not_believed(tmp_path):
    lie = json.dumps({"numpy": "x" * 10_000, "cpu": ["a", "list"], "opencv": {"nested": 1}, "python": "3.11"})
    _recording_with_properties(tmp_path / "r.rrd", params="{}", runtime=lie)
    with open_recording(tmp_path / "r.rrd") as rec:
        assert rec.runtime == {"python": "3.11"}


# ------------------------------------------------------------------------ sources that fail
def test_a_stalled_source_ends_within_two_seconds_with_its_reason():
    src = open_source("sim", frames=30, inject="stall@3")
    got, last = [], None
    for f in src:
        got.append(f.name)
        last = time.monotonic()
    assert len(got) == 3 and time.monotonic() - last < 2.0
    assert "no frame within 1.25 s" in src.end_reason


def test_late_corrupt_resized_and_timed_out_frames():
    src = open_source("sim", frames=8, inject="delay@2:0.3,corrupt@4")
    names = [f.name for f in src]
    assert len(names) == 8 and "000004" not in names
    assert src.errors[0].name == "000004" and "corrupt frame" in src.errors[0].reason
    src = open_source("sim", frames=8, inject="resize@3")
    assert sum(1 for _ in src) == 3 and "resolution changed from 1280×720 to 640×360" in src.end_reason
    with pytest.raises(SourceError, match="timeout"):
        list(open_source("sim", frames=8, inject="timeout@2"))
    with pytest.raises(SourceError, match="KIND@FRAME"):
        open_source("sim", inject="stall")


def test_live_with_a_stalling_camera_leaves_a_complete_file(tmp_path):
    out = tmp_path / "s.rrd"
    proc = cli("live", "sim", "--frames", "40", "--inject", "stall@4", "--save", str(out))
    no_traceback(proc)
    assert proc.returncode == 0 and "no frame within" in proc.stderr
    assert frames_or_message(out) == 4


# ------------------------------------------------------------------------ children die with their parent
def _descendants_once_started(proc: subprocess.Popen, want: int, timeout: float = 60) -> list[psutil.Process]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        kids = psutil.Process(proc.pid).children(recursive=True)
        if len(kids) >= want:
            return kids
        time.sleep(0.1)
    raise AssertionError(f"only {len(kids)} children started")


def _all_gone(kids: list[psutil.Process], within: float) -> list[str]:
    deadline = time.monotonic() + within
    while time.monotonic() < deadline:
        alive = [k for k in kids if k.is_running() and k.status() != psutil.STATUS_ZOMBIE]
        if not alive:
            return []
        time.sleep(0.05)
    return [" ".join(k.cmdline()[:3]) for k in alive]


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_kill_9_of_live_takes_its_render_process_and_resource_tracker(tmp_path):
    proc = subprocess.Popen([sys.executable, "-c", "from ccs_viz.cli import main; main()", "live", "--frames", "5000",
                             "--save", str(tmp_path / "k.rrd")], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        kids = _descendants_once_started(proc, 2)  # the render process and multiprocessing's resource tracker
        time.sleep(1.0)
    finally:
        proc.kill()
        proc.wait()
    assert _all_gone(kids, 2.0) == []


def test_serve_web_listens_on_loopback_only_and_its_viewer_dies_with_it(tmp_path):
    web, grpc = _free_port(), _free_port()
    proc = subprocess.Popen([sys.executable, "-c", "from ccs_viz.cli import main; main()", "live", "--frames", "2",
                             "--serve-web", "--web-port", str(web), "--grpc-port", str(grpc)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 90
        listening: dict[int, str] = {}
        while time.monotonic() < deadline and len(listening) < 2:
            for p in [psutil.Process(proc.pid), *psutil.Process(proc.pid).children(recursive=True)]:
                for c in p.net_connections(kind="tcp"):
                    if c.status == psutil.CONN_LISTEN and c.laddr.port in (web, grpc):
                        listening[c.laddr.port] = c.laddr.ip
            time.sleep(0.2)
        kids = psutil.Process(proc.pid).children(recursive=True)
        assert listening == {web: "127.0.0.1", grpc: "127.0.0.1"}
    finally:
        proc.kill()
        proc.wait()
    assert _all_gone(kids, 2.0) == []


def test_bind_parses_addresses_and_warns_off_loopback():
    from ccs_viz.recording.network import bind_warning, parse_bind

    assert parse_bind("localhost") == "127.0.0.1" and parse_bind("::1") == "::1"
    assert bind_warning("127.0.0.1", "9876") is None and bind_warning("::1", "9876") is None
    assert "unauthenticated" in bind_warning("0.0.0.0", "9876 and 9090")
    with pytest.raises(UserError, match="IP address"):
        parse_bind("robot.local; rm -rf /")


def test_bind_to_another_loopback_address_is_honoured(tmp_path):
    web, grpc = _free_port(), _free_port()
    proc = subprocess.Popen([sys.executable, "-c", "from ccs_viz.cli import main; main()", "live", "--frames", "1",
                             "--serve-web", "--bind", "127.0.0.2", "--web-port", str(web), "--grpc-port", str(grpc)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 90
        found: set[tuple[str, int]] = set()
        while time.monotonic() < deadline and len(found) < 2:
            for p in [psutil.Process(proc.pid), *psutil.Process(proc.pid).children(recursive=True)]:
                found |= {(c.laddr.ip, c.laddr.port) for c in p.net_connections(kind="tcp")
                          if c.status == psutil.CONN_LISTEN and c.laddr.port in (web, grpc)}
            time.sleep(0.2)
        assert found == {("127.0.0.2", web), ("127.0.0.2", grpc)}
    finally:
        proc.kill()
        proc.wait()
    assert "Traceback" not in proc.stderr.read()
