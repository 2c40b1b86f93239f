"""YOLOv8 ONNX detector: decoding, letterbox, NMS, class roles, both backends.

The tests build their own ONNX models with the ultralytics output layout (1, 4 + nc, N):
the 640×640 input is cut into a 20×20 grid of 32-pixel cells; candidate n is a fixed
64×32 box centred on cell n, and its class scores are computed from the image inside the
cell — class 0 = mean(R) − mean(G) ("red"), class 1 = mean(B) − mean(G) ("blue"). So which
box wins depends on the picture, grey padding scores 0, and a cell-aligned saturated patch
scores exactly 1.0.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ccs_pose.detector import (
    DetectorError,
    Letterbox,
    YoloDetector,
    decode,
    letterbox,
    nms,
    parse_class_map,
    with_detector,
)
from ccs_pose.frame import Frame, Intrinsics, Rect, Rectangles

onnx = pytest.importorskip("onnx")
from onnx import TensorProto, helper, numpy_helper  # noqa: E402

SIZE, CELL, BOX_W, BOX_H = 640, 32, 64, 32
RED, BLUE = (0, 0, 255), (255, 0, 0)  # BGR


def build_grid_model(path: Path, n_classes: int = 2) -> Path:
    g = SIZE // CELL
    n = g * g
    cy, cx = np.mgrid[0:g, 0:g].astype(np.float32) * CELL + CELL / 2
    boxes = np.stack([cx.ravel(), cy.ravel(), np.full(n, BOX_W, np.float32), np.full(n, BOX_H, np.float32)])[None]
    nodes = [helper.make_node("AveragePool", ["images"], ["pooled"], kernel_shape=[CELL, CELL], strides=[CELL, CELL]),
             helper.make_node("Reshape", ["pooled", "shape"], ["flat"]),
             helper.make_node("Split", ["flat"], ["r", "g", "b"], axis=1, num_outputs=3),
             helper.make_node("Sub", ["r", "g"], ["s0"])]
    scores = ["s0"]
    if n_classes == 2:
        nodes.append(helper.make_node("Sub", ["b", "g"], ["s1"]))
        scores.append("s1")
    nodes.append(helper.make_node("Concat", ["boxes", *scores], ["output0"], axis=1))
    graph = helper.make_graph(
        nodes, "grid_yolo",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, SIZE, SIZE])],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, 4 + n_classes, n])],
        [numpy_helper.from_array(boxes.astype(np.float32), "boxes"),
         numpy_helper.from_array(np.array([1, 3, n], np.int64), "shape")])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def build_nms_export_model(path: Path) -> Path:
    """A model with ultralytics' ``nms=True`` output (1, 300, 6): not the layout we decode."""
    out = numpy_helper.from_array(np.zeros((1, 300, 6), np.float32), "const")
    nodes = [helper.make_node("ReduceMean", ["images"], ["m"], keepdims=0),
             helper.make_node("Add", ["const", "m"], ["output0"])]
    graph = helper.make_graph(
        nodes, "nms_export", [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, SIZE, SIZE])],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, 300, 6])], [out])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    model.ir_version = 8
    onnx.save(model, str(path))
    return path


@pytest.fixture(scope="module")
def models(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("models")
    return {"two": build_grid_model(d / "two.onnx", 2), "one": build_grid_model(d / "one.onnx", 1)}


def backends() -> list[str]:
    return ["onnxruntime", "opencv"]


def hd_image() -> np.ndarray:
    return np.zeros((720, 1280, 3), np.uint8)


# 1280×720 -> scale 0.5, 140 px grey bars above and below: input = image / 2 + (0, 140).
# Cell (col 10, row 8) covers input x 320..352, y 256..288 = image x 640..704, y 232..296.
# Its 64×32 box (cx 336, cy 272) maps back to image x 608..736, y 232..296.
UPPER_PATCH = (slice(232, 296), slice(640, 704))
UPPER_RECT = Rect(608, 232, 736, 296)
# Cell (col 4, row 14): input x 128..160, y 448..480 = image x 256..320, y 616..680; box (cx 144) -> x 224..352.
LOWER_PATCH = (slice(616, 680), slice(256, 320))
LOWER_RECT = Rect(224, 616, 352, 680)


@pytest.mark.parametrize("backend", backends())
def test_detector_undoes_letterbox_for_1280x720(models, backend):
    img = hd_image()
    img[UPPER_PATCH] = RED
    img[LOWER_PATCH] = BLUE
    det = YoloDetector(models["two"], backend=backend)
    assert det.backend == backend and det.n_classes == 2 and det.input_size == (640, 640)
    rects = det.detect(img)
    assert rects == Rectangles(upper=UPPER_RECT, lower=LOWER_RECT)
    assert [round(d.score, 5) for d in det.last] == [1.0, 1.0]


@pytest.mark.parametrize("backend", backends())
def test_detector_undoes_horizontal_letterbox_for_portrait_image(models, backend):
    # 720 wide × 960 high -> scale 2/3, 80 px bars left and right: input = image * 2/3 + (80, 0).
    # Cell (col 5, row 10) = input x 160..192, y 320..352 = image x 120..168, y 480..528.
    img = np.zeros((960, 720, 3), np.uint8)
    img[480:528, 120:168] = RED
    rects = YoloDetector(models["two"], backend=backend).detect(img)
    # box cx 176 ± 32, cy 336 ± 16 in input pixels -> image x 96..192, y 480..528
    assert rects == Rectangles(upper=Rect(96, 480, 192, 528))


def test_detector_backends_agree_on_partial_cells(models):
    rng = np.random.default_rng(3)
    img = hd_image()
    for _ in range(6):  # patches not aligned to cells: fractional scores, several candidates
        y, x = int(rng.integers(0, 650)), int(rng.integers(0, 1200))
        img[y:y + 70, x:x + 80] = RED if rng.random() < 0.5 else BLUE
    a = YoloDetector(models["two"], backend="onnxruntime", conf=0.1)
    b = YoloDetector(models["two"], backend="opencv", conf=0.1)
    assert a.detect(img) == b.detect(img)
    assert len(a.last) == len(b.last) > 2
    assert np.allclose([d.score for d in a.last], [d.score for d in b.last], atol=1e-5)


def test_detector_score_below_conf_finds_nothing(models):
    img = hd_image()
    img[UPPER_PATCH] = (0, 0, 50)  # red score 50/255 = 0.196
    assert YoloDetector(models["two"]).detect(img) == Rectangles()
    assert YoloDetector(models["two"], conf=0.15).detect(img) == Rectangles(upper=UPPER_RECT)


def test_detector_only_upper_when_dc_part_unseen(models):
    img = hd_image()
    img[UPPER_PATCH] = RED
    assert YoloDetector(models["two"]).detect(img) == Rectangles(upper=UPPER_RECT)


def test_detector_class_map_swaps_roles(models):
    img = hd_image()
    img[UPPER_PATCH] = RED
    img[LOWER_PATCH] = BLUE
    det = YoloDetector(models["two"], class_map=parse_class_map("upper=1, lower=0"))
    assert det.detect(img) == Rectangles(upper=LOWER_RECT, lower=UPPER_RECT)


def test_detector_one_class_assigns_upper_lower_by_height(models):
    img = hd_image()
    img[LOWER_PATCH] = RED  # the lower patch is the stronger one ...
    img[UPPER_PATCH] = (0, 0, 200)  # ... but the upper box is the higher one
    rects = YoloDetector(models["one"]).detect(img)
    assert rects == Rectangles(upper=UPPER_RECT, lower=LOWER_RECT)


def test_detector_nms_drops_overlapping_duplicate(models):
    # Two horizontally adjacent cells both score 1.0; their 64×32 boxes overlap with IoU 1/3.
    img = hd_image()
    img[232:296, 640:768] = RED
    assert YoloDetector(models["one"], iou=0.45).detect(img).count == 2
    kept = YoloDetector(models["one"], iou=0.3).detect(img)
    assert kept.count == 1 and kept.upper is not None


def test_detector_nms_keeps_disjoint_and_best_first():
    boxes = np.array([[0, 0, 10, 10], [1, 1, 11, 11], [50, 50, 60, 60], [0, 0, 10, 10.5]], float)
    scores = np.array([0.5, 0.9, 0.7, 0.4])
    assert nms(boxes, scores, 0.45).tolist() == [1, 2]
    assert nms(boxes, scores, 0.99).tolist() == [1, 2, 0, 3]


def test_detector_decode_keeps_best_of_many_candidates():
    # 1000 disjoint 10×10 boxes all above conf: at most 300 survive, the best one first.
    n = 1000
    cx = (np.arange(n) % 40) * 16.0 + 8
    cy = (np.arange(n) // 40) * 16.0 + 8
    scores = np.linspace(0.3, 0.9, n)[np.random.default_rng(5).permutation(n)]
    out = np.stack([cx, cy, np.full(n, 10.0), np.full(n, 10.0), scores])[None].astype(np.float32)
    dets = decode(out, Letterbox(1.0, 0, 0), conf=0.25, iou=0.45)
    best = int(np.argmax(scores))
    assert len(dets) == 300 and dets[0].score == pytest.approx(0.9)
    assert (dets[0].x1, dets[0].y1) == pytest.approx((cx[best] - 5, cy[best] - 5))
    assert [d.score for d in dets] == sorted((d.score for d in dets), reverse=True)


def test_detector_decode_drops_boxes_that_are_not_numbers():
    # the best-scored candidate has a NaN width, another an infinite centre: both are dropped,
    # the finite one is kept (before, round(nan) raised out of the live loop)
    out = np.array([[[100.0, np.inf, 300.0]], [[50.0, 60.0, 70.0]], [[np.nan, 20.0, 20.0]], [[20.0, 20.0, 20.0]],
                    [[0.9, 0.8, 0.5]]], np.float32).reshape(1, 5, 3)
    dets = decode(out, Letterbox(1.0, 0, 0), conf=0.25, iou=0.45)
    assert len(dets) == 1 and dets[0].score == pytest.approx(0.5)
    assert dets[0].to_rect(1280, 720) == Rect(290, 60, 310, 80)


def test_detector_letterbox_pads_with_grey_and_rgb_order():
    img = np.zeros((720, 1280, 3), np.uint8)
    img[:] = (10, 20, 30)  # BGR
    blob, box = letterbox(img, (640, 640))
    assert blob.shape == (1, 3, 640, 640) and blob.dtype == np.float32
    assert box == Letterbox(0.5, 0, 140)
    assert np.allclose(blob[0, :, 320, 320], np.array([30, 20, 10]) / 255.0)  # RGB
    assert np.allclose(blob[0, :, 10, 320], 114 / 255.0) and np.allclose(blob[0, :, 639, 320], 114 / 255.0)


def test_detector_missing_model_is_one_line(tmp_path):
    with pytest.raises(DetectorError, match="model file not found") as e:
        YoloDetector(tmp_path / "socket.onnx")
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("backend", backends())
def test_detector_corrupt_model_is_one_line(tmp_path, backend):
    bad = tmp_path / "socket.onnx"
    bad.write_bytes(b"\x08\x07garbage that is no protobuf" * 10)
    with pytest.raises(DetectorError) as e:
        YoloDetector(bad, backend=backend)
    assert str(e.value).startswith(str(bad)) and "\n" not in str(e.value)


def test_detector_rejects_nms_export_layout(tmp_path):
    with pytest.raises(DetectorError, match=r"\(1, 300, 6\).*nms=False"):
        YoloDetector(build_nms_export_model(tmp_path / "nms.onnx"))


def test_detector_class_map_outside_model_rejected(models):
    with pytest.raises(DetectorError, match="does not have"):
        YoloDetector(models["two"], class_map={"upper": 0, "lower": 5})
    with pytest.raises(ValueError, match="upper=0"):
        parse_class_map("upper:0")


class ListSource:
    """A minimal real Source over in-memory frames."""

    name = "list"

    def __init__(self, frames: list[Frame]) -> None:
        self.frames, self.closed, self.errors = frames, False, ["kept"]

    def __iter__(self):
        return iter(self.frames)

    def close(self) -> None:
        self.closed = True


def test_detector_with_detector_replaces_rectangles(models):
    img = hd_image()
    img[UPPER_PATCH] = RED
    stale = Rectangles(upper=Rect(1, 2, 3, 4), lower=Rect(5, 6, 7, 8))
    frames = [Frame(f"{i}", img, None, Intrinsics.zed_mini_hd720(), stale, index=i) for i in range(2)]
    src = ListSource(frames)
    with with_detector(src, YoloDetector(models["two"])) as wrapped:
        out = list(wrapped)
        assert wrapped.errors == ["kept"] and wrapped.name == "list+yolov8:two.onnx"
    assert src.closed
    assert [f.rects for f in out] == [Rectangles(upper=UPPER_RECT)] * 2
    assert [f.index for f in out] == [0, 1] and out[0].image is img
