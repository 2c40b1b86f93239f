"""The socket detector: a YOLOv8 ONNX export that finds the upper (J1772) and lower (DC) boxes.

The thesis trains a YOLOv8 network to put two rectangles around the socket (docs/socket-model.md,
"The detector's two rectangles"); the pipeline only looks for ellipses inside them. This
module runs such a network exported to ONNX (``yolo export format=onnx``) without the
ultralytics package, through onnxruntime or OpenCV's DNN module.

The ultralytics detection layout, which is all this module assumes:

- input ``(1, 3, H, W)`` float32, RGB, values 0..1, the image letterboxed into H×W
  (scaled to fit, centred, padded with grey 114) — H = W = 640 by default;
- output ``(1, 4 + nc, N)``: for each of N candidates, rows ``cx, cy, w, h`` in input
  pixels, then ``nc`` class scores (already sigmoid-ed; there is no objectness row).

Decoding keeps candidates whose best class score reaches ``conf``, suppresses overlaps per
class (IoU above ``iou``), and maps the boxes back to image pixels by undoing the letterbox.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from . import limits
from .detector_vet import vet
from .frame import Frame, Rect, Rectangles
from .optional import optional_import

PAD_VALUE = 114  # ultralytics' letterbox grey
DEFAULT_CLASS_MAP: Mapping[str, int] = {"upper": 0, "lower": 1}
MAX_CANDIDATES = 300  # best-scoring boxes kept for NMS
BACKENDS = ("auto", "onnxruntime", "opencv")


class DetectorError(ValueError):
    """The model cannot be loaded or does not have the YOLOv8 layout; one line."""


@dataclass(frozen=True)
class Letterbox:
    """How an image was fitted into the network input: ``input = image * scale + (pad_x, pad_y)``."""

    scale: float
    pad_x: int
    pad_y: int

    def to_image(self, xyxy: np.ndarray) -> np.ndarray:
        """(N, 4) input-pixel boxes -> image pixels."""
        out = np.asarray(xyxy, dtype=np.float64).copy()
        out[:, [0, 2]] = (out[:, [0, 2]] - self.pad_x) / self.scale
        out[:, [1, 3]] = (out[:, [1, 3]] - self.pad_y) / self.scale
        return out


@dataclass(frozen=True)
class Detection:
    """One kept box in image pixels (x1, y1, x2, y2 floats), its score and class index."""

    x1: float
    y1: float
    x2: float
    y2: float
    score: float
    class_id: int

    @property
    def center_y(self) -> float:
        return 0.5 * (self.y1 + self.y2)

    def to_rect(self, width: int, height: int) -> Rect:
        """Rounded to whole pixels and clipped to the image."""
        x1, x2 = (int(np.clip(round(v), 0, width)) for v in (self.x1, self.x2))
        y1, y2 = (int(np.clip(round(v), 0, height)) for v in (self.y1, self.y2))
        return Rect(x1, y1, x2, y2)


# --------------------------------------------------------------------------- pre/post-processing
def letterbox(image_bgr: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, Letterbox]:
    """Fit a BGR image into ``size`` = (H, W) as ultralytics does; returns the (1, 3, H, W) blob.

    Scale is ``min(H / h, W / w)``; the remaining border is split evenly (the odd pixel goes
    bottom/right) and filled with grey 114; channels become RGB and values 0..1.
    """
    in_h, in_w = size
    h, w = image_bgr.shape[:2]
    scale = min(in_h / h, in_w / w)
    new_w, new_h = int(round(w * scale)), int(round(h * scale))
    pad_x, pad_y = (in_w - new_w) / 2, (in_h - new_h) / 2
    left, top = int(round(pad_x - 0.1)), int(round(pad_y - 0.1))
    resized = image_bgr if (new_w, new_h) == (w, h) else cv2.resize(image_bgr, (new_w, new_h),
                                                                     interpolation=cv2.INTER_LINEAR)
    canvas = np.full((in_h, in_w, 3), PAD_VALUE, dtype=np.uint8)
    canvas[top:top + new_h, left:left + new_w] = resized
    blob = canvas[:, :, ::-1].transpose(2, 0, 1)[None].astype(np.float32) / 255.0
    return np.ascontiguousarray(blob), Letterbox(scale, left, top)


def nms(boxes_xyxy: np.ndarray, scores: np.ndarray, iou: float) -> np.ndarray:
    """Indices of the boxes kept by greedy non-maximum suppression, best score first."""
    order = np.argsort(-scores, kind="stable")
    x1, y1, x2, y2 = boxes_xyxy.T
    areas = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    keep: list[int] = []
    while order.size:
        i = int(order[0])
        keep.append(i)
        rest = order[1:]
        iw = np.clip(np.minimum(x2[i], x2[rest]) - np.maximum(x1[i], x1[rest]), 0, None)
        ih = np.clip(np.minimum(y2[i], y2[rest]) - np.maximum(y1[i], y1[rest]), 0, None)
        inter = iw * ih
        union = areas[i] + areas[rest] - inter
        overlap = np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)
        order = rest[overlap <= iou]
    return np.asarray(keep, dtype=np.int64)


def decode(output: np.ndarray, box: Letterbox, conf: float, iou: float) -> list[Detection]:
    """YOLOv8 ``(1, 4 + nc, N)`` output -> detections in image pixels, best first, NMS per class."""
    pred = np.asarray(output, dtype=np.float32)
    if pred.ndim != 3 or pred.shape[0] != 1 or pred.shape[1] < 5:
        raise DetectorError(f"model output is {tuple(pred.shape)}; expected the YOLOv8 layout (1, 4 + classes, N)")
    pred = pred[0].T  # (N, 4 + nc)
    scores_all = pred[:, 4:]
    class_ids = np.argmax(scores_all, axis=1)
    scores = scores_all[np.arange(len(pred)), class_ids]
    # a model gone wrong (a bad export, fp16 overflow) gives NaN or inf: such a box is no detection
    sel = np.flatnonzero((scores >= conf) & np.isfinite(pred[:, :4]).all(axis=1))
    if sel.size == 0:
        return []
    if sel.size > MAX_CANDIDATES:  # as ultralytics' max_det: the NMS loop stays short on noisy images
        sel = sel[np.argsort(-scores[sel], kind="stable")[:MAX_CANDIDATES]]
    cx, cy, w, h = pred[sel, :4].T
    xyxy = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=1)
    scores, class_ids = scores[sel], class_ids[sel]
    xyxy = box.to_image(xyxy)
    kept: list[Detection] = []
    for c in np.unique(class_ids):
        idx = np.flatnonzero(class_ids == c)
        for k in idx[nms(xyxy[idx], scores[idx], iou)]:
            kept.append(Detection(*(float(v) for v in xyxy[k]), float(scores[k]), int(c)))
    kept.sort(key=lambda d: -d.score)
    return kept


def to_rectangles(dets: Sequence[Detection], n_classes: int, class_map: Mapping[str, int],
                  width: int, height: int) -> Rectangles:
    """Pick the upper and lower box from the detections (best score first).

    With two or more classes, each box is the best detection of its mapped class. A
    one-class model finds "socket parts" only: the two best boxes are taken and the higher
    one (smaller centre y, image y points down) is the upper J1772 box; a single box is
    the upper one, as the thesis's 4-number rectangle files mean.
    """
    if n_classes == 1:
        best = sorted(dets[:2], key=lambda d: d.center_y)
        rects = [d.to_rect(width, height) for d in best]
        return Rectangles(upper=rects[0] if rects else None, lower=rects[1] if len(rects) > 1 else None)
    picked: dict[str, Rect | None] = {"upper": None, "lower": None}
    for role, cls in class_map.items():
        match = next((d for d in dets if d.class_id == cls), None)
        picked[role] = None if match is None else match.to_rect(width, height)
    return Rectangles(upper=picked["upper"], lower=picked["lower"])


def parse_class_map(text: str) -> dict[str, int]:
    """``"upper=0,lower=1"`` -> {"upper": 0, "lower": 1} (for a command-line option)."""
    out: dict[str, int] = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        role, sep, idx = part.partition("=")
        if not sep or not idx.strip().isdigit():
            raise ValueError(f"class map entry {part!r} must look like upper=0")
        out[role.strip()] = int(idx)
    return validate_class_map(out)


def validate_class_map(class_map: Mapping[str, int]) -> dict[str, int]:
    roles = set(class_map)
    if not roles or not roles <= {"upper", "lower"}:
        raise ValueError(f"class map must name 'upper' and/or 'lower', got {sorted(roles)}")
    if len(set(class_map.values())) != len(class_map) or any(int(v) < 0 for v in class_map.values()):
        raise ValueError(f"class map needs distinct non-negative class indices, got {dict(class_map)}")
    return {k: int(v) for k, v in class_map.items()}


# --------------------------------------------------------------------------- backends
class _OrtBackend:
    name = "onnxruntime"

    def __init__(self, path: Path) -> None:
        ort = optional_import("onnxruntime", "the onnxruntime backend needs onnxruntime: pip install onnxruntime",
                              DetectorError)
        opts = ort.SessionOptions()
        opts.log_severity_level = 3  # errors only; warnings about unused initialisers are noise
        try:
            self.session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own exception types for bad protobufs
            raise DetectorError(f"{path}: not a loadable ONNX model ({_first_line(e)})") from None
        inputs = self.session.get_inputs()
        if len(inputs) != 1:
            raise DetectorError(f"{path}: expected one image input, the model has {len(inputs)}")
        self.input_name = inputs[0].name
        self.input_shape = tuple(inputs[0].shape)

    def run(self, blob: np.ndarray) -> np.ndarray:
        return self.session.run(None, {self.input_name: blob})[0]


class _CvBackend:
    name = "opencv"

    def __init__(self, path: Path) -> None:
        try:
            self.net = cv2.dnn.readNetFromONNX(str(path))
        except cv2.error as e:
            raise DetectorError(f"{path}: OpenCV DNN cannot load this ONNX model ({_first_line(e)})") from None
        if self.net.empty():
            raise DetectorError(f"{path}: OpenCV DNN loaded an empty network")
        self.input_shape: tuple = ()

    def run(self, blob: np.ndarray) -> np.ndarray:
        self.net.setInput(blob)
        return np.asarray(self.net.forward())


def _first_line(e: BaseException) -> str:
    text = str(getattr(e, "err", None) or e).strip()  # cv2.error keeps the bare message in .err
    return text.splitlines()[-1].strip() if text else type(e).__name__


def _open_backend(path: Path, backend: str) -> _OrtBackend | _CvBackend:
    if backend not in BACKENDS:
        raise DetectorError(f"unknown detector backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    if backend == "auto":
        try:
            import onnxruntime  # noqa: F401
        except ImportError:
            return _CvBackend(path)
        return _OrtBackend(path)
    return _OrtBackend(path) if backend == "onnxruntime" else _CvBackend(path)


def _static_size(shape: tuple) -> tuple[int, int] | None:
    """(H, W) when the model's input shape is fixed, else None (dynamic axes are strings)."""
    if len(shape) == 4 and all(isinstance(v, int) and v > 0 for v in shape[2:]):
        return int(shape[2]), int(shape[3])
    return None


# --------------------------------------------------------------------------- detector
class YoloDetector:
    """A YOLOv8 ONNX detection export producing the pipeline's two rectangles.

    model_path: the ``.onnx`` file. backend: ``auto`` (onnxruntime when installed, else
    OpenCV DNN), ``onnxruntime`` or ``opencv``. conf: minimum class score (0..1). iou:
    overlap above which a weaker box of the same class is dropped. class_map: which class
    index is the ``upper`` (J1772) and which the ``lower`` (DC) box; ignored by a one-class
    model. input_size: (H, W) of the network input; read from the model when it is fixed
    (onnxruntime), else 640×640. The model is first loaded and run once in a memory-capped
    child process (``detector_vet``; ``vetted=True`` is that child).
    """

    def __init__(self, model_path: str | Path, backend: str = "auto", conf: float = 0.25, iou: float = 0.45,
                 class_map: Mapping[str, int] | None = None, input_size: int | tuple[int, int] | None = None,
                 *, vetted: bool = False):
        path = Path(model_path)
        if not path.is_file():
            raise DetectorError(f"{path}: model file not found")
        try:
            limits.check_file_size(path, limits.MAX_MODEL_BYTES, "the model file")
        except limits.LimitError as e:
            raise DetectorError(f"{path}: {e}") from None
        if not (0.0 <= conf <= 1.0 and 0.0 <= iou <= 1.0):
            raise DetectorError(f"conf and iou must be in 0..1, got conf={conf}, iou={iou}")
        self.path, self.conf, self.iou = path, float(conf), float(iou)
        try:
            self.class_map = validate_class_map(DEFAULT_CLASS_MAP if class_map is None else class_map)
        except ValueError as e:
            raise DetectorError(str(e)) from None
        if not vetted:  # a model's graph decides its memory: load and run it in a capped process first
            given = None if input_size is None else ((input_size, input_size) if isinstance(input_size, int)
                                                     else (int(input_size[0]), int(input_size[1])))
            reason = vet(path, backend, given)
            if reason is not None:
                raise DetectorError(reason)
        self._backend = _open_backend(path, backend)
        self.backend = self._backend.name
        self.input_size = self._input_size(input_size)
        self.n_classes = self._probe_classes()
        self.last: list[Detection] = []  # every kept box of the latest detect(), for display

    @property
    def name(self) -> str:
        return f"yolov8:{self.path.name}"

    def _input_size(self, given: int | tuple[int, int] | None) -> tuple[int, int]:
        if given is not None:
            size = (given, given) if isinstance(given, int) else (int(given[0]), int(given[1]))
        else:
            size = _static_size(self._backend.input_shape) or (640, 640)
        if min(size) < 32 or size[0] % 32 or size[1] % 32:
            raise DetectorError(f"network input must be a multiple of 32 pixels, got {size[0]}×{size[1]}")
        try:  # the probe below allocates an image of this size: a model must not choose it freely
            limits.check_image_size(size[1], size[0], f"{self.path}: the network input")
        except limits.LimitError as e:
            raise DetectorError(str(e)) from None
        return size

    def _probe_classes(self) -> int:
        """Run one grey image to learn nc and check the output layout before the first frame."""
        grey = np.full((self.input_size[0], self.input_size[1], 3), PAD_VALUE, np.uint8)
        out = self._infer(letterbox(grey, self.input_size)[0])
        # (1, 300, 6) is an export with NMS built in: fewer candidates than rows is not YOLOv8's layout
        if out.ndim != 3 or out.shape[0] != 1 or out.shape[1] < 5 or out.shape[2] < out.shape[1]:
            raise DetectorError(f"{self.path}: output is {tuple(out.shape)}; expected the YOLOv8 detection "
                                f"layout (1, 4 + classes, N) — export with `yolo export format=onnx nms=False`")
        nc = int(out.shape[1] - 4)
        if nc > 1 and max(self.class_map.values()) >= nc:
            raise DetectorError(f"class map {self.class_map} names a class the {nc}-class model does not have")
        return nc

    def _infer(self, blob: np.ndarray) -> np.ndarray:
        try:
            out = self._backend.run(blob)
        except Exception as e:  # noqa: BLE001 - cv2.error, onnxruntime's own types (Fail, InvalidArgument ...)
            raise DetectorError(f"{self.path}: inference failed ({_first_line(e)})") from None
        if not isinstance(out, np.ndarray) or out.dtype.kind not in "fiu":
            raise DetectorError(f"{self.path}: the model's first output is not a numeric tensor")
        return out

    def detections(self, image_bgr: np.ndarray) -> list[Detection]:
        """Every box kept after the score threshold and NMS, in image pixels, best first."""
        if not (isinstance(image_bgr, np.ndarray) and image_bgr.dtype == np.uint8 and image_bgr.ndim == 3
                and image_bgr.shape[2] == 3):
            raise ValueError(f"detector input must be (H, W, 3) uint8 BGR, got {getattr(image_bgr, 'shape', None)}")
        blob, box = letterbox(image_bgr, self.input_size)
        return decode(self._infer(blob), box, self.conf, self.iou)

    def detect(self, image_bgr: np.ndarray) -> Rectangles:
        """The upper and lower rectangles for one BGR image (either may be missing)."""
        self.last = self.detections(image_bgr)
        h, w = image_bgr.shape[:2]
        return to_rectangles(self.last, self.n_classes, self.class_map, w, h)


# --------------------------------------------------------------------------- source wrapper
class DetectedSource:
    """A source whose frames carry the detector's rectangles instead of their own.

    Everything else (name, errors, end reason, close) is the wrapped source's.
    """

    def __init__(self, source, detector: YoloDetector) -> None:
        self.source = source
        self.detector = detector
        self.name = f"{source.name}+{detector.name}"

    def __iter__(self) -> Iterator[Frame]:
        for frame in self.source:
            yield dataclasses.replace(frame, rects=self.detector.detect(frame.image))

    def __getattr__(self, attr: str):
        # errors, end_reason ... of the wrapped source (only called for missing attributes)
        return getattr(self.__dict__["source"], attr)

    def close(self) -> None:
        self.source.close()

    def __enter__(self) -> DetectedSource:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def with_detector(source, detector: YoloDetector) -> DetectedSource:
    """Replace each frame's rectangles (from a file or none) with the detector's."""
    return DetectedSource(source, detector)
