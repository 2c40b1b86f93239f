"""Dataset folders in the thesis's file format (docs/data-format.md).

DATASET/
  calibration.json            dict {fx, fy, cx, cy, dist} or list [fx, fy, cx, cy, k1, k2, p1, p2, k3]
  NAME_calibration.json       optional: this frame's own intrinsics, in place of calibration.json's
                              (a folder of frames from several lenses: the simulator's distortion family)
  NAME.png | NAME.jpg         left image, BGR
  NAME.txt                    rectangles: 0, 4 (upper) or 8 (upper, lower) integers, any separators
  NAME_depth.{txt,npy,png}    optional depth in mm (txt: nan/inf invalid; npy: NaN invalid; png: uint16,
                              0 invalid); none means a camera without depth (a photograph)
  gt/NAME.json                optional ground truth

Reading a frame raises ``DatasetError`` with a one-line message for a missing, corrupt or
oversized file (``ccs_pose.limits``: sizes are checked from the file's size or header before
anything is decoded); batch runs turn that into the frame's ``error`` result and go on.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from . import limits
from .frame import Frame, Intrinsics, Rectangles, Truth, parse_numbers

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
DEPTH_SUFFIXES = ("_depth.npy", "_depth.png", "_depth.txt")


class DatasetError(ValueError):
    """A dataset file is missing or unreadable; the message is one line."""


_PARSE_ERRORS = (ValueError, TypeError, OverflowError, RecursionError, UnicodeDecodeError, OSError)
"""What reading a stranger's file can raise (JSON nested too deep, a number too large for a
float, no permission): each becomes the frame's one-line error, not the end of the run."""


def _read_text(path: Path, cap: int = limits.MAX_TEXT_BYTES) -> str:
    """A small text file, refused before reading when it is larger than ``cap``."""
    limits.check_file_size(path, cap, "the file")
    return path.read_text(errors="replace")


def _first_line(e: BaseException) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


FRAME_CALIBRATION = "_calibration.json"
"""A frame's own intrinsics file: ``NAME`` + this."""


def read_calibration(folder: Path) -> Intrinsics:
    path = Path(folder) / "calibration.json"
    if not path.is_file():
        raise DatasetError(f"{path}: calibration file missing")
    return _read_intrinsics(path)


def _read_intrinsics(path: Path) -> Intrinsics:
    try:
        return Intrinsics.from_json(json.loads(_read_text(path)))
    except _PARSE_ERRORS as e:
        raise DatasetError(f"{path}: {_first_line(e)}") from None


def list_names(folder: Path) -> list[str]:
    """Frame names (image files that are not depth maps), in name order."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DatasetError(f"{folder}: not a dataset folder")
    names = {p.stem for p in folder.iterdir()
             if p.suffix.lower() in IMAGE_SUFFIXES and not p.stem.endswith("_depth")}
    return sorted(names)


def _image_path(folder: Path, name: str) -> Path:
    for suf in IMAGE_SUFFIXES:
        p = folder / f"{name}{suf}"
        if p.is_file():
            return p
    raise DatasetError(f"{folder / name}.png: image missing")


def read_image(path: Path) -> np.ndarray:
    """8-bit BGR; the header's size is checked against ``limits`` before OpenCV decodes."""
    return _decode_image(path, cv2.IMREAD_COLOR, "not a readable image")


def _decode_image(path: Path, flags: int, unreadable: str) -> np.ndarray:
    try:
        if not path.is_file():
            raise DatasetError(f"{path}: {unreadable}")
        limits.check_file_size(path, limits.MAX_IMAGE_FILE_BYTES, "the image file")
        data = np.fromfile(str(path), dtype=np.uint8)
        limits.check_encoded_image(data[:1 << 16].tobytes(), "the image header")
        img = cv2.imdecode(data, flags) if data.size else None
    except limits.LimitError as e:
        raise DatasetError(f"{path}: {e}") from None
    except OSError as e:
        raise DatasetError(f"{path}: {unreadable} ({e.strerror or e})") from None
    except cv2.error as e:  # OpenCV's own checks (its pixel cap, a corrupt stream)
        raise DatasetError(f"{path}: {unreadable} ({_first_line(e)})") from None
    if img is None:
        raise DatasetError(f"{path}: {unreadable}")
    return img


def read_rectangles(path: Path) -> Rectangles:
    if not path.is_file():
        raise DatasetError(f"{path}: rectangle file missing")
    try:
        return Rectangles.from_numbers(parse_numbers(_read_text(path)))
    except _PARSE_ERRORS as e:
        raise DatasetError(f"{path}: {_first_line(e)}") from None


def read_depth(folder: Path, name: str, shape: tuple[int, int]) -> np.ndarray | None:
    """Depth in mm as float32 with NaN for invalid, from whichever encoding exists.

    None when the frame has no depth file: a photograph from a camera without depth runs on
    the circles' known sizes alone, as a live camera without depth does.
    """
    for suf in DEPTH_SUFFIXES:
        path = folder / f"{name}{suf}"
        if path.is_file():
            depth = _decode_depth(path)
            if depth.shape != shape:
                raise DatasetError(f"{path}: depth is {depth.shape[1]}×{depth.shape[0]}, "
                                   f"image is {shape[1]}×{shape[0]}")
            return depth
    return None


def _decode_depth(path: Path) -> np.ndarray:
    try:
        if path.suffix == ".npy":
            d = _load_npy(path)
        elif path.suffix == ".png":
            raw = _decode_image(path, cv2.IMREAD_UNCHANGED, "not a readable PNG")
            if raw.ndim != 2:
                raise ValueError("not a single-channel 16-bit PNG")
            d = raw.astype(np.float32)
            d[raw == 0] = np.nan
        else:
            d = _depth_text(path)
    except DatasetError:
        raise
    except limits.LimitError as e:
        raise DatasetError(f"{path}: {e}") from None
    except (*_PARSE_ERRORS, EOFError) as e:
        raise DatasetError(f"{path}: corrupt depth ({_first_line(e)})") from None
    if d.ndim != 2:
        raise DatasetError(f"{path}: depth must be 2-D, got shape {d.shape}")
    d[~np.isfinite(d)] = np.nan
    d[d <= 0] = np.nan
    return d


def _load_npy(path: Path) -> np.ndarray:
    """A 2-D numeric ``.npy``, its header checked (shape, dtype, length) before the data is read.

    Never unpickles: an object array is refused from its header.
    """
    from numpy.lib import format as npformat

    with open(path, "rb") as f:
        version = npformat.read_magic(f)
        read_header = {(1, 0): npformat.read_array_header_1_0, (2, 0): npformat.read_array_header_2_0}.get(version)
        if read_header is None:
            raise ValueError(f"unsupported .npy version {version}")
        try:
            shape, fortran, dtype = read_header(f, max_header_size=10_000)
        except ValueError:
            raise
        except Exception as e:  # noqa: BLE001 - numpy parses the header as a Python literal: SyntaxError, TokenError ...
            raise ValueError(f"corrupt .npy header ({type(e).__name__})") from None
        if dtype.hasobject or dtype.kind not in "biuf" or dtype.itemsize > 8:
            raise ValueError(f"depth must be a numeric array, got dtype {dtype}")
        if len(shape) != 2:
            raise ValueError(f"depth must be 2-D, got shape {shape}")
        limits.check_image_size(int(shape[1]), int(shape[0]), "the depth array")
        count = int(shape[0]) * int(shape[1])
        data = np.fromfile(f, dtype=dtype, count=count)
    if data.size != count:
        raise ValueError(f"holds {data.size} of its {count} values")
    return data.reshape(shape, order="F" if fortran else "C").astype(np.float32)


def _depth_text(path: Path) -> np.ndarray:
    """Rows of whitespace-separated numbers (nan/inf for invalid), size-checked as it is read."""
    limits.check_file_size(path, limits.MAX_DEPTH_TEXT_BYTES, "the depth text")
    rows: list[list[str]] = []
    with open(path, errors="replace") as f:
        for line in f:
            parts = line.split()
            if not parts:
                continue
            if rows and len(parts) != len(rows[0]):
                raise ValueError("rows of unequal length")
            rows.append(parts)
            if len(rows) > limits.MAX_IMAGE_SIDE:
                raise limits.LimitError(f"the depth text has over {limits.MAX_IMAGE_SIDE} rows")
    if not rows:
        raise ValueError("no rows")
    limits.check_image_size(len(rows[0]), len(rows), "the depth text")
    return np.array(rows, dtype=np.float32)


def read_truth(folder: Path, name: str) -> Truth | None:
    path = Path(folder) / "gt" / f"{name}.json"
    if not path.is_file():
        return None
    try:
        return Truth.from_dict(json.loads(_read_text(path)))
    except (*_PARSE_ERRORS, KeyError, AttributeError) as e:
        raise DatasetError(f"{path}: corrupt ground truth ({_first_line(e)})") from None


def read_frame(folder: Path, name: str, intrinsics: Intrinsics | None = None, index: int = 0) -> Frame:
    """One frame's files; whatever is wrong with them is a one-line ``DatasetError``.

    ``intrinsics``: the folder's (read when None); the frame's own ``NAME_calibration.json``
    wins over them."""
    folder = Path(folder)
    own = folder / f"{name}{FRAME_CALIBRATION}"
    intr = _read_intrinsics(own) if own.is_file() else intrinsics or read_calibration(folder)
    image = read_image(_image_path(folder, name))
    rects = read_rectangles(folder / f"{name}.txt")
    depth = read_depth(folder, name, image.shape[:2])
    try:
        return Frame(name=name, image=image, depth_mm=depth, intrinsics=intr, rects=rects, index=index,
                     truth=read_truth(folder, name))
    except DatasetError:
        raise
    except ValueError as e:
        raise DatasetError(f"{folder / name}: {_first_line(e)}") from None


def iter_frames(folder: Path) -> Iterator[tuple[str, Frame | DatasetError]]:
    """(name, Frame) for every frame, or (name, DatasetError) for one that can't be read."""
    folder = Path(folder)
    intr = read_calibration(folder)
    for i, name in enumerate(list_names(folder)):
        try:
            yield name, read_frame(folder, name, intr, index=i)
        except DatasetError as e:
            yield name, e


# --------------------------------------------------------------------------- writing
def write_calibration(folder: Path, intr: Intrinsics) -> None:
    Path(folder).mkdir(parents=True, exist_ok=True)
    (Path(folder) / "calibration.json").write_text(json.dumps(intr.to_dict(), indent=2) + "\n")


def write_frame(folder: Path, frame: Frame, depth_format: str = "npy", calibration: Intrinsics | None = None) -> None:
    """Write a frame in the dataset format (and its ground truth, when it has one).

    ``calibration``: the folder's intrinsics; a frame whose own differ gets ``NAME_calibration.json``.

    All or nothing: when a file cannot be written (a full disk), the frame's files written so far
    are removed before the error goes on, so the folder never holds half a frame (a cut depth
    file that only its reader would find out about).
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []

    def target(path: Path) -> Path:
        written.append(path)
        return path

    try:
        if not cv2.imwrite(str(target(folder / f"{frame.name}.png")), frame.image):
            raise DatasetError(f"{folder / frame.name}.png: could not write")
        nums = frame.rects.as_numbers()
        pairs = [f"({nums[i]}, {nums[i + 1]})" for i in range(0, len(nums), 2)]
        target(folder / f"{frame.name}.txt").write_text(" ".join(pairs) + ("\n" if pairs else ""))
        if frame.depth_mm is not None:
            write_depth(target(folder / f"{frame.name}_depth.{depth_format}"), frame.depth_mm)
        if calibration is not None and frame.intrinsics != calibration:
            own = target(folder / f"{frame.name}{FRAME_CALIBRATION}")
            own.write_text(json.dumps(frame.intrinsics.to_dict()) + "\n")
        if frame.truth is not None:
            (folder / "gt").mkdir(exist_ok=True)
            target(folder / "gt" / f"{frame.name}.json").write_text(json.dumps(frame.truth.to_dict()) + "\n")
    except (OSError, DatasetError):
        for path in written:
            path.unlink(missing_ok=True)
        raise


def write_depth(path: Path, depth_mm: np.ndarray) -> None:
    if path.suffix == ".npy":
        np.save(path, depth_mm.astype(np.float32))
    elif path.suffix == ".png":
        d = np.nan_to_num(depth_mm, nan=0.0, posinf=0.0, neginf=0.0)
        cv2.imwrite(str(path), np.clip(np.round(d), 0, 65535).astype(np.uint16))
    elif path.suffix == ".txt":
        with open(path, "w") as f:
            for row in depth_mm:
                f.write(" ".join("nan" if not np.isfinite(v) else f"{v:.1f}" for v in row) + "\n")
    else:
        raise ValueError(f"unknown depth format {path.suffix}")
