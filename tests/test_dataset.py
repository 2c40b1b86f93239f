"""Dataset folders: every encoding of docs/data-format.md reads back as the same frame; bad files: one-line errors."""

import json

import numpy as np
import pytest

from ccs_pose.dataset import DatasetError, iter_frames, read_frame, write_calibration, write_frame
from ccs_pose.frame import Intrinsics, Rectangles

from drawing import draw_socket


@pytest.fixture
def folder(tmp_path):
    write_calibration(tmp_path, draw_socket().intrinsics)
    return tmp_path


@pytest.mark.parametrize("fmt", ["npy", "png", "txt"])
def test_dataset_depth_encodings_round_trip(folder, fmt):
    f = draw_socket(name="0001")
    depth = f.depth_mm.copy()
    depth[100:120, 200:260] = np.nan
    import dataclasses
    write_frame(folder, dataclasses.replace(f, depth_mm=depth), depth_format=fmt)
    g = read_frame(folder, "0001")
    assert np.array_equal(g.image, f.image)
    assert g.rects == f.rects
    assert np.isnan(g.depth_mm[110, 230]) and g.depth_mm.dtype == np.float32
    valid = np.isfinite(depth)
    tol = {"npy": 0, "png": 0.5, "txt": 0.05}[fmt]
    assert np.nanmax(np.abs(g.depth_mm[valid] - depth[valid])) <= tol


@pytest.mark.parametrize("text,upper,lower", [
    ("(408, 325) (475, 390) (381, 416) (481, 458)", [408, 325, 475, 390], [381, 416, 481, 458]),
    ("[408,325],[475,390]\n[381,416],[481,458]", [408, 325, 475, 390], [381, 416, 481, 458]),
    ("408 325 475 390", [408, 325, 475, 390], None),
    ("", None, None),
])
def test_dataset_rectangle_spellings(folder, text, upper, lower):
    write_frame(folder, draw_socket(name="a"))
    (folder / "a.txt").write_text(text)
    r = read_frame(folder, "a").rects
    assert (r.upper.as_list() if r.upper else None) == upper
    assert (r.lower.as_list() if r.lower else None) == lower


def test_dataset_depth_txt_with_nan_and_inf(folder):
    write_frame(folder, draw_socket(name="a"))
    (folder / "a_depth.npy").unlink()
    rows = ["nan inf -inf 300.5 " + " ".join(["301"] * 1276)] + [" ".join(["300"] * 1280)] * 719
    (folder / "a_depth.txt").write_text("\n".join(rows))
    d = read_frame(folder, "a").depth_mm
    assert np.isnan(d[0, :3]).all() and d[0, 3] == 300.5 and d[5, 5] == 300


def test_dataset_calibration_list_form(tmp_path):
    (tmp_path / "calibration.json").write_text(json.dumps([700, 701, 640, 360, 0.1, 0, 0, 0, 0]))
    f = draw_socket(name="a")
    write_frame(tmp_path, f)
    assert read_frame(tmp_path, "a").intrinsics == Intrinsics(700, 701, 640, 360, (0.1, 0, 0, 0, 0))


@pytest.mark.parametrize("damage,words", [
    (lambda d: (d / "a.png").write_bytes(b"\x89PNG broken"), "not a readable image"),
    (lambda d: (d / "a_depth.npy").write_bytes(b"nope"), "corrupt depth"),
    (lambda d: (d / "a.txt").unlink(), "rectangle file missing"),
    (lambda d: (d / "a.txt").write_text("1 2 3"), "0, 4 or 8 numbers"),
])
def test_dataset_bad_files_are_one_line_errors(folder, damage, words):
    write_frame(folder, draw_socket(name="a"))
    write_frame(folder, draw_socket(name="b"))
    damage(folder)
    items = dict(iter_frames(folder))
    assert isinstance(items["a"], DatasetError) and words in str(items["a"]) and "\n" not in str(items["a"])
    assert not isinstance(items["b"], DatasetError), "the next frame still reads"


def test_a_folder_without_depth_files_runs_without_depth(folder, tmp_path):
    """A photograph from a camera without depth: no depth file means no depth, and `ccs-viz run` finds the pose
    (of a socket seen tilted by 15°: face-on, the perspective that fixes the tilt is too weak for the
    centres' σ, and without depth such a pose is untrusted, ``trust``)."""
    from click.testing import CliRunner

    from ccs_viz.cli import cli

    for name in ("a", "b"):
        write_frame(folder, draw_socket(rx=15.0, name=name))
        (folder / f"{name}_depth.npy").unlink()
    assert read_frame(folder, "a").depth_mm is None
    out = tmp_path / "res.jsonl"
    r = CliRunner().invoke(cli, ["run", str(folder), "--out", str(out), "--quiet"])
    assert r.exit_code == 0, r.output
    lines = [json.loads(x) for x in out.read_text().splitlines()]
    assert len(lines) == 2 and not any(x.get("error") for x in lines)
    assert all(x["status"] == "ok" and x["n_points"] >= 6 and x["pose"] for x in lines), lines[0]


def test_dataset_empty_rectangles_mean_nothing_detected(folder):
    f = draw_socket(name="a", rects="none")
    write_frame(folder, f)
    assert read_frame(folder, "a").rects == Rectangles()


def test_a_frame_that_cannot_be_written_leaves_no_part_of_itself(folder, monkeypatch):
    """A full disk while writing the depth: the frame's image and rectangles go too, the frames before stay."""
    import errno

    import ccs_pose.dataset as D

    write_frame(folder, draw_socket(name="a"))

    def full(path, depth):
        path.write_bytes(b"\x93NUMPY cut")  # what a full disk leaves of the file
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(D, "write_depth", full)
    with pytest.raises(OSError):
        write_frame(folder, draw_socket(name="b"))
    assert sorted(p.name for p in folder.iterdir()) == ["a.png", "a.txt", "a_depth.npy", "calibration.json"]
    assert [name for name, _ in iter_frames(folder)] == ["a"]
