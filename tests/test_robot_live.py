"""The robot beside a live session: the simulated arm drawn in the recording, the real arm's
SDK absent or unreachable (127.0.0.1 only), and the socket in the base frame from ``run``."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from ccs_pose.robot import files
from ccs_pose.robot.cell import Cell
from ccs_pose.robot.transforms import inv
from ccs_pose.sim import SimSource
from ccs_pose.source_protocol import SourceError
from ccs_viz.cli import cli
from ccs_viz.sources.robot import SimRobot, XArmRobot, open_robot


def _entities(path: Path) -> tuple[dict[str, set], dict[str, list]]:
    """robot/ entities of a recording: their components, and the values of their scalar series."""
    from rerun.chunk import RrdReader

    comps: dict[str, set] = {}
    values: dict[str, list] = {}
    for chunk in RrdReader(str(path)).stream():
        if chunk.entity_path.startswith("/robot"):
            rb = chunk.to_record_batch()
            comps.setdefault(chunk.entity_path, set()).update(n for n in rb.schema.names if ":" in n)
            if "Scalars:scalars" in rb.schema.names:
                values.setdefault(chunk.entity_path, []).extend(
                    v[0] for v in rb.column("Scalars:scalars").to_pylist() if v)
    return comps, values


def test_the_arm_is_drawn_in_the_live_recording(tmp_path: Path):
    out = tmp_path / "s.rrd"
    he = Cell.for_seed(0).hand_eye
    files.write_hand_eye(tmp_path / "he.json", he[:3, :3], he[:3, 3] + [0.5, 0.0, 0.0], sigma_mm=0.4)
    r = CliRunner().invoke(cli, ["live", "--frames", "4", "--save", str(out), "--hand-eye", str(tmp_path / "he.json")],
                           catch_exceptions=False)
    assert r.exit_code == 0, r.output
    ents, series = _entities(out)
    for path in ("/robot/arm/links", "/robot/tcp", "/robot/tcp/camera", "/robot/socket", "/robot/pre_insertion",
                 "/robot/series/joints_deg/j1", "/robot/socket_truth"):
        assert path in ents, sorted(ents)
    assert "Capsules3D:lengths" in ents["/robot/arm/links"] and "Pinhole:image_from_camera" in ents["/robot/tcp/camera"]
    xs = np.array(series["/robot/series/socket_base_mm/x"])
    true_x = Cell.for_seed(0).socket_in_base[0, 3]
    assert len(xs) >= 3 and np.all(np.abs(xs - true_x) < 5.0)  # the socket stands where the cell put it
    assert '"calibrated"' in _texts(out, "/robot/status")[-1] and '"base"' in "".join(_texts(out, "/robot/status"))


def _texts(path: Path, entity: str) -> list[str]:
    from rerun.chunk import RrdReader

    out = []
    for chunk in RrdReader(str(path)).stream().filter(content=entity):
        rb = chunk.to_record_batch()
        if "TextDocument:text" in rb.schema.names:
            out += [v[0] for v in rb.column("TextDocument:text").to_pylist() if v]
    return out


def test_sim_robot_replays_the_flight_the_simulator_renders():
    src = SimSource(frames=None, seed=2)
    robot = SimRobot(seed=2)
    cell = robot.cell
    for i, (pose, _cond, _car) in zip(range(160), src._poses()):
        if i % 40:
            continue

        class F:
            index = i

        tcp = robot.read(F).pose.T
        cam = inv(tcp @ cell.hand_eye) @ cell.socket_in_base
        assert np.allclose(cam[:3, :3], pose[0], atol=1e-9) and np.allclose(cam[:3, 3], pose[1], atol=1e-6)


def test_robot_spec_is_checked():
    with pytest.raises(SourceError, match="expects sim"):
        open_robot("ur5:1.2.3.4")
    with pytest.raises(SourceError, match="simulator's approach"):
        open_robot("sim", kind="video", arg="0")
    assert open_robot("none") is None


def test_absent_sdk_is_one_line(monkeypatch):
    monkeypatch.setitem(sys.modules, "xarm", None)
    monkeypatch.setitem(sys.modules, "xarm.wrapper", None)
    with pytest.raises(SourceError, match=r"pip install -e '\.\[robot\]'"):
        XArmRobot("127.0.0.1")


def _port_closed(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) != 0


@pytest.mark.skipif(not _port_closed(502), reason="something listens on 127.0.0.1:502")
def test_unreachable_arm_is_one_line_and_nothing_is_recorded(tmp_path: Path):
    pytest.importorskip("xarm")
    p = subprocess.run([sys.executable, "-c", "from ccs_viz.cli import main; main()", "live", "--robot",
                        "xarm:127.0.0.1", "--frames", "1", "--save", str(tmp_path / "x.rrd")],
                       capture_output=True, text=True, timeout=60, check=False)
    assert p.returncode == 2
    expected = "ccs-viz: error: xarm:127.0.0.1: unreachable on port 502 (Connection refused)"
    assert p.stderr.strip().splitlines() == [expected]


def test_run_adds_the_socket_in_the_base_frame(tmp_path: Path):
    runner = CliRunner()
    assert runner.invoke(cli, ["simulate", str(tmp_path), "--frames", "3", "--trajectory", "approach", "--seed", "1",
                               "--quiet"]).exit_code == 0
    (tmp_path / "0002_robot.json").write_text("{")  # one frame's robot file is corrupt: it is reported, the run goes on
    out = tmp_path / "r.jsonl"
    r = runner.invoke(cli, ["run", str(tmp_path), "--out", str(out), "--hand-eye",
                            str(tmp_path / files.HAND_EYE_TRUTH), "--quiet"], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    lines = [json.loads(x) for x in out.read_text().splitlines()]
    truth = Cell.for_seed(1).socket_in_base
    ok = [x for x in lines if x.get("base")]
    assert ok and all(np.linalg.norm(np.array(x["base"]["t_mm"]) - truth[:3, 3]) < 5.0 for x in ok)
    assert "robot" in ok[0]  # the old field stays
    assert lines[2]["base"] is None and "not readable JSON" in lines[2]["base_reason"]
    assert "socket in the base frame" in r.output


def test_a_robot_dataset_plays_with_its_arm(tmp_path: Path):
    runner = CliRunner()
    data = tmp_path / "d"
    assert runner.invoke(cli, ["simulate", str(data), "--frames", "2", "--trajectory", "approach", "--seed", "4",
                               "--quiet"]).exit_code == 0
    out = tmp_path / "s.rrd"
    r = runner.invoke(cli, ["live", "folder", str(data), "--save", str(out)], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    comps, series = _entities(out)
    assert "/robot/arm/links" in comps and "/robot/socket_truth" in comps  # the dataset's own cell
    assert len(series["/robot/series/joints_deg/j1"]) == 2
