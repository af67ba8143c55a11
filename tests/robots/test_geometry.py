"""The real robot's frames agree with the simulator's conventions (one action = one pose)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from lerobot_modem.envs.ik import hand_down_quat, yaw_of_hand
from lerobot_modem.robots.franka.geometry import (
    FrameMap,
    matrix_from_xyzw,
    quat_wxyz,
    tcp_rotation,
    xyzw_from_matrix,
    yaw_of_quat_wxyz,
    yaw_of_tcp,
)


@pytest.mark.parametrize("yaw", [0.0, 0.28, math.pi / 4, 1.28, 2.5, -1.0])
def test_tcp_rotation_matches_the_sim_ik_target(yaw):
    sim = np.zeros(9)
    mujoco.mju_quat2Mat(sim, hand_down_quat(yaw))
    assert np.allclose(tcp_rotation(yaw, math.pi, 0.0), sim.reshape(3, 3), atol=1e-9)
    assert yaw_of_tcp(tcp_rotation(yaw, math.pi, 0.0)) == pytest.approx(yaw_of_hand(sim), abs=1e-9)
    assert yaw_of_quat_wxyz(hand_down_quat(yaw)) == pytest.approx(math.remainder(yaw, 2 * math.pi), abs=1e-9)


def test_quaternion_conventions_round_trip():
    rotation = tcp_rotation(0.7, math.pi, 0.05)
    assert np.allclose(matrix_from_xyzw(xyzw_from_matrix(rotation)), rotation, atol=1e-12)
    sim = np.zeros(4)
    mujoco.mju_mat2Quat(sim, rotation.reshape(-1))
    assert np.allclose(quat_wxyz(rotation), sim)  # the same sign as the sim's proprioception


def test_frame_map_round_trip_and_offsets():
    frames = FrameMap([0.2, -0.1, 0.55], [0.0, 0.0, 0.2104], -math.pi / 4)
    position, rotation = np.array([0.5, 0.05, 1.0]), tcp_rotation(1.1, math.pi, 0.0)
    ee = frames.ee_base_target(position, rotation)
    tcp = frames.tcp_world(ee)
    assert np.allclose(tcp[:3, 3], position) and np.allclose(tcp[:3, :3], rotation)
    # hand pointing down: the reported EE (link7) sits 0.2104 m above the TCP, base offset removed
    assert np.allclose(ee[:3, 3], position - [0.2, -0.1, 0.55] + [0.0, 0.0, 0.2104])
