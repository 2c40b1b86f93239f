"""Dataset folders in the thesis's file format (docs/data-format.md).

DATASET/
  calibration.json            dict {fx, fy, cx, cy, dist} or list [fx, fy, cx, cy, k1, k2, p1, p2, k3]
  NAME.png | NAME.jpg         left image, BGR
  NAME.txt                    rectangles: 0, 4 (upper) or 8 (upper, lower) integers, any separators
  NAME_depth.{txt,npy,png}    optional depth in mm (txt: nan/inf invalid; npy: NaN invalid; png: uint16,
                              0 invalid); none means a camera without depth (a photograph)
  gt/NAME.json                optional ground truth

Reading a frame raises ``DatasetError`` with a one-line message for a missing or corrupt
file; batch runs turn that into the frame's ``error`` result and go on.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from .frame import Frame, Intrinsics, Rectangles, Truth, parse_numbers

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
DEPTH_SUFFIXES = ("_depth.npy", "_depth.png", "_depth.txt")


class DatasetError(ValueError):
    """A dataset file is missing or unreadable; the message is one line."""


def read_calibration(folder: Path) -> Intrinsics:
    path = Path(folder) / "calibration.json"
    if not path.is_file():
        raise DatasetError(f"{path}: calibration file missing")
    try:
        return Intrinsics.from_json(json.loads(path.read_text()))
    except (json.JSONDecodeError, ValueError, TypeError) as e:
        raise DatasetError(f"{path}: {str(e).splitlines()[0]}") from None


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
    data = np.fromfile(str(path), dtype=np.uint8) if path.is_file() else np.zeros(0, np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
    if img is None:
        raise DatasetError(f"{path}: not a readable image")
    return img


def read_rectangles(path: Path) -> Rectangles:
    if not path.is_file():
        raise DatasetError(f"{path}: rectangle file missing")
    try:
        return Rectangles.from_numbers(parse_numbers(path.read_text(errors="replace")))
    except ValueError as e:
        raise DatasetError(f"{path}: {e}") from None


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
            d = np.load(path, allow_pickle=False).astype(np.float32)
        elif path.suffix == ".png":
            raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if raw is None or raw.ndim != 2:
                raise ValueError("not a single-channel 16-bit PNG")
            d = raw.astype(np.float32)
            d[raw == 0] = np.nan
        else:
            rows = [line.split() for line in path.read_text().splitlines() if line.strip()]
            if not rows or len({len(r) for r in rows}) != 1:
                raise ValueError("rows of unequal length")
            d = np.array(rows, dtype=np.float32)
    except (ValueError, OSError, EOFError) as e:
        why = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise DatasetError(f"{path}: corrupt depth ({why})") from None
    if d.ndim != 2:
        raise DatasetError(f"{path}: depth must be 2-D, got shape {d.shape}")
    d[~np.isfinite(d)] = np.nan
    d[d <= 0] = np.nan
    return d


def read_truth(folder: Path, name: str) -> Truth | None:
    path = Path(folder) / "gt" / f"{name}.json"
    if not path.is_file():
        return None
    try:
        return Truth.from_dict(json.loads(path.read_text()))
    except (json.JSONDecodeError, KeyError, ValueError, TypeError) as e:
        raise DatasetError(f"{path}: corrupt ground truth ({e})") from None


def read_frame(folder: Path, name: str, intrinsics: Intrinsics | None = None, index: int = 0) -> Frame:
    folder = Path(folder)
    intr = intrinsics or read_calibration(folder)
    image = read_image(_image_path(folder, name))
    rects = read_rectangles(folder / f"{name}.txt")
    depth = read_depth(folder, name, image.shape[:2])
    return Frame(name=name, image=image, depth_mm=depth, intrinsics=intr, rects=rects, index=index,
                 truth=read_truth(folder, name))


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


def write_frame(folder: Path, frame: Frame, depth_format: str = "npy") -> None:
    """Write a frame in the dataset format (and its ground truth, when it has one).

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
