"""Frames of the real Franka, matched to the simulated tasks.

- World frame: the task action spaces' frame (control.task_spaces), the robot base at
  `base_position` (sim: (0, 0, 0.823)).
- EE frame: what franky reports and commands (libfranka O_T_EE). With the Franka Hand configured
  in Desk it is the hand TCP already; a simulator or another tool may report a different frame,
  related to our TCP by the fixed `ee_to_tcp` transform.
- TCP orientation for a task yaw: R = Rz(yaw + HAND_MOUNT_YAW) Ry(pitch) Rx(roll), the same
  convention as the simulator's IK target, so one normalised action is one pose on both.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from lerobot_modem.control.action_space import wrap_angle
from lerobot_modem.control.franka_limits import HAND_MOUNT_YAW


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def homogeneous(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    transform = np.eye(4)
    transform[:3, :3], transform[:3, 3] = rotation, translation
    return transform


def tcp_rotation(yaw: float, roll: float, pitch: float) -> np.ndarray:
    """TCP rotation for a task (flange) yaw with the hand pointing down (roll = pi)."""
    return rot_z(yaw + HAND_MOUNT_YAW) @ rot_y(pitch) @ rot_x(roll)


def yaw_of_tcp(rotation: np.ndarray) -> float:
    """Task yaw from a TCP rotation, valid while the hand points roughly down (sim: yaw_of_hand)."""
    return wrap_angle(math.atan2(rotation[1, 0], rotation[0, 0]) - HAND_MOUNT_YAW)


def quat_wxyz(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) with MuJoCo's sign convention, as in the sim proprioception."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rotation, dtype=np.float64).reshape(-1))
    return quat


def matrix_from_xyzw(quat_xyzw: np.ndarray) -> np.ndarray:
    x, y, z, w = (float(v) for v in quat_xyzw)
    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, np.array([w, x, y, z]) / math.sqrt(w * w + x * x + y * y + z * z))
    return rotation.reshape(3, 3)


def xyzw_from_matrix(rotation: np.ndarray) -> np.ndarray:
    w, x, y, z = quat_wxyz(rotation)
    return np.array([x, y, z, w])


class FrameMap:
    """World TCP pose <-> franky EE pose (base frame).

    Args:
        base_position: robot base origin in the world frame (m).
        ee_to_tcp_translation: TCP position in the reported EE frame (m).
        ee_to_tcp_yaw: TCP rotation about the EE frame's z axis (rad).
    """

    def __init__(self, base_position, ee_to_tcp_translation, ee_to_tcp_yaw: float) -> None:
        self.base_position = np.asarray(base_position, dtype=np.float64)
        self.ee_to_tcp = homogeneous(rot_z(ee_to_tcp_yaw), np.asarray(ee_to_tcp_translation, np.float64))
        self.tcp_to_ee = np.linalg.inv(self.ee_to_tcp)

    def tcp_world(self, ee_base: np.ndarray) -> np.ndarray:
        """4x4 world pose of the TCP from franky's 4x4 EE pose in the base frame."""
        tcp = ee_base @ self.ee_to_tcp
        tcp[:3, 3] += self.base_position
        return tcp

    def ee_base_target(self, position_world: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        """4x4 EE pose in the base frame that puts the TCP at a world position and rotation."""
        tcp_base = homogeneous(rotation, np.asarray(position_world, np.float64) - self.base_position)
        return tcp_base @ self.tcp_to_ee


def yaw_of_quat_wxyz(quat_wxyz: np.ndarray) -> float:
    """Task yaw from a TCP quaternion (w, x, y, z), e.g. from the proprioception."""
    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, np.asarray(quat_wxyz, dtype=np.float64))
    return yaw_of_tcp(rotation.reshape(3, 3))
