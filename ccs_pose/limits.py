"""Size caps for everything read from a file, in one place, checked before anything is allocated.

A debugging tool opens files strangers attach to bug reports: a 60-byte PNG can claim
60000×60000 pixels (10 GB decoded), a depth text file a million rows, an ``.npy`` header any
shape, an ``.rrd`` message any length. Every reader asks these functions first, from the
file's size or its header, and refuses with a one-line ``LimitError`` (a ``ValueError``, so
the readers' existing one-line error paths carry it) instead of letting the input choose
how much memory to take.

The caps are far above any camera this project reads (a 4K ZED 2i frame is 2208×1242, the
largest RealSense colour stream 1920×1080) and far below what would hurt a robot computer.
"""

from __future__ import annotations

import struct
from pathlib import Path

MAX_IMAGE_SIDE = 16384
"""Pixels along one side of any image or depth map (OpenCV's own cap is 2^30 pixels in all)."""

MAX_IMAGE_PIXELS = 50_000_000
"""Pixels of one image or depth map: 8K video is 33 M; 50 M BGR is 150 MB decoded."""

MAX_IMAGE_FILE_BYTES = 512 << 20
"""An encoded image file (a 50 M-pixel 16-bit PNG, uncompressed, is 100 MB)."""

MAX_TEXT_BYTES = 1 << 20
"""A rectangle file, a calibration, a --params file, a ground-truth file: a few hundred bytes in practice."""

MAX_DEPTH_TEXT_BYTES = 256 << 20
"""A depth map as text: 4K at "1234.5 " per value is 58 MB."""

MAX_NPY_BYTES = MAX_IMAGE_PIXELS * 8
"""An ``.npy`` depth map's data: the pixel cap at float64."""

MAX_MODEL_BYTES = 512 << 20
"""An ONNX detector: YOLOv8x is 260 MB in float32."""

MAX_MODEL_MEMORY_BYTES = 4 << 30
"""Address space a model may take to load and run one inference (``detector_vet``): YOLOv8x at
640×640 needs about 1.5 GB of it, Python and onnxruntime's libraries another 1 GB."""

MAX_RRD_MESSAGE_BYTES = 1 << 30
"""One message (a chunk) of an ``.rrd``: a frame of raw inputs is about 5 MB, a batch of them some tens."""

MAX_RECORDED_FRAMES = 10_000_000
"""Frame sequence numbers a recording may use: 92 hours at 30 frames/s."""

MAX_PARSED_NUMBERS = 64
"""Numbers a rectangle file may hold (it needs 0, 4 or 8)."""


class LimitError(ValueError):
    """An input is larger than ccs-viz reads; the message names the cap."""


def check_file_size(path: Path, cap: int, what: str) -> int:
    """The file's size in bytes, or ``LimitError`` when it exceeds ``cap``."""
    size = Path(path).stat().st_size
    if size > cap:
        raise LimitError(f"{what} is {_mb(size)}, over the {_mb(cap)} ccs-viz reads")
    return size


def check_image_size(width: int, height: int, what: str = "image") -> None:
    """Refuse an image whose declared size exceeds the caps (or is not positive)."""
    if width <= 0 or height <= 0:
        raise LimitError(f"{what} declares {width}×{height} pixels")
    if width > MAX_IMAGE_SIDE or height > MAX_IMAGE_SIDE or width * height > MAX_IMAGE_PIXELS:
        raise LimitError(f"{what} declares {width}×{height} pixels, over the {MAX_IMAGE_SIDE}-pixel side / "
                         f"{MAX_IMAGE_PIXELS // 1_000_000} M-pixel cap")


def check_frame_seq(seq: int, what: str = "recording") -> None:
    if not 0 <= seq < MAX_RECORDED_FRAMES:
        raise LimitError(f"{what} numbers a frame {seq}, outside 0..{MAX_RECORDED_FRAMES - 1}")


def image_header_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) an encoded image's header declares: PNG, JPEG, BMP, TIFF; None if unknown.

    Read from the first bytes only, before any decoder runs. A format not recognised here
    still meets OpenCV's own cap (2^30 pixels), and its file-size cap.
    """
    if data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) >= 24:
        return struct.unpack(">II", data[16:24])
    if data[:2] == b"BM" and len(data) >= 26:
        w, h = struct.unpack("<ii", data[18:26])
        return abs(w), abs(h)
    if data[:2] == b"\xff\xd8":
        return _jpeg_size(data)
    if data[:4] in (b"II*\x00", b"MM\x00*"):
        return _tiff_size(data)
    return None


def _jpeg_size(data: bytes) -> tuple[int, int] | None:
    """The size in the first start-of-frame marker (SOF0..SOF15 except DHT, JPG, DAC)."""
    i, n = 2, len(data)
    while i + 4 <= n:
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:  # no length
            i += 2
            continue
        length = struct.unpack(">H", data[i + 2:i + 4])[0]
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            if i + 9 > n:
                return None
            h, w = struct.unpack(">HH", data[i + 5:i + 9])
            return w, h
        if length < 2:
            return None
        i += 2 + length
    return None


def _tiff_size(data: bytes) -> tuple[int, int] | None:
    """ImageWidth (256) and ImageLength (257) from the first IFD."""
    end = "<" if data[:2] == b"II" else ">"
    try:
        (ifd,) = struct.unpack(end + "I", data[4:8])
        (count,) = struct.unpack(end + "H", data[ifd:ifd + 2])
        size: dict[int, int] = {}
        for k in range(min(count, 512)):
            e = ifd + 2 + 12 * k
            tag, typ = struct.unpack(end + "HH", data[e:e + 4])
            if tag in (256, 257):
                fmt = "H" if typ == 3 else "I"
                size[tag] = struct.unpack(end + fmt, data[e + 8:e + 8 + struct.calcsize(fmt)])[0]
        return (size[256], size[257]) if len(size) == 2 else None
    except (struct.error, KeyError):
        return None


def check_encoded_image(data: bytes, what: str) -> None:
    """Refuse an encoded image whose header declares more pixels than the caps."""
    size = image_header_size(data)
    if size is not None:
        check_image_size(size[0], size[1], what)


def _mb(n: int) -> str:
    return f"{n / (1 << 20):.1f} MB" if n >= 1 << 20 else f"{n} bytes"
