"""Robot files, the simulated robot approach, and hand-eye calibration."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from ccs_pose.dataset import DatasetError
from ccs_pose.robot import files, handeye
from ccs_pose.robot.cell import Cell
from ccs_pose.robot.transforms import angle_deg, exp_rotation, inv, make
from ccs_pose.sim.trajectory import approach, robot_approach
from ccs_viz.cli import cli


# ----------------------------------------------------------------------------- files
def test_robot_file_round_trip(tmp_path: Path):
    pose = files.RobotPose(exp_rotation([0.1, 0.2, 0.3]), np.array([1.0, 2.0, 3.0]), np.arange(5.0))
    files.write_robot(tmp_path, "0001", pose)
    back = files.read_robot(tmp_path, "0001")
    assert np.allclose(back.R, pose.R) and np.allclose(back.t_mm, pose.t_mm)
    assert np.allclose(back.joints_deg, pose.joints_deg)
    assert files.read_robot(tmp_path, "0002") is None


@pytest.mark.parametrize("content, why", [
    ("{", "not readable JSON"),
    ('{"t_mm": [0, 0, 0]}', "lacks R"),
    ('{"R": [[1, 0, 0], [0, 1, 0], [0, 0, 2]], "t_mm": [0, 0, 0]}', "not a rotation"),
    ('{"R": [[1, 0, 0], [0, 1, 0], [0, 0, -1]], "t_mm": [0, 0, 0]}', "not a rotation"),  # a reflection
    ('{"R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "t_mm": [0, NaN, 0]}', "not finite"),
    ('{"R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "t_mm": [0, 0]}', "shape"),
    ('{"R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "t_mm": [0, 0, 0], "joints_deg": [1, 2]}', "joints_deg"),
    ('{"R": "eye", "t_mm": [0, 0, 0]}', "R must"),
    ("[1, 2]", "JSON object"),
])
def test_a_bad_robot_file_is_one_line(tmp_path: Path, content: str, why: str):
    (tmp_path / "0001_robot.json").write_text(content)
    with pytest.raises(DatasetError, match=why) as e:
        files.read_robot(tmp_path, "0001")
    assert "\n" not in str(e.value) and "0001_robot.json" in str(e.value)


# ----------------------------------------------------------------------------- simulated arm
def test_the_camera_is_rendered_where_the_arm_puts_it():
    cell = Cell.for_seed(3)
    flown = robot_approach(30, np.random.default_rng(5), cell=cell)
    for (R, t), T in zip(flown.poses, flown.tcp):
        cam = inv(T @ cell.hand_eye) @ cell.socket_in_base  # socket → camera through the arm
        assert np.allclose(cam[:3, :3], R, atol=1e-9) and np.allclose(cam[:3, 3], t, atol=1e-6)
    assert flown.residual_deg.max() > 0.1  # a 5-DoF arm does not take every camera pose asked for
    same = approach(30, np.random.default_rng(5), cell=cell)
    assert all(np.allclose(a[1], b[1]) for a, b in zip(same, flown.poses))


def test_simulate_approach_writes_the_robot_files(tmp_path: Path):
    r = CliRunner().invoke(cli, ["simulate", str(tmp_path), "--frames", "3", "--trajectory", "approach",
                                 "--seed", "7", "--quiet"])
    assert r.exit_code == 0, r.output
    X = make(*files.read_hand_eye(tmp_path / files.HAND_EYE_TRUTH))
    assert np.allclose(X, Cell.for_seed(7).hand_eye)
    S = Cell.for_seed(7).socket_in_base
    for name in ("0000", "0001", "0002"):
        rp = files.read_robot(tmp_path, name)
        gt = json.loads((tmp_path / "gt" / f"{name}.json").read_text())
        assert rp.joints_deg.shape == (5,)
        back = rp.T @ X @ make(np.array(gt["R"]), np.array(gt["t_mm"]))  # the true socket, fixed in the base
        assert np.allclose(back, S, atol=1e-6)


# ----------------------------------------------------------------------------- calibration
def _synthetic(n: int, noise_mm: float, noise_deg: float, seed: int = 0):
    rng = np.random.default_rng(seed)
    cell = Cell.random(rng)
    samples = []
    for i in range(n):
        tcp = make(exp_rotation(rng.normal(size=3) * 0.3) @ np.diag([1.0, -1.0, -1.0]),
                   rng.uniform([200, -100, 200], [400, 100, 400]))
        cam = inv(cell.hand_eye) @ inv(tcp) @ cell.socket_in_base
        cam = make(exp_rotation(rng.normal(size=3) * np.radians(noise_deg)) @ cam[:3, :3],
                   cam[:3, 3] + rng.normal(size=3) * noise_mm)
        samples.append(handeye.Sample(f"{i:04d}", tcp, cam))
    return samples, cell


def test_exact_data_gives_the_exact_hand_eye():
    samples, cell = _synthetic(12, 0.0, 0.0)
    cal = handeye.calibrate(samples, cell.hand_eye, bootstrap=0)
    assert {m.method for m in cal.methods} == {"TSAI", "PARK", "HORAUD", "ANDREFF", "DANIILIDIS", "REFINED"}
    assert cal.chosen.error_mm < 1e-3 and cal.chosen.error_deg < 1e-4
    assert cal.chosen.residual_mm < 1e-3


def test_noisy_data_lands_near_the_truth_with_an_honest_uncertainty():
    samples, cell = _synthetic(40, 0.3, 0.2, seed=1)
    cal = handeye.calibrate(samples, cell.hand_eye, bootstrap=20)
    assert cal.chosen.error_mm < 2.0 and cal.chosen.error_deg < 0.2
    assert 0.0 < cal.sigma_mm < 5.0 and 0.0 < cal.sigma_deg < 0.5
    assert cal.chosen.error_mm < 4 * cal.sigma_mm


def test_too_few_or_too_alike_frames_are_refused():
    samples, _ = _synthetic(2, 0.0, 0.0)
    with pytest.raises(handeye.HandEyeError, match="at least 3"):
        handeye.calibrate(samples)
    still = [handeye.Sample(s.name, samples[0].tcp, samples[0].cam) for s in samples * 3]
    with pytest.raises(handeye.HandEyeError, match="less than 1°"):
        handeye.calibrate(still)


def _dataset_from(samples, cell, folder: Path) -> Path:
    """A dataset folder with robot files and the result lines a perfect pipeline would give."""
    img = np.zeros((8, 8, 3), np.uint8)
    lines = []
    for s in samples:
        cv2.imwrite(str(folder / f"{s.name}.png"), img)
        files.write_robot(folder, s.name, files.RobotPose(s.tcp[:3, :3], s.tcp[:3, 3], np.zeros(5)))
        lines.append(json.dumps({"frame": s.name, "status": "ok",
                                 "pose": {"R": s.cam[:3, :3].tolist(), "t_mm": s.cam[:3, 3].tolist()}}))
    lines.append(json.dumps({"frame": "9999", "status": "no_pose"}))
    files.write_truth(folder, cell)
    (folder / "results.jsonl").write_text("\n".join(lines) + "\n")
    return folder / "results.jsonl"


def test_handeye_command_writes_the_calibration(tmp_path: Path):
    samples, cell = _synthetic(15, 0.1, 0.05, seed=3)
    results = _dataset_from(samples, cell, tmp_path)
    out = tmp_path / "he.json"
    r = CliRunner().invoke(cli, ["handeye", str(tmp_path), "--results", str(results), "--json", str(out),
                                 "--bootstrap", "5"])
    assert r.exit_code == 0, r.output
    assert "REFINED" in r.output and "1 skipped (no trusted pose)" in r.output
    d = json.loads(out.read_text())
    assert d["frames_used"] == 15 and len(d["methods"]) == 6
    R, t = files.read_hand_eye(out)  # the output is a hand-eye file run and live read
    assert angle_deg(R.T @ cell.hand_eye[:3, :3]) < 0.2 and np.linalg.norm(t - cell.hand_eye[:3, 3]) < 1.0


def test_handeye_without_robot_files_is_one_line(tmp_path: Path):
    cv2.imwrite(str(tmp_path / "0000.png"), np.zeros((8, 8, 3), np.uint8))
    (tmp_path / "r.jsonl").write_text('{"frame": "0000", "status": "no_pose"}\n')
    r = CliRunner().invoke(cli, ["handeye", str(tmp_path), "--results", str(tmp_path / "r.jsonl"),
                                 "--json", str(tmp_path / "o.json")])
    assert r.exit_code != 0 and "no robot poses" in str(r.exception or r.output)
