"""The xArm 5 model: forward kinematics against pairs derived by hand and against the ROS
description's joint chain, and the IK with the rotation a 5-DoF arm cannot take."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ccs_pose.robot import ik, plan, xarm5
from ccs_pose.robot.cell import Cell
from ccs_pose.robot.transforms import angle_deg, exp_rotation, make


def test_zero_pose_is_the_arm_as_drawn_tcp_207_0_112_flange_down():
    T = xarm5.fk(np.zeros(5))
    assert np.allclose(T[:3, 3], [207.0, 0.0, 112.0], atol=1e-9)
    assert np.allclose(T[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-12)  # roll 180°


def test_hand_derived_poses():
    # J1 = 90°: the whole arm turns about the base axis
    assert np.allclose(xarm5.fk([90, 0, 0, 0, 0])[:3, 3], [0.0, 207.0, 112.0], atol=1e-9)
    # J4 = −90°: the wrist (131, 0, 209) swings the 76 × 97 mm hand up, the flange then points forward
    T = xarm5.fk([0, 0, 0, -90, 0])
    assert np.allclose(T[:3, 3], [228.0, 0.0, 285.0], atol=1e-9)
    assert np.allclose(T[:3, 2], [1.0, 0.0, 0.0], atol=1e-12)
    # J5 turns about the flange axis only
    T5 = xarm5.fk([0, 0, 0, 0, 30])
    assert np.allclose(T5[:3, 3], [207.0, 0.0, 112.0], atol=1e-9)
    assert np.allclose(T5[:3, 2], [0.0, 0.0, -1.0], atol=1e-12)


def test_dh_table_matches_the_ros_joint_chain_everywhere():
    rng = np.random.default_rng(4)
    for _ in range(50):
        q = rng.uniform(xarm5.LOWER_DEG, xarm5.UPPER_DEG)
        assert np.abs(xarm5.fk(q) - xarm5.urdf_frames(q)[-1]).max() < 1e-9


def test_links_are_drawn_through_the_joints():
    q = np.array([20.0, -30.0, -60.0, 40.0, 10.0])
    pts = xarm5.link_points(q)
    origins = [T[:3, 3] for T in xarm5.urdf_frames(q)]
    assert np.allclose(pts[-1], xarm5.fk(q)[:3, 3])
    for o in origins:
        assert np.min(np.linalg.norm(pts - o, axis=1)) < 1e-9


def test_joints_are_checked():
    with pytest.raises(ValueError, match="5 joints"):
        xarm5.fk([0, 0, 0])
    assert xarm5.within_limits([0, 0, 0, 0, 0])
    assert not xarm5.within_limits([0, 0, 20, 0, 0])  # J3 stops at 11°


def test_ik_reaches_what_fk_gives():
    rng = np.random.default_rng(1)
    for _ in range(10):
        q = rng.uniform([-120, -60, -150, -40, -90], [120, 60, -20, 90, 90])
        r = ik.solve_best(xarm5.fk(q))
        assert r.reached and r.position_error_mm < 1e-6 and r.rotation_residual_deg < 1e-6


def test_ik_leaves_exactly_the_rotation_out_of_the_arm_plane():
    rng = np.random.default_rng(2)
    for _ in range(10):
        T = xarm5.fk(rng.uniform([-90, -50, -140, -30, -90], [90, 50, -30, 80, 90]))
        T[:3, :3] = exp_rotation(rng.normal(size=3) * 0.08) @ T[:3, :3]
        r = ik.solve_best(T)
        assert r.position_error_mm < 1e-6
        assert r.rotation_residual_deg == pytest.approx(ik.unreachable_deg(T), abs=1e-6)


def test_a_level_socket_is_reachable_a_rolled_one_leaves_its_roll():
    level = make(np.column_stack([[0, -1, 0], [0, 0, -1], [1, 0, 0]]), [650.0, 0.0, 300.0])  # x, y down, z away
    T = plan.pre_insertion(level)
    assert np.allclose(T[:3, 3], [550.0, 0.0, 300.0])
    assert ik.unreachable_deg(T) < 1e-9 and ik.solve_best(T).rotation_residual_deg < 1e-6
    rolled = level.copy()
    rolled[:3, :3] = level[:3, :3] @ exp_rotation([0.0, 0.0, math.radians(5.0)])
    assert ik.unreachable_deg(plan.pre_insertion(rolled)) == pytest.approx(5.0, abs=1e-6)


def test_simulated_cells_differ_by_seed_and_are_not_the_identity():
    a, b = Cell.for_seed(1), Cell.for_seed(2)
    assert angle_deg(a.hand_eye[:3, :3]) > 90.0  # the mount turns the camera's axes onto the tool's
    assert np.linalg.norm(a.hand_eye[:3, 3]) > 20.0
    assert np.abs(a.hand_eye - b.hand_eye).max() > 1.0
    assert np.abs(a.socket_in_base - b.socket_in_base).max() > 1.0
