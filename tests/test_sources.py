"""Frame sources: dataset folder, RealSense recording, video file, ZED conversion, simulator.

The RealSense tests record a real file with librealsense itself: a ``software_device``
with a depth and a colour sensor, frames injected through ``on_video_frame``, written by
``rs.recorder``, then played back through our source (``rs.pipeline`` + ``rs.align``).
"""

from __future__ import annotations

import enum
import json
import sys
import types
from pathlib import Path

import cv2
import numpy as np
import pytest

from ccs_pose.dataset import write_calibration, write_frame
from ccs_pose.frame import Frame, Intrinsics, Rect, Rectangles, Truth
from ccs_pose.source_protocol import Source, SourceError
from ccs_viz.sources import FrameError, open_source


def one_line(e: pytest.ExceptionInfo) -> str:
    msg = str(e.value)
    assert msg and "\n" not in msg
    return msg


# --------------------------------------------------------------------------- folder
def make_dataset(folder: Path, n: int = 4) -> list[Frame]:
    rng = np.random.default_rng(7)
    intr = Intrinsics(702.0, 701.0, 641.0, 359.0, (0.01, -0.02, 0.0, 0.0, 0.0))
    write_calibration(folder, intr)
    frames = []
    for i in range(n):
        img = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)
        depth = rng.uniform(300, 600, (60, 80)).astype(np.float32)
        depth[0, :5] = np.nan
        rects = Rectangles(upper=Rect(10, 5, 40, 30), lower=Rect(12, 32, 38, 50)) if i % 2 == 0 else Rectangles()
        truth = Truth(np.eye(3), np.array([1.0, 2.0, 400.0 + i]), "good") if i == 0 else None
        f = Frame(f"{i:04d}", img, depth, intr, rects, truth=truth)
        write_frame(folder, f)
        frames.append(f)
    return frames


def test_folder_plays_frames_in_order_with_files_content(tmp_path):
    written = make_dataset(tmp_path)
    with open_source("folder", str(tmp_path)) as src:
        assert isinstance(src, Source)
        got = list(src)
    assert [f.name for f in got] == ["0000", "0001", "0002", "0003"]
    assert [f.index for f in got] == [0, 1, 2, 3]
    assert [f.timestamp_s for f in got] == pytest.approx([0, 1 / 30, 2 / 30, 3 / 30])
    for w, g in zip(written, got):
        assert np.array_equal(w.image, g.image)
        assert np.array_equal(w.depth_mm, g.depth_mm, equal_nan=True)
        assert g.rects == w.rects and g.intrinsics == w.intrinsics
    assert got[0].truth is not None and got[0].truth.t_mm[2] == 400.0
    assert src.errors == [] and src.end_reason == "end of dataset"


def test_folder_corrupt_frame_is_reported_and_skipped(tmp_path):
    make_dataset(tmp_path)
    (tmp_path / "0001.png").write_bytes(b"not a png")
    (tmp_path / "0002_depth.npy").write_bytes(b"\x93NUMPY broken")
    events: list[str] = []
    src = open_source("folder", str(tmp_path), on_error=lambda e: events.append(f"error {e.name}"))
    for f in src:
        events.append(f"frame {f.name} {f.index}")
    assert events == ["frame 0000 0", "error 0001", "error 0002", "frame 0003 3"]
    assert [(e.name, e.index) for e in src.errors] == [("0001", 1), ("0002", 2)]
    assert all(isinstance(e, FrameError) and "\n" not in e.reason for e in src.errors)
    assert "0001.png" in src.errors[0].reason and "depth" in src.errors[1].reason


def test_live_names_the_frames_it_skipped(tmp_path):
    import subprocess

    make_dataset(tmp_path / "ds")
    (tmp_path / "ds" / "0001.png").write_bytes(b"not a png")
    p = subprocess.run([sys.executable, "-c", "from ccs_viz.cli import main; main()", "live", "folder",
                        str(tmp_path / "ds"), "--save", str(tmp_path / "s.rrd")],
                       capture_output=True, text=True, timeout=120, check=False)
    assert p.returncode == 0, p.stderr
    assert "3 frames (" in p.stderr
    assert "skipped 1 frame the source could not read: 0001 (" in p.stderr and "0001.png" in p.stderr


def test_folder_frame_limit_and_single_iteration(tmp_path):
    make_dataset(tmp_path)
    src = open_source("folder", str(tmp_path), frames=2)
    assert [f.name for f in src] == ["0000", "0001"]
    assert src.end_reason == "frame limit reached"
    src.close()
    src.close()  # idempotent
    with pytest.raises(SourceError, match="only once"):
        list(src)


def test_folder_missing_or_uncalibrated_is_one_line(tmp_path):
    with pytest.raises(SourceError) as e:
        open_source("folder", str(tmp_path / "nope"))
    assert "not a dataset folder" in one_line(e)
    (tmp_path / "0000.png").write_bytes(cv2.imencode(".png", np.zeros((4, 4, 3), np.uint8))[1].tobytes())
    with pytest.raises(SourceError) as e:
        open_source("folder", str(tmp_path))
    assert "calibration" in one_line(e)
    with pytest.raises(SourceError) as e:
        open_source("folder")
    assert "needs a dataset folder" in one_line(e)


def test_open_source_rejects_unknown_kind_option_and_misplaced_depth(tmp_path):
    with pytest.raises(SourceError, match="unknown source 'kinect'"):
        open_source("kinect")
    with pytest.raises(SourceError, match="no option fsp"):
        open_source("folder", str(tmp_path), fsp=3)
    with pytest.raises(SourceError, match="only for the video source"):
        open_source("folder", str(tmp_path), depth_mm=400.0)


# --------------------------------------------------------------------------- RealSense

RS_W, RS_H = 80, 60
DEPTH_UNITS_M = 0.0001  # not the D400 default (0.001): proves the scale is read from the device
DEPTH_INTR = dict(fx=50.0, fy=50.0, ppx=40.0, ppy=30.0)
COLOUR_INTR = dict(fx=41.0, fy=42.0, ppx=37.5, ppy=29.0)  # wider view than depth: aligned depth has holes
N_RS = 6


def rs_expected_colour_bgr(k: int) -> np.ndarray:
    rng = np.random.default_rng(100 + k)
    return rng.integers(0, 256, (RS_H, RS_W, 3), dtype=np.uint8)


def rs_depth_raw(k: int) -> np.ndarray:
    """Frame k: 350 + k mm left of depth column 40, 500 + k mm from it on (in 0.1 mm units)."""
    d = np.full((RS_H, RS_W), 3500 + 10 * k, np.uint16)
    d[:, 40:] = 5000 + 10 * k
    return d


def record_software_device(path: Path, colour_first: bool = False) -> Path:
    """Record N_RS depth + colour frames; ``colour_first`` injects each colour image before its depth."""
    import pyrealsense2 as rs

    def intrinsics(p: dict) -> rs.intrinsics:
        i = rs.intrinsics()
        i.width, i.height, i.fx, i.fy, i.ppx, i.ppy = RS_W, RS_H, p["fx"], p["fy"], p["ppx"], p["ppy"]
        i.model, i.coeffs = rs.distortion.brown_conrady, [0.0] * 5
        return i

    def stream(kind, uid: int, fmt, bpp: int, p: dict) -> rs.video_stream:
        s = rs.video_stream()
        s.type, s.index, s.uid, s.width, s.height, s.fps, s.bpp, s.fmt = kind, 0, uid, RS_W, RS_H, 30, bpp, fmt
        s.intrinsics = intrinsics(p)
        return s

    dev = rs.software_device()
    depth_sensor, colour_sensor = dev.add_sensor("Depth"), dev.add_sensor("Color")
    depth_sensor.add_read_only_option(rs.option.depth_units, DEPTH_UNITS_M)
    dp = depth_sensor.add_video_stream(stream(rs.stream.depth, 0, rs.format.z16, 2, DEPTH_INTR))
    cp = colour_sensor.add_video_stream(stream(rs.stream.color, 1, rs.format.rgb8, 3, COLOUR_INTR))
    dp, cp = dp.as_video_stream_profile(), cp.as_video_stream_profile()
    same_place = rs.extrinsics()
    same_place.rotation, same_place.translation = [1, 0, 0, 0, 1, 0, 0, 0, 1], [0, 0, 0]
    dp.register_extrinsics_to(cp, same_place)
    recorder = rs.recorder(str(path), dev)
    sink = rs.syncer()
    depth_sensor.open(dp)
    colour_sensor.open(cp)
    depth_sensor.start(sink)
    colour_sensor.start(sink)
    keep = []  # librealsense reads the pixel buffers after on_video_frame returns
    for k in range(N_RS):
        pair = [(depth_sensor, dp, rs_depth_raw(k), 2),
                (colour_sensor, cp, rs_expected_colour_bgr(k)[:, :, ::-1].copy(), 3)]  # RGB pixels
        for sensor, prof, pixels, bpp in pair[::-1] if colour_first else pair:
            keep.append(pixels)
            f = rs.software_video_frame()
            f.pixels, f.bpp, f.stride, f.profile = pixels, bpp, RS_W * bpp, prof
            f.timestamp, f.domain, f.frame_number = 5000.0 + 40.0 * k, rs.timestamp_domain.hardware_clock, k
            sensor.on_video_frame(f)
    for s in (depth_sensor, colour_sensor):
        s.stop()
        s.close()
    recorder.pause()
    del recorder  # flushes and closes the file
    return path


def realsense_or_skip():
    """pyrealsense2 as the source loads it (its libusb from the libusb-package wheel when the
    system has none), or a skip that says what cannot run and why."""
    from ccs_viz.sources.realsense import import_rs

    try:
        return import_rs()
    except SourceError as e:
        pytest.skip(f"RealSense recording and playback cannot run here: {e}")


@pytest.fixture(scope="module", params=["depth_first", "colour_first"])
def rs_recording(request, tmp_path_factory) -> Path:
    realsense_or_skip()
    folder = tmp_path_factory.mktemp("rs")
    colour_first = request.param == "colour_first"
    try:
        return record_software_device(folder / "socket.bag", colour_first)
    except RuntimeError as e:
        if ".db3" not in str(e):
            raise
        return record_software_device(folder / "socket.db3", colour_first)  # librealsense >= 2.57: ROS 2 files


def test_realsense_recording_plays_every_frame_in_mm_with_colour_intrinsics(rs_recording):
    with open_source("realsense", str(rs_recording)) as src:
        got = list(src)
    assert src.end_reason == "end of recording" and src.errors == []
    assert [f.index for f in got] == list(range(N_RS))
    assert [f.timestamp_s for f in got] == pytest.approx([0.04 * k for k in range(N_RS)])
    assert got[0].intrinsics == Intrinsics(41.0, 42.0, 37.5, 29.0)
    for k, f in enumerate(got):
        assert np.array_equal(f.image, rs_expected_colour_bgr(k))  # rgb8 recorded -> BGR, lossless
        assert f.depth_mm.dtype == np.float32 and f.depth_mm.shape == (RS_H, RS_W)
        centre_left, centre_right = f.depth_mm[20:40, 15:30], f.depth_mm[20:40, 45:60]
        assert np.all(centre_left == 350.0 + k) and np.all(centre_right == 500.0 + k)  # this image's depth
        assert f.rects == Rectangles()


def test_realsense_depth_is_aligned_to_colour_pixels(rs_recording):
    f = next(iter(open_source("realsense", str(rs_recording), frames=1)))
    d = f.depth_mm
    # Depth sees ±0.8 rad·(40/50) horizontally, colour ±(37.5/41): the colour image's outer
    # columns have no depth. u_colour = 37.5 + 41 * (u_depth - 40) / 50.
    assert np.all(np.isnan(d[:, :4])) and np.all(np.isnan(d[:, -4:])) and np.all(np.isnan(d[:3]))
    # The 350/500 edge sits at depth column 40 -> colour column 37.5 (it would be 40 unaligned).
    rows = d[10:50]
    assert np.all(rows[:, 30:36] == 350.0) and np.all(rows[:, 39:45] == 500.0)


def test_realsense_no_camera_is_one_line():
    rs_mod = realsense_or_skip()
    if len(rs_mod.context().query_devices()):
        pytest.skip("a RealSense camera is connected")
    with pytest.raises(SourceError) as e:
        open_source("realsense")
    assert one_line(e).startswith("no RealSense camera found: plug one in")


def test_realsense_missing_recording_and_missing_sdk_are_one_line(tmp_path, monkeypatch):
    realsense_or_skip()
    with pytest.raises(SourceError) as e:
        open_source("realsense", str(tmp_path / "walk.bag"))
    assert "recording not found" in one_line(e)
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)  # import now fails as if not installed
    with pytest.raises(SourceError) as e:
        open_source("realsense", str(tmp_path / "walk.bag"))
    assert one_line(e) == "RealSense source needs pyrealsense2: pip install pyrealsense2"


def test_installed_but_broken_sdk_is_named_not_reinstalled(tmp_path, monkeypatch):
    # pyrealsense2 built against numpy 1 under numpy 2 raises this on import; "pip install
    # pyrealsense2" would be the wrong advice: it is installed
    (tmp_path / "pyrealsense2").mkdir()
    (tmp_path / "pyrealsense2" / "__init__.py").write_text(
        'raise ImportError("numpy.core.multiarray failed to import")\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "pyrealsense2", raising=False)
    with pytest.raises(SourceError) as e:
        open_source("realsense")
    assert one_line(e) == "pyrealsense2 is installed but cannot be imported: numpy.core.multiarray failed to import"


def inverse_brown_conrady_residual_px(c: list[float]) -> tuple[float, float]:
    """Max pixel error of the fitted OpenCV distortion over a 1280×720 image, and of no distortion."""
    from ccs_viz.sources.realsense import intrinsics_from_rs

    intr = intrinsics_from_rs(640.0, 640.0, 640.0, 360.0, "inverse_brown_conrady", c, 1280, 720)
    # distorted pixels -> ideal rays with Intel's inverse model; OpenCV must distort them back.
    u, v = np.meshgrid(np.linspace(0, 1280, 33), np.linspace(0, 720, 19))
    xd, yd = (u.ravel() - 640) / 640, (v.ravel() - 360) / 640
    r2 = xd ** 2 + yd ** 2
    f = 1 + c[0] * r2 + c[1] * r2 ** 2 + c[4] * r2 ** 3
    xu = xd * f + 2 * c[2] * xd * yd + c[3] * (r2 + 2 * xd ** 2)
    yu = yd * f + 2 * c[3] * xd * yd + c[2] * (r2 + 2 * yd ** 2)
    rays = np.stack([xu, yu, np.ones_like(xu)], axis=1)
    back, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), intr.K, intr.dist_array)
    fitted = np.hypot(back[:, 0, 0] - u.ravel(), back[:, 0, 1] - v.ravel()).max()
    ignored = np.hypot(640 * (xu - xd), 640 * (yu - yd)).max()
    return float(fitted), float(ignored)


def test_realsense_inverse_brown_conrady_becomes_equivalent_opencv_distortion():
    from ccs_viz.sources.realsense import intrinsics_from_rs

    fitted, ignored = inverse_brown_conrady_residual_px([-0.055, 0.065, 0.0004, 0.0007, -0.021])  # D455-like
    assert fitted < 0.1 and ignored > 5
    fitted, ignored = inverse_brown_conrady_residual_px([0.12, -0.05, 0.0015, -0.001, 0.01])  # strong
    assert fitted < 1.0 and ignored > 50
    c = [0.12, -0.05, 0.0015, -0.001, 0.01]
    plain = intrinsics_from_rs(600.0, 601.0, 320.0, 240.0, "brown_conrady", c, 640, 480)
    assert plain.dist == tuple(c) and (plain.fx, plain.fy) == (600.0, 601.0)
    assert intrinsics_from_rs(600.0, 601.0, 320.0, 240.0, "inverse_brown_conrady", [0] * 5, 640, 480).dist == (0.0,) * 5


# --------------------------------------------------------------------------- video
def write_video(path: Path, n: int = 10, fps: float = 10.0, size=(160, 120)) -> Path:
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, size)
    assert w.isOpened(), "OpenCV cannot write MJPG/avi here"
    for i in range(n):
        img = np.full((size[1], size[0], 3), 20 * i, np.uint8)
        cv2.circle(img, (20 + 10 * i, 60), 8, (255, 255, 255), -1)
        w.write(img)
    w.release()
    return path


def test_video_file_frames_times_and_constant_depth(tmp_path):
    video = write_video(tmp_path / "approach.avi")
    with open_source("video", str(video), depth_mm=420.0) as src:
        got = list(src)
    assert len(got) == 10 and [f.index for f in got] == list(range(10)) and src.end_reason == "end of video"
    assert [f.timestamp_s for f in got] == pytest.approx([0.1 * i for i in range(10)], abs=1e-6)
    assert [round(float(np.median(f.image))) for f in got] == pytest.approx([20 * i for i in range(10)], abs=3)
    bright_x = [int(np.argmax(f.image[60, :, 0] > 240)) for f in got]  # the moving disc's left edge
    assert bright_x == pytest.approx([12 + 10 * i for i in range(10)], abs=2)
    assert all(f.depth_mm is not None and np.all(f.depth_mm == 420.0) and f.depth_mm.shape == (120, 160) for f in got)
    assert got[0].intrinsics == Intrinsics(87.5, 87.5, 80.0, 60.0)  # ZED-like guess: 700/1280 × width
    assert got[0].rects == Rectangles()


def test_video_calibration_file_and_no_depth(tmp_path):
    video = write_video(tmp_path / "v.avi", n=3)
    (tmp_path / "cal.json").write_text(json.dumps([150.0, 151.0, 79.0, 61.0, 0.1, 0, 0, 0, 0]))
    got = list(open_source("video", str(video), calibration=str(tmp_path / "cal.json"), frames=2))
    assert len(got) == 2 and all(f.depth_mm is None for f in got)
    assert got[0].intrinsics == Intrinsics(150.0, 151.0, 79.0, 61.0, (0.1, 0, 0, 0, 0))


def test_video_bad_inputs_are_one_line(tmp_path):
    with pytest.raises(SourceError) as e:
        open_source("video", str(tmp_path / "missing.avi"))
    assert "video file not found" in one_line(e)
    with pytest.raises(SourceError) as e:
        open_source("video", str(tmp_path))  # exists, but a folder
    assert "not a video file" in one_line(e)
    (tmp_path / "junk.avi").write_text("this is not a video\n" * 50)
    with pytest.raises(SourceError) as e:
        open_source("video", str(tmp_path / "junk.avi"))
    assert "cannot decode" in one_line(e)
    video = write_video(tmp_path / "v.avi", n=2)
    with pytest.raises(SourceError) as e:
        open_source("video", str(video), depth_mm=-5.0)
    assert "positive" in one_line(e)
    with pytest.raises(SourceError) as e:
        open_source("video", str(video), calibration=str(tmp_path / "nocal.json"))
    assert "calibration file not found" in one_line(e)


def test_video_missing_camera_index_is_one_line():
    probe = cv2.VideoCapture(9)
    opened = probe.isOpened()
    probe.release()
    if opened:
        pytest.skip("a camera exists at index 9")
    with pytest.raises(SourceError) as e:
        open_source("video", "9")
    assert one_line(e) == "no camera at index 9: plug one in, or pick another index"


# --------------------------------------------------------------------------- ZED
def test_zed_frame_converts_bgra_and_invalid_depth():
    from ccs_viz.sources.zed import zed_frame

    bgra = np.zeros((4, 6, 4), np.uint8)
    bgra[..., 0], bgra[..., 1], bgra[..., 2], bgra[..., 3] = 10, 20, 30, 255
    depth = np.full((4, 6), 351.5, np.float32)
    depth[0, 0], depth[0, 1], depth[0, 2], depth[0, 3] = np.nan, np.inf, -np.inf, 0.0
    intr = Intrinsics(700.0, 700.0, 3.0, 2.0)
    f = zed_frame(5, bgra, depth, intr, 0.25)
    bgra[...] = 0  # the SDK reuses its buffers at the next grab
    depth[...] = 1
    assert f.image.shape == (4, 6, 3) and np.all(f.image == [10, 20, 30])
    assert np.isnan(f.depth_mm[0, :4]).all() and np.all(f.depth_mm[1:] == 351.5)
    assert (f.index, f.name, f.timestamp_s, f.intrinsics) == (5, "000005", 0.25, intr)
    with pytest.raises(ValueError, match="BGRA"):
        zed_frame(0, np.zeros((4, 6), np.uint8), None, intr, None)


def test_zed_missing_sdk_is_one_line(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyzed", None)
    monkeypatch.setitem(sys.modules, "pyzed.sl", None)
    with pytest.raises(SourceError) as e:
        open_source("zed")
    assert one_line(e).startswith("ZED source needs the ZED SDK's Python API (pyzed)")


def fake_pyzed(n_frames: int, open_result: str = "SUCCESS") -> types.ModuleType:
    """A stand-in for ``pyzed.sl`` with exactly the calls the source makes (ZED SDK 4 names).

    It checks our control flow (open errors, end of SVO, units requested, close) — not
    the SDK itself, which cannot run here.
    """
    sl = types.ModuleType("pyzed.sl")
    sl.ERROR_CODE = enum.Enum("ERROR_CODE", "SUCCESS END_OF_SVOFILE_REACHED CAMERA_NOT_DETECTED")
    sl.UNIT = enum.Enum("UNIT", "METER MILLIMETER")
    sl.DEPTH_MODE = enum.Enum("DEPTH_MODE", "PERFORMANCE NEURAL")
    sl.RESOLUTION = enum.Enum("RESOLUTION", "HD720 HD1080")
    sl.VIEW, sl.MEASURE = enum.Enum("VIEW", "LEFT RIGHT"), enum.Enum("MEASURE", "DEPTH")
    sl.TIME_REFERENCE = enum.Enum("TIME_REFERENCE", "IMAGE CURRENT")
    sl.log = {"closed": 0, "init": None}

    class InitParameters:
        svo = None

        def set_from_svo_file(self, path: str) -> None:
            self.svo = path

    class Mat:
        data = None

        def get_data(self):
            return self.data

    class Camera:
        grabbed = 0

        def open(self, init):
            sl.log["init"] = init
            return sl.ERROR_CODE[open_result]

        def grab(self, runtime):
            self.grabbed += 1
            return sl.ERROR_CODE.SUCCESS if self.grabbed <= n_frames else sl.ERROR_CODE.END_OF_SVOFILE_REACHED

        def retrieve_image(self, mat, view):
            assert view == sl.VIEW.LEFT
            mat.data = np.full((72, 128, 4), self.grabbed, np.uint8)

        def retrieve_measure(self, mat, measure):
            assert measure == sl.MEASURE.DEPTH
            mat.data = np.full((72, 128), 300.0 + self.grabbed, np.float32)

        def get_timestamp(self, ref):
            return types.SimpleNamespace(get_nanoseconds=lambda: 1_700_000_000_000_000_000 + self.grabbed * 33_333_333)

        def get_camera_information(self):
            left = types.SimpleNamespace(fx=351.0, fy=352.0, cx=64.5, cy=36.5)
            calib = types.SimpleNamespace(left_cam=left)
            return types.SimpleNamespace(camera_configuration=types.SimpleNamespace(calibration_parameters=calib))

        def close(self):
            sl.log["closed"] += 1

    sl.InitParameters, sl.Mat, sl.Camera = InitParameters, Mat, Camera
    sl.RuntimeParameters = lambda: object()
    return sl


def install_fake_pyzed(monkeypatch, sl: types.ModuleType) -> None:
    pkg = types.ModuleType("pyzed")
    pkg.sl = sl
    monkeypatch.setitem(sys.modules, "pyzed", pkg)
    monkeypatch.setitem(sys.modules, "pyzed.sl", sl)


def test_zed_svo_ends_cleanly_in_mm_and_releases_camera(tmp_path, monkeypatch):
    sl = fake_pyzed(n_frames=3)
    install_fake_pyzed(monkeypatch, sl)
    svo = tmp_path / "bench.svo2"
    svo.write_bytes(b"svo")
    with open_source("zed", str(svo)) as src:
        got = list(src)
    init = sl.log["init"]
    assert init.coordinate_units == sl.UNIT.MILLIMETER and init.svo == str(svo) and init.svo_real_time_mode is False
    assert init.depth_mode == sl.DEPTH_MODE.NEURAL
    assert [f.index for f in got] == [0, 1, 2] and src.end_reason == "end of SVO recording"
    assert [f.timestamp_s for f in got] == pytest.approx([0, 1 / 30, 2 / 30], abs=1e-6)
    assert [float(f.depth_mm[0, 0]) for f in got] == [301.0, 302.0, 303.0]
    assert got[0].intrinsics == Intrinsics(351.0, 352.0, 64.5, 36.5) and got[1].image[0, 0, 0] == 2
    assert sl.log["closed"] == 1


def test_zed_no_camera_is_one_line(monkeypatch):
    install_fake_pyzed(monkeypatch, fake_pyzed(0, open_result="CAMERA_NOT_DETECTED"))
    with pytest.raises(SourceError) as e:
        open_source("zed")
    assert one_line(e).startswith("no ZED camera found: plug")


# --------------------------------------------------------------------------- simulator
def test_sim_source_yields_frames_with_truth_and_rectangles():
    with open_source("sim", frames=3, seed=1) as src:
        got = list(src)
    assert src.name == "sim:approach" and src.end_reason == "frame limit reached"
    assert [f.index for f in got] == [0, 1, 2]
    assert [f.timestamp_s for f in got] == pytest.approx([0, 1 / 30, 2 / 30])
    assert all(f.truth is not None and f.depth_mm is not None and f.rects.count >= 1 for f in got)
    again = list(open_source("sim", frames=1, seed=1))[0]
    assert np.array_equal(again.image, got[0].image)  # deterministic by seed


def test_sim_protocol_ends_by_itself_and_bad_trajectory_is_one_line():
    src = open_source("sim", "protocol", config=None)
    assert sum(1 for _ in src) == 36 and src.end_reason == "end of trajectory"
    with pytest.raises(SourceError) as e:
        open_source("sim", "orbit")
    assert "unknown trajectory 'orbit'" in one_line(e)
