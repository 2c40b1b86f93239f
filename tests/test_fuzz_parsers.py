"""Property-based tests (Hypothesis) of every dataset-file parser and of Params.

Each parser, whatever bytes it is given, returns a value or raises its one-line error; valid
inputs read back to what was written; sizes over ``ccs_pose.limits`` are refused before
anything is allocated. Bounded and seeded: ``derandomize=True``, few examples, a deadline.
The coverage-guided campaign (10,000+ inputs per parser) is ``ccs-viz bench fuzz``.
"""

from __future__ import annotations

import io
import json
import math
import struct
import time
import zlib
from dataclasses import fields
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ccs_pose import limits
from ccs_pose.dataset import DatasetError, read_calibration, read_depth, read_image, read_rectangles
from ccs_pose.frame import Intrinsics, Rectangles
from ccs_pose.params import MAX_MAGNITUDE, Params
from ccs_viz.errors import UserError
from ccs_viz.options import build_params

FUZZ = settings(max_examples=60, derandomize=True, deadline=2000, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

SHAPE = (6, 8)  # (H, W) of the depth maps below


def one_line(e: BaseException) -> str:
    msg = str(e)
    assert msg and "\n" not in msg, f"not one line: {msg!r}"
    return msg


def outcome(fn, *args):
    """The parser's value, or its DatasetError's message (which must be one line)."""
    try:
        return fn(*args)
    except DatasetError as e:
        return one_line(e)


# ------------------------------------------------------------------------------ rectangles
@FUZZ
@given(st.text(max_size=300) | st.binary(max_size=300).map(lambda b: b.decode("latin-1")))
def test_any_rectangle_text_is_rectangles_or_one_line(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("r") / "f.txt"
    path.write_text(text, errors="replace")
    got = outcome(read_rectangles, path)
    assert isinstance(got, (Rectangles, str))


@FUZZ
@given(st.lists(st.integers(-10**6, 10**6), min_size=0, max_size=8).filter(lambda v: len(v) in (0, 4, 8)),
       st.sampled_from(["({}, {}) ", "[{},{}],", "{} {} "]))
def test_rectangle_numbers_read_back_in_any_separators(tmp_path_factory, nums, pattern):
    path = tmp_path_factory.mktemp("r") / "f.txt"
    path.write_text("".join(pattern.format(nums[i], nums[i + 1]) for i in range(0, len(nums), 2)))
    assert read_rectangles(path).as_numbers() == nums


@pytest.mark.parametrize("text", ["(1e308, 1e308) (inf, -inf)", "(" + "9" * 400 + ", 1) (2, 3)",
                                  "1 2 3 4 " * 40, "(10, 20) (2000000, 30)"])
def test_absurd_rectangles_are_one_line(tmp_path, text):
    (tmp_path / "f.txt").write_text(text)
    with pytest.raises(DatasetError) as e:
        read_rectangles(tmp_path / "f.txt")
    one_line(e.value)


# ------------------------------------------------------------------------------ calibration
json_values = st.recursive(
    st.none() | st.booleans() | st.floats(allow_nan=True) | st.integers() | st.text(max_size=8),
    lambda kids: st.lists(kids, max_size=10) | st.dictionaries(st.text(max_size=4), kids, max_size=6),
    max_leaves=20)
numbers = st.floats(allow_nan=True, allow_infinity=True) | st.integers(-10**400, 10**400)
calib_like = st.fixed_dictionaries({"fx": numbers, "fy": numbers, "cx": numbers, "cy": numbers},
                                   optional={"dist": st.lists(numbers, max_size=15) | json_values})


@FUZZ
@given(calib_like | json_values | st.lists(numbers, min_size=4, max_size=9))
def test_any_calibration_json_is_intrinsics_or_one_line(tmp_path_factory, obj):
    folder = tmp_path_factory.mktemp("c")
    try:
        text = json.dumps(obj)
    except (ValueError, OverflowError):
        return
    (folder / "calibration.json").write_text(text)
    got = outcome(read_calibration, folder)
    if isinstance(got, Intrinsics):
        assert all(math.isfinite(v) for v in (got.fx, got.fy, got.cx, got.cy, *got.dist)) and got.fx > 0


@FUZZ
@given(st.floats(1, 1e5), st.floats(1, 1e5), st.floats(-1e5, 1e5), st.floats(-1e5, 1e5),
       st.lists(st.floats(-10, 10), min_size=5, max_size=5), st.booleans())
def test_valid_calibrations_read_back_in_both_forms(tmp_path_factory, fx, fy, cx, cy, dist, as_list):
    folder = tmp_path_factory.mktemp("c")
    obj = [fx, fy, cx, cy, *dist] if as_list else {"fx": fx, "fy": fy, "cx": cx, "cy": cy, "dist": dist}
    (folder / "calibration.json").write_text(json.dumps(obj))
    assert read_calibration(folder) == Intrinsics(fx, fy, cx, cy, tuple(dist))


def test_deep_or_huge_calibration_is_one_line(tmp_path):
    for text in ["[" * 100_000, '{"fx": 1' + "0" * 400 + ', "fy": 1, "cx": 1, "cy": 1}', " " * (2 << 20)]:
        (tmp_path / "calibration.json").write_text(text)
        with pytest.raises(DatasetError) as e:
            read_calibration(tmp_path)
        one_line(e.value)


# ------------------------------------------------------------------------------ depth
def _depth_folder(tmp_path_factory, suffix: str, data: bytes) -> Path:
    folder = tmp_path_factory.mktemp("d")
    (folder / f"f_depth.{suffix}").write_bytes(data)
    return folder


@FUZZ
@given(st.text(alphabet="0123456789.-+eEnaif \n\t", max_size=400))
def test_any_depth_text_is_a_depth_map_or_one_line(tmp_path_factory, text):
    got = outcome(read_depth, _depth_folder(tmp_path_factory, "txt", text.encode()), "f", SHAPE)
    if isinstance(got, np.ndarray):
        assert got.shape == SHAPE and got.dtype == np.float32 and not (got <= 0).any()


@FUZZ
@given(st.binary(max_size=600))
def test_any_npy_bytes_are_a_depth_map_or_one_line(tmp_path_factory, data):
    header = _npy(np.zeros(SHAPE, np.float32))[:128]
    for blob in (data, header + data, header[:64] + data):
        got = outcome(read_depth, _depth_folder(tmp_path_factory, "npy", blob), "f", SHAPE)
        assert isinstance(got, (np.ndarray, str))


@FUZZ
@given(st.sampled_from(["<f4", "<f8", "<u2", "<i4", ">f4", "|u1"]), st.booleans(),
       st.lists(st.integers(1, 250), min_size=48, max_size=48))
def test_npy_depth_of_any_numeric_dtype_and_order_reads_back(tmp_path_factory, dtype, fortran, values):
    a = np.array(values, np.float32).reshape(SHAPE).astype(dtype)
    a = np.asfortranarray(a) if fortran else a
    got = read_depth(_depth_folder(tmp_path_factory, "npy", _npy(a)), "f", SHAPE)
    assert np.array_equal(got, a.astype(np.float32))


def test_npy_object_array_is_refused_without_unpickling(tmp_path):
    ran = tmp_path / "ran"

    class Bomb:
        def __reduce__(self):
            return (Path.touch, (ran,))

    buf = io.BytesIO()
    np.save(buf, np.array([[Bomb(), 1], [2, 3]], dtype=object), allow_pickle=True)
    (tmp_path / "f_depth.npy").write_bytes(buf.getvalue())
    with pytest.raises(DatasetError, match="numeric"):
        read_depth(tmp_path, "f", (2, 2))
    assert not ran.exists()


@pytest.mark.parametrize("shape", [(10**6, 10**6), (2**40, 1), (16385, 2)])
def test_npy_claiming_a_huge_shape_is_refused_before_allocating(tmp_path, shape):
    header = _npy(np.zeros((1, 1), np.float32)).replace(b"(1, 1)", str(shape).encode(), 1)
    (tmp_path / "f_depth.npy").write_bytes(header)
    t = time.perf_counter()
    with pytest.raises(DatasetError, match="cap"):
        read_depth(tmp_path, "f", (1, 1))
    assert time.perf_counter() - t < 1.0


def test_depth_text_of_a_million_rows_is_refused_while_reading(tmp_path):
    (tmp_path / "f_depth.txt").write_text("1\n" * 1_000_000)
    with pytest.raises(DatasetError, match="rows") as e:
        read_depth(tmp_path, "f", (1_000_000, 1))
    one_line(e.value)


@FUZZ
@given(st.binary(max_size=300))
def test_any_png_bytes_are_a_depth_map_or_one_line(tmp_path_factory, data):
    good = cv2.imencode(".png", np.full(SHAPE, 500, np.uint16))[1].tobytes()
    for blob in (data, good[:33] + data, good[: len(data) % len(good)]):
        got = outcome(read_depth, _depth_folder(tmp_path_factory, "png", blob), "f", SHAPE)
        assert isinstance(got, (np.ndarray, str))


@FUZZ
@given(st.lists(st.integers(0, 65535), min_size=48, max_size=48))
def test_png_depth_reads_back_with_zero_as_invalid(tmp_path_factory, values):
    raw = np.array(values, np.uint16).reshape(SHAPE)
    got = read_depth(_depth_folder(tmp_path_factory, "png", cv2.imencode(".png", raw)[1].tobytes()), "f", SHAPE)
    assert np.array_equal(np.isnan(got), raw == 0) and np.array_equal(got[raw > 0], raw[raw > 0].astype(np.float32))


def _png_header(w: int, h: int) -> bytes:
    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(b"\0" * 64)) + chunk(b"IEND", b""))


def _jpeg_header(w: int, h: int) -> bytes:
    sof = b"\xff\xc0" + struct.pack(">HBHHB", 17, 8, h, w, 3) + b"\x01\x22\x00\x02\x11\x01\x03\x11\x01"
    return b"\xff\xd8" + b"\xff\xe0" + struct.pack(">H", 16) + b"JFIF\0\1\1\0\0\1\0\1\0\0" + sof + b"\xff\xd9"


@pytest.mark.parametrize("make,suffix", [(_png_header, "png"), (_jpeg_header, "jpg")])
@pytest.mark.parametrize("w,h", [(60000, 60000), (30000, 30000), (16385, 10), (8000, 8000)])
def test_image_header_claiming_too_many_pixels_is_refused_before_decoding(tmp_path, make, suffix, w, h):
    path = tmp_path / f"f.{suffix}"
    path.write_bytes(make(w, h))
    t = time.perf_counter()
    with pytest.raises(DatasetError, match="cap") as e:
        read_image(path)
    assert f"{w}×{h}" in one_line(e.value) and time.perf_counter() - t < 1.0


def test_image_header_sizes_are_read_for_every_format_opencv_writes():
    img = np.zeros((37, 53, 3), np.uint8)
    for ext in (".png", ".jpg", ".bmp", ".tif"):
        assert limits.image_header_size(cv2.imencode(ext, img)[1].tobytes()) == (53, 37), ext


# ------------------------------------------------------------------------------ --params and --set
@FUZZ
@given(json_values | st.dictionaries(st.sampled_from([f.name for f in fields(Params)]), json_values, max_size=4))
def test_any_params_json_is_params_or_one_line(tmp_path_factory, obj):
    path = tmp_path_factory.mktemp("p") / "params.json"
    try:
        path.write_text(json.dumps(obj))
    except (ValueError, OverflowError):
        return
    try:
        p = build_params(None, path, ())
    except UserError as e:
        one_line(e)
        return
    assert Params.from_json(p.to_json()) == p


@FUZZ
@given(st.sampled_from([f.name for f in fields(Params)] + ["nope", ""]),
       st.text(max_size=30) | st.sampled_from(["nan", "inf", "-inf", "1e999", "1e300", "0x10", "3.5", "true", "[]"]))
def test_any_set_value_is_params_or_one_line(name, value):
    try:
        p = build_params(None, None, [f"{name}={value}"])
    except UserError as e:
        one_line(e)
        return
    assert Params.from_json(p.to_json()) == p


NUMERIC = [f for f in fields(Params) if str(f.type) in ("int", "float")]


@pytest.mark.parametrize("f", NUMERIC, ids=lambda f: f.name)
def test_every_numeric_field_refuses_nan_inf_huge_and_wrong_types_in_one_line(f):
    bad = ["abc", "[1]", "1e999", str(MAX_MAGNITUDE * 10)] + (["nan", "inf", "-inf"] if str(f.type) == "float"
                                                                else ["2.5", "nan"])
    for value in bad:
        with pytest.raises(UserError) as e:
            build_params(None, None, [f"{f.name}={value}"])
        assert f.name in one_line(e.value), value
    for value in (True, None, [1], {"a": 1}, float("nan")):
        with pytest.raises(ValueError) as e:
            Params.from_dict({f.name: value})
        assert f.name in one_line(e.value)


@pytest.mark.parametrize("f", NUMERIC, ids=lambda f: f.name)
def test_every_numeric_field_accepts_its_default_and_nearby_values_consistently(f):
    """Around each default, a value is accepted (and survives JSON) or refused naming the field."""
    default = getattr(Params(), f.name)

    @settings(max_examples=25, derandomize=True, deadline=2000, database=None)
    @given(st.integers(-50, 50) if str(f.type) == "int" else st.floats(-4.0, 4.0))
    def check(delta):
        value = default + delta if str(f.type) == "int" else default * (1 + delta / 4) + delta / 100
        try:
            p = Params().replace(**{f.name: value})
        except ValueError as e:
            assert f.name.split("_")[0] in one_line(e) or "must" in str(e)
            return
        assert Params.from_json(p.to_json()) == p

    assert Params().replace(**{f.name: default}) == Params()
    check()


@pytest.mark.parametrize("name,good,bad", [
    ("gamma", [0.01, 0.5, 3.0], [0, -1]), ("block_size", [3, 11, 101], [1, 4, 2]),
    ("median_ksize", [3, 5, 31], [1, 2, 4]), ("canny_aperture", [3, 5, 7], [1, 9]),
    ("min_points", [4, 8], [3, 9]), ("axis_ratio_tol", [0, 0.5, 0.99], [1, -0.1]),
    ("min_edge_support", [0.1, 1], [0, 1.5]), ("depth_noise_cell_px", [1, 64], [0, 65]),
])
def test_params_range_limits(name, good, bad):
    for v in good:
        Params().replace(**{name: v})
    for v in bad:
        with pytest.raises(ValueError) as e:
            Params().replace(**{name: v})
        assert name in one_line(e.value)


def _npy(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


# ------------------------------------------------------------------------------ the dataset folder
FILES = ("calibration.json", "f0.png", "f0.txt", "f0_depth.npy", "f1.png", "f1.txt", "f1_depth.npy")


@settings(max_examples=25, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(st.dictionaries(st.sampled_from(FILES[1:]), st.sampled_from(["missing", "garbage", "cut", "empty"]),
                       max_size=6),
       st.binary(min_size=1, max_size=64))
def test_a_dataset_folder_with_any_files_broken_gives_every_frame_a_result(tmp_path_factory, broken, garbage):
    from ccs_pose.batch import load_frames, run_one
    from ccs_pose.dataset import write_calibration, write_frame
    from ccs_pose.frame import Frame

    folder = tmp_path_factory.mktemp("ds")
    rng = np.random.default_rng(1)
    intr = Intrinsics(70.0, 70.0, 32.0, 24.0)
    write_calibration(folder, intr)
    for i in range(2):
        write_frame(folder, Frame(f"f{i}", rng.integers(0, 255, (48, 64, 3), dtype=np.uint8),
                                  rng.uniform(300, 900, (48, 64)).astype(np.float32), intr,
                                  Rectangles.from_numbers([10, 5, 50, 30])))
    for name, how in broken.items():
        path = folder / name
        if how == "missing":
            path.unlink()
        elif how == "garbage":
            path.write_bytes(garbage)
        elif how == "cut":
            path.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 3])
        else:
            path.write_bytes(b"")
    names = [n for n in ("f0", "f1") if (folder / f"{n}.png").exists()]
    results = [run_one(name, item, Params()) for name, item in load_frames(folder)]
    assert [r["frame"] for r in results] == names
    for r in results:
        assert r["status"] in ("ok", "no_pose", "error") and r.get("failure") != "pipeline_error"
        assert "\n" not in str(r.get("reason", ""))
    for n in names:
        damaged = {f"{n}.png", f"{n}.txt", f"{n}_depth.npy"} & set(broken)
        if not damaged:
            assert next(r for r in results if r["frame"] == n)["status"] != "error"


# ------------------------------------------------------------------------------ ONNX models
def _tiny_model(input_hw: tuple[int, int] = (64, 64)) -> bytes:
    from ccs_viz.bench.fuzz import _tiny_onnx

    data = _tiny_onnx()
    if input_hw == (64, 64):
        return data
    import onnx

    model = onnx.load_from_string(data)
    dims = model.graph.input[0].type.tensor_type.shape.dim
    dims[2].dim_value, dims[3].dim_value = input_hw
    return model.SerializeToString()


@settings(max_examples=8, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.integers(0, 10**6), st.binary(max_size=16), st.sampled_from(["cut", "flip", "insert", "random"]))
def test_any_model_file_loads_or_is_one_line(tmp_path_factory, where, junk, how):
    pytest.importorskip("onnxruntime")
    from ccs_pose.detector import DetectorError, YoloDetector

    good = _tiny_model()
    i = where % len(good)
    data = {"cut": good[:i], "flip": good[:i] + bytes([good[i] ^ 0x55]) + good[i + 1:],
            "insert": good[:i] + junk + good[i:], "random": junk * 8}[how]
    path = tmp_path_factory.mktemp("m") / "m.onnx"
    path.write_bytes(data)
    try:
        YoloDetector(path, backend="onnxruntime")
    except DetectorError as e:
        one_line(e)


def test_a_model_that_asks_for_gigabytes_is_refused_without_taking_them(tmp_path):
    pytest.importorskip("onnxruntime")
    from onnx import TensorProto, helper, numpy_helper

    from ccs_pose.detector import DetectorError, YoloDetector

    # a valid YOLOv8 layout (1, 6, N) whose N is 2**28: 6.4 GB of float32 for one inference
    nodes = [helper.make_node("ReduceMean", ["images"], ["m"], keepdims=0, axes=[1, 2, 3]),
             helper.make_node("Reshape", ["m", "one"], ["m1"]),
             helper.make_node("Expand", ["m1", "shape"], ["output0"])]
    graph = helper.make_graph(
        nodes, "greedy", [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 64, 64])],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, 6, "N"])],
        [numpy_helper.from_array(np.array([1, 1, 1], np.int64), "one"),
         numpy_helper.from_array(np.array([1, 6, 2**28], np.int64), "shape")])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    (tmp_path / "greedy.onnx").write_bytes(model.SerializeToString())
    rss = psutil_rss()
    with pytest.raises(DetectorError, match="allocate|MB") as e:
        YoloDetector(tmp_path / "greedy.onnx", backend="onnxruntime")
    one_line(e.value)
    assert psutil_rss() - rss < 200 << 20


def psutil_rss() -> int:
    import psutil

    return psutil.Process().memory_info().rss


def test_a_model_declaring_a_huge_input_is_refused_before_allocating(tmp_path):
    pytest.importorskip("onnxruntime")
    from ccs_pose.detector import DetectorError, YoloDetector

    (tmp_path / "big.onnx").write_bytes(_tiny_model((32768, 32768)))
    t = time.perf_counter()
    with pytest.raises(DetectorError, match="cap"):
        YoloDetector(tmp_path / "big.onnx", backend="onnxruntime")
    assert time.perf_counter() - t < 5.0
    (tmp_path / "tiny.onnx").write_bytes(_tiny_model())
    assert YoloDetector(tmp_path / "tiny.onnx", backend="onnxruntime").n_classes == 2
