"""Chapter-5 metrics against counts made by hand on a six-frame dataset (see HAND below)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from ccs_pose.geometry import rotation_from_euler_deg
from ccs_pose.metrics import CorrespondenceTolerance, evaluate, score_frame, wrap_deg
from ccs_pose.model import CIRCLE_IDS

T0 = [0.0, 0.0, 300.0]  # robot frame: x = 300, y = z = 0, all angles 0
I3 = np.eye(3).tolist()


def _truth_px() -> dict[str, list[float]]:
    return {str(c): [100.0 + 10 * c, 200.0] for c in CIRCLE_IDS}


def _circles(ids, px=None, offsets=None, axes=(8.0, 8.0)):
    px = px or _truth_px()
    offsets = offsets or {}
    out = {}
    for c in ids:
        u, v = px[str(c)]
        du = offsets.get(c, 0.0)
        out[str(c)] = {"center": [u + du, v], "axes": list(axes if c != 10 else (40.0, 40.0)), "angle_deg": 0.0,
                       "residual": 1.0}
    return out


def hand_dataset():
    """Six frames with truth (f5 has no result line) and one result without truth (f6).

    f0 led : all 10 circles (8 centres), pose err x+2 y+1 z-1 roll+.5 pitch-1 yaw+2; circle 7 is
             10 px off its true projection (wrong, limit 3 px), circle 10 is 8 px off with
             a 40 px radius (right: limit 0.25 × 40 = 10 px)
    f1 led : circles 1 3 5 6 7 (4 centres), pose from R,t only: x err -11 mm -> gross
    f2 led : circles 2 4 (1 centre), no pose (too_few_centres), truth without circles_px
    f3 dark: nothing, no_ellipses
    f4 dark: circles 1 2 5 6 7 8 9 (7 centres); truth roll 179°, predicted -179° -> error +2°;
             circle 1 has no true projection (hidden) -> wrong
    f5 dark: no result line -> 'missing'
    """
    px = _truth_px()
    truths = {
        "f0": {"R": I3, "t_mm": T0, "condition": "led", "circles_px": px},
        "f1": {"R": I3, "t_mm": T0, "condition": "led", "circles_px": px},
        "f2": {"R": I3, "t_mm": T0, "condition": "led"},
        "f3": {"R": I3, "t_mm": T0, "condition": "dark"},
        "f4": {"R": rotation_from_euler_deg(0, 0, 179).tolist(), "t_mm": T0, "condition": "dark",
               "circles_px": {**px, "1": None}},
        "f5": {"R": I3, "t_mm": T0, "condition": "dark"},
    }
    results = [
        {"frame": "f0", "status": "ok", "method": "thesis", "circles": _circles(CIRCLE_IDS, offsets={7: 10.0, 10: 8.0}),
         "n_points": 8, "robot": {"x": 302, "y": 1, "z": -1, "roll": 0.5, "pitch": -1, "yaw": 2}},
        {"frame": "f1", "status": "ok", "method": "thesis", "circles": _circles([1, 3, 5, 6, 7]), "n_points": 4,
         "pose": {"R": I3, "t_mm": [0.0, 0.0, 289.0]}},
        {"frame": "f2", "status": "no_pose", "failure": "too_few_centres", "method": "thesis",
         "circles": _circles([2, 4]), "n_points": 1},
        {"frame": "f3", "status": "no_pose", "failure": "no_ellipses", "method": "thesis", "circles": {},
         "n_points": 0},
        {"frame": "f4", "status": "ok", "method": "thesis", "circles": _circles([1, 2, 5, 6, 7, 8, 9]), "n_points": 7,
         "robot": {"x": 300, "y": 0, "z": 0, "roll": -179, "pitch": 0, "yaw": 0}},
        {"frame": "f6", "status": "ok", "method": "thesis", "circles": {}, "n_points": 0,
         "robot": {"x": 0, "y": 0, "z": 0, "roll": 0, "pitch": 0, "yaw": 0}},
    ]
    return results, truths


@pytest.fixture
def ev():
    results, truths = hand_dataset()
    return evaluate(results, truths, subsets={"LED": ["led"]})


def test_metrics_centres_histogram_and_shares(ev):
    g = ev.overall
    assert g.n_frames == 6  # f6 has no truth: not scored
    assert ev.unscored == ("f6",)
    assert g.centres_hist == (2, 1, 0, 0, 1, 0, 0, 1, 1)  # 8, 4, 1, 0, 7, missing -> 0
    assert g.share_at_least(4) == pytest.approx(3 / 6)
    assert g.share_at_least(6) == pytest.approx(2 / 6)
    assert g.share_at_least(8) == pytest.approx(1 / 6)


def test_metrics_per_circle_rate_mean_std(ev):
    g = ev.overall
    counts = {1: 3, 2: 3, 3: 2, 4: 2, 5: 3, 6: 3, 7: 3, 8: 2, 9: 2, 10: 1}
    assert g.circle_detected == counts
    rates = np.array([counts[c] / 6 for c in CIRCLE_IDS])
    assert g.circle_rate_mean == pytest.approx(0.4)
    # by hand: deviations 0.1 (x5), -1/15 (x4), -7/30 (x1); variance = 0.12222/10
    assert g.circle_rate_std == pytest.approx(math.sqrt((5 * 0.01 + 4 / 225 + 49 / 900) / 10))
    assert g.circle_rate_std == pytest.approx(rates.std())


def test_metrics_wrong_correspondences_with_tolerance(ev):
    g = ev.overall
    f0, f1, f4 = (ev.frames[i] for i in (0, 1, 4))
    assert f0.wrong == (7,)  # 10 px > 3 px; circle 10's 8 px is inside 0.25 × 40 px
    assert f1.wrong == ()
    assert f4.wrong == (1,)  # hidden in truth
    assert ev.frames[2].wrong is None  # no circles_px
    assert g.n_with_circle_truth == 3
    assert g.frames_wrong == 2 and g.share_wrong == pytest.approx(2 / 3)
    assert g.circle_correct[7] == 2 and g.circle_correct[1] == 2 and g.circle_correct[10] == 1
    strict = score_frame(hand_dataset()[0][0], hand_dataset()[1]["f0"],
                         tolerance=CorrespondenceTolerance(px=3.0, radius_fraction=0.1))
    assert strict.wrong == (7, 10)


def test_metrics_pose_errors_mean_std_rms(ev):
    g = ev.overall
    assert g.n_pose == 3
    m = g.pose_min  # >= 6 centres: f0 (8) and f4 (7); f1 (4) excluded
    assert m.n == 2
    assert (m.axes["x"].mean, m.axes["x"].std, m.axes["x"].rms) == pytest.approx((1.0, 1.0, math.sqrt(2)))
    assert m.axes["roll"].mean == pytest.approx(1.25)  # 0.5 and the wrapped +2
    assert m.axes["roll"].std == pytest.approx(0.75)
    assert m.axes["roll"].rms == pytest.approx(math.sqrt((0.25 + 4) / 2))
    assert m.axes["yaw"].mean == pytest.approx(1.0)
    a = g.pose_all
    assert a.n == 3
    assert a.axes["x"].mean == pytest.approx(-3.0)
    assert a.axes["x"].std == pytest.approx(math.sqrt(98 / 3))
    assert a.axes["x"].rms == pytest.approx(math.sqrt(125 / 3))
    for st in a.axes.values():  # population statistics: rms² = mean² + std²
        assert st.rms ** 2 == pytest.approx(st.mean ** 2 + st.std ** 2)


def test_metrics_gross_failures_and_failure_codes(ev):
    g = ev.overall
    assert [s.gross for s in ev.frames] == [False, True, False, False, False, False]
    assert g.n_gross == 1
    assert g.share_gross_of_poses == pytest.approx(1 / 3)
    assert g.share_gross_of_frames == pytest.approx(1 / 6)
    assert g.failures == {"missing": 1, "no_ellipses": 1, "too_few_centres": 1}
    assert g.n_untrusted == 0


def test_metrics_angle_wrapping():
    assert wrap_deg(-358.0) == pytest.approx(2.0)
    assert wrap_deg(180.0) == 180.0 and wrap_deg(-180.0) == 180.0
    assert wrap_deg(190.0) == pytest.approx(-170.0)
    assert wrap_deg(540.0) == pytest.approx(180.0)
    assert wrap_deg(-0.5) == pytest.approx(-0.5)


def test_metrics_split_by_condition_and_led_subset(ev):
    led, dark = ev.conditions["led"], ev.conditions["dark"]
    assert (led.n_frames, dark.n_frames) == (3, 3)
    assert led.centres_hist == (0, 1, 0, 0, 1, 0, 0, 0, 1)
    assert led.share_at_least(4) == pytest.approx(2 / 3)
    assert dark.share_at_least(4) == pytest.approx(1 / 3)
    assert (led.n_pose, dark.n_pose, led.n_gross, dark.n_gross) == (2, 1, 1, 0)
    assert ev.subsets["LED"].centres_hist == led.centres_hist
    assert ev.subset_conditions == {"LED": ("led",)}


def test_metrics_untrusted_counted_as_honest():
    truths = {"a": {"R": I3, "t_mm": T0, "condition": "x"}}
    results = [{"frame": "a", "status": "no_pose", "failure": "untrusted", "circles": _circles([1, 2, 5, 6]),
                "n_points": 4}]
    g = evaluate(results, truths).overall
    assert g.n_untrusted == 1 and g.n_pose == 0 and g.n_gross == 0


def test_metrics_json_has_no_nan_and_round_trips(ev):
    text = json.dumps(ev.to_json(), allow_nan=False)
    back = json.loads(text)
    assert back["all"]["centres_hist"] == [2, 1, 0, 0, 1, 0, 0, 1, 1]
    assert back["subsets"]["LED"]["conditions"] == ["led"]
    assert back["conditions"]["dark"]["pose_min_centres"]["x"]["n"] == 1


def test_metrics_duplicate_result_rejected():
    results, truths = hand_dataset()
    with pytest.raises(ValueError, match="more than one result"):
        evaluate(results + [results[0]], truths)


def _write_dataset(tmp_path):
    results, truths = hand_dataset()
    (tmp_path / "ds" / "gt").mkdir(parents=True)
    for name, t in truths.items():
        (tmp_path / "ds" / "gt" / f"{name}.json").write_text(json.dumps(t))
    res = tmp_path / "results.jsonl"
    res.write_text("".join(json.dumps(r) + "\n" for r in results))
    return tmp_path / "ds", res


def test_eval_cli_reads_results_and_writes_json_png_rrd(tmp_path):
    from ccs_viz.cli import cli

    ds, res = _write_dataset(tmp_path)
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["eval", str(ds), "--results", str(res), "--json", str(tmp_path / "s.json"),
                                 "--out", str(out), "--led", "led"])
    assert r.exit_code == 0, r.output
    assert ">= 4 centres" in r.output and "50.0%" in r.output  # 3 of 6
    summary = json.loads((tmp_path / "s.json").read_text())
    ev = summary["evaluations"][0]
    assert ev["all"]["share_ge4"] == pytest.approx(0.5)
    assert ev["subsets"]["LED"]["share_ge4"] == pytest.approx(2 / 3)
    for png in ("centres_hist.png", "circle_rates.png", "pose_errors.png"):
        assert (out / png).stat().st_size > 1000
    from rerun.chunk import RrdReader

    entities = {c.entity_path for c in RrdReader(str(out / "eval.rrd")).stream()}
    for e in ("/eval/table", "/eval/thesis/group/all/centres_hist", "/eval/thesis/group/LED/circle_rate",
              "/eval/thesis/group/dark/centres_hist", "/eval/thesis/frame/error/roll", "/eval/thesis/frame/n_centres",
              "/plots/centres_hist"):
        assert e in entities, e


def test_eval_cli_bad_results_line_is_one_line_error(tmp_path):
    from ccs_viz.cli import cli

    ds, res = _write_dataset(tmp_path)
    res.write_text('{"frame": "f0", "status": "ok"}\nnot json\n')
    r = CliRunner().invoke(cli, ["eval", str(ds), "--results", str(res)])
    assert r.exit_code != 0
    assert "line 2" in str(r.exception) or "line 2" in r.output


def test_eval_cli_detected_only_drops_frames_without_rectangles(tmp_path):
    """The thesis scored only frames the detector found: f3's empty rectangle file drops it."""
    from ccs_viz.cli import cli

    ds, res = _write_dataset(tmp_path)
    for name in ("f0", "f1", "f2", "f4", "f5"):
        (ds / f"{name}.txt").write_text("(408, 325) (475, 390) (381, 416) (481, 458)\n")
    (ds / "f3.txt").write_text("")
    r = CliRunner().invoke(cli, ["eval", str(ds), "--results", str(res), "--detected-only",
                                 "--json", str(tmp_path / "s.json")])
    assert r.exit_code == 0, r.output
    g = json.loads((tmp_path / "s.json").read_text())["evaluations"][0]["all"]
    assert g["n_frames"] == 5
    assert g["centres_hist"] == [1, 1, 0, 0, 1, 0, 0, 1, 1]  # f3's 0 gone, f5 (missing) stays
    assert g["share_ge4"] == pytest.approx(3 / 5)


def test_metrics_ellipse_centre_also_accepted_as_truth():
    """Under perspective the fitted centre sits at the image ellipse's centre, not the projected one."""
    px = _truth_px()
    ell = {k: [u + 5.0, v] for k, (u, v) in px.items()}  # 5 px away from the projection
    res = {"frame": "a", "status": "no_pose", "circles": _circles([5], offsets={5: 5.0}), "n_points": 1}
    only_proj = score_frame(res, {"R": I3, "t_mm": T0, "circles_px": px})
    both = score_frame(res, {"R": I3, "t_mm": T0, "circles_px": px, "ellipse_centres_px": ell})
    assert only_proj.wrong == (5,) and both.wrong == ()


@pytest.fixture(scope="module")
def led3(tmp_path_factory):
    """Three simulated frames in LED light, for the eval command's options."""
    from ccs_viz.cli import cli

    ds = tmp_path_factory.mktemp("led3") / "sim"
    r = CliRunner().invoke(cli, ["simulate", str(ds), "--frames", "3", "--seed", "5", "--conditions", "led",
                                 "--quiet"])
    assert r.exit_code == 0, r.output
    return ds


def test_eval_cli_upper_only_runs_the_one_rectangle_case(led3, tmp_path):
    """--upper-only drops every lower box first: the thesis's method then sees no DC circle."""
    from ccs_viz.cli import cli

    ds = led3
    summaries = {}
    for flag in ((), ("--upper-only",)):
        out = tmp_path / f"s{len(flag)}.json"
        r = CliRunner().invoke(cli, ["eval", str(ds), "--method", "thesis", "--quiet", "--json", str(out), *flag])
        assert r.exit_code == 0, r.output
        summaries[flag] = json.loads(out.read_text())["evaluations"][0]["all"]
    both, one = summaries[()], summaries[("--upper-only",)]
    assert both["n_frames"] == one["n_frames"] == 3
    assert sum(both["circle_detected"][str(c)] for c in (1, 2)) > 0
    assert all(one["circle_detected"][str(c)] == 0 for c in (1, 2, 3, 4))
    r = CliRunner().invoke(cli, ["eval", str(ds), "--results", str(out), "--upper-only"])
    assert r.exit_code != 0 and "--upper-only" in str(r.exception)


def test_eval_cli_no_depth_runs_a_camera_without_depth(led3, tmp_path):
    """--no-depth drops every frame's depth: the thesis's method (expected sizes from the depth)
    returns no pose; the robust method still does, its distance from the circles' sizes."""
    from ccs_viz.cli import cli

    out = tmp_path / "nd.json"
    r = CliRunner().invoke(cli, ["eval", str(led3), "--compare-methods", "--no-depth", "--quiet", "--json", str(out)])
    assert r.exit_code == 0, r.output
    thesis, robust = (e["all"] for e in json.loads(out.read_text())["evaluations"])
    assert thesis["n_pose"] == 0 and thesis["failures"] == {"no_depth": 3}
    assert robust["n_pose"] >= 2 and robust["n_gross"] == 0
