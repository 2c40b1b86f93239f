"""The writer's direct component batches log exactly what Rerun's archetypes would."""

from __future__ import annotations

import numpy as np
import pytest

rr = pytest.importorskip("rerun")

from ccs_viz.recording import log  # noqa: E402
from ccs_viz.recording.components import clear, fixed, part, parts  # noqa: E402


def _as_dict(batches) -> dict[str, object]:
    out = {}
    for b in batches:
        d = b.component_descriptor()
        out[(str(d), d.component_type, d.archetype)] = b.as_arrow_array()
    return out


def assert_same(ours, archetype) -> None:
    a, b = _as_dict(ours), _as_dict(archetype.as_component_batches())
    assert a.keys() == b.keys()
    for k in a:
        assert a[k].type == b[k].type, k
        assert a[k].equals(b[k]), k


RNG = np.random.default_rng(7)
PTS = RNG.uniform(0, 600, (9, 2))


def test_points_lines_and_boxes_log_what_the_archetypes_log():
    labels = [f"c{k}" for k in range(9)]
    assert_same([*parts(rr.Points2D, positions=PTS, labels=labels), *fixed(rr.Points2D, colors=log.CENTRE, radii=1.5,
                                                                        show_labels=False)],
                rr.Points2D(PTS, labels=labels, colors=log.CENTRE, radii=1.5, show_labels=False))
    kinds = RNG.integers(0, 3, 9)
    assert_same([*parts(rr.Points2D, positions=PTS.astype(np.float32), colors=log.DEPTH_SAMPLE_COLORS[kinds]),
                 *fixed(rr.Points2D, radii=1.0)],
                rr.Points2D(PTS.astype(np.float32), colors=log.DEPTH_SAMPLE_COLORS[kinds], radii=1.0))
    strips = log.ellipse_polylines(PTS[:3], np.array([[30.0, 20.0]] * 3), np.array([0.0, 10.0, 80.0]))
    colors = [(255, 160, 0), log.UNCLASSIFIED, (70, 150, 255)]  # RGB and RGBA mixed, as the accepted fits
    assert_same([*parts(rr.LineStrips2D, strips=log.strips2d(strips), labels=["1", "", "3"],
                        colors=log._colors(colors)), *fixed(rr.LineStrips2D, radii=1.0, show_labels=True)],
                rr.LineStrips2D(list(strips), labels=["1", "", "3"], colors=colors, radii=1.0, show_labels=True))
    mins, sizes = PTS[:2], np.array([[40.0, 30.0], [12.0, 50.0]])
    assert_same([*parts(rr.Boxes2D, centers=mins + sizes / 2, half_sizes=sizes / 2),
                 *fixed(rr.Boxes2D, labels=("upper", "lower"), colors=(log.RECT_COLORS["upper"],
                                                                       log.RECT_COLORS["lower"]), show_labels=False)],
                rr.Boxes2D(mins=mins, sizes=sizes, labels=["upper", "lower"],
                           colors=[log.RECT_COLORS["upper"], log.RECT_COLORS["lower"]], show_labels=False))
    pts3 = RNG.uniform(-1, 1, (50, 3)).astype(np.float32)
    cols = RNG.integers(0, 255, (50, 3)).astype(np.uint8)
    assert_same([*parts(rr.Points3D, positions=pts3, colors=cols), *fixed(rr.Points3D, radii=0.0018)],
                rr.Points3D(pts3, colors=cols, radii=0.0018))


def test_images_poses_texts_and_clears_log_what_the_archetypes_log():
    img = RNG.integers(0, 255, (37, 53), dtype=np.uint8)
    assert_same(log.gray_image(img), rr.Image(img, color_model="L"))
    depth = RNG.integers(0, 60000, (9, 16), dtype=np.uint16)
    assert_same(log.depth_image_u16(depth, 1000.0), rr.DepthImage(depth, meter=1000.0))
    R = np.linalg.qr(RNG.normal(size=(3, 3)))[0]
    assert_same([*log.pose_parts([10.0, -5.0, 400.0], R), *fixed(rr.TransformAxes3D, axis_length=0.03)],
                _both(log.pose_transform([10.0, -5.0, 400.0], R), rr.TransformAxes3D(axis_length=0.03)))
    K = np.array([[700.0, 0, 640.5], [0, 710.0, 360.25], [0, 0, 1]])
    assert_same(log._pinhole(tuple(K.T.ravel().tolist()), 1280, 720),
                rr.Pinhole(image_from_camera=K, resolution=[1280, 720], image_plane_distance=0.05))
    assert_same(log.scalar(np.float32(2.5)), rr.Scalars(2.5))
    assert_same(log.text_document("{\n \"a\": 1\n}"), rr.TextDocument("{\n \"a\": 1\n}", media_type=rr.MediaType.TEXT))
    assert_same(parts(rr.TextLog, text="f: ok", level=rr.TextLogLevel.WARN),
                rr.TextLog("f: ok", level=rr.TextLogLevel.WARN))
    assert_same(clear(True), rr.Clear(recursive=True))
    assert_same([part(rr.Points2D, "positions", np.zeros((0, 2), np.float32))], rr.Points2D(np.zeros((0, 2))))


class _both:
    """Two archetypes logged in one call, as one list of batches."""

    def __init__(self, *archetypes) -> None:
        self.archetypes = archetypes

    def as_component_batches(self):
        return [b for a in self.archetypes for b in a.as_component_batches()]


class _Rec:
    """Keeps what one ``rec.log`` call was given."""

    def log(self, path, batches) -> None:
        self.path, self.batches = path, batches


def test_detector_boxes_log_what_the_archetype_logs_with_none_one_or_both():
    from ccs_pose.frame import Rect, Rectangles

    for rects in (Rectangles(None, None), Rectangles(Rect(10, 20, 50, 61), None), Rectangles(None, Rect(1, 2, 30, 40)),
                  Rectangles(Rect(10, 20, 50, 61), Rect(12, 70, 48, 99))):
        rec = _Rec()
        log.log_rects(rec, rects)
        boxes = [(n, r) for n, r in (("upper", rects.upper), ("lower", rects.lower)) if r is not None]
        assert_same(rec.batches, rr.Boxes2D(mins=[(r.x1, r.y1) for _, r in boxes],
                                            sizes=[(r.width, r.height) for _, r in boxes], labels=[n for n, _ in boxes],
                                            colors=[log.RECT_COLORS[n] for n, _ in boxes], show_labels=False))
