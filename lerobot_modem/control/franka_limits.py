"""Franka Emika Panda limits (manufacturer datasheet), shared by the simulator and the real arm.

The safety monitor of the sim envs and the real robot class check against these same numbers, so a
"violation" means the same thing on both sides (docs/tasks.md#safety-violations).
"""

from __future__ import annotations

import math

import numpy as np

NUM_ARM_JOINTS = 7

# Joint position limits (rad), Franka datasheet / franka_ros.
JOINT_POSITION_LOWER = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
JOINT_POSITION_UPPER = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])

# Joint velocity limits (rad/s).
JOINT_VELOCITY_LIMITS = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])

# Joint torque limits (N m): the paper counts a violation when these are exceeded.
JOINT_TORQUE_LIMITS = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])

# Total normal force between the robot and the world above which the paper counts a violation (N).
CONTACT_FORCE_LIMIT = 100.0

# Franka Hand: each finger travels 0..4 cm; continuous grasp force 70 N.
GRIPPER_FINGER_TRAVEL = 0.04
GRIPPER_FORCE_LIMIT = 70.0

# The Franka Hand is mounted at -45 deg about the flange z axis. EE yaw in our action spaces is the
# yaw of the *flange* frame, as in the official envs (their planar-push yaw range [0.28, 1.28] is
# centred on pi/4, i.e. a hand aligned with the world axes).
HAND_MOUNT_YAW = -math.pi / 4

# A comfortable "ready" posture (franka_ros), used as the IK posture bias and as an IK seed.
READY_JOINT_POSITIONS = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])

for _arr in (JOINT_POSITION_LOWER, JOINT_POSITION_UPPER, JOINT_VELOCITY_LIMITS, JOINT_TORQUE_LIMITS):
    _arr.setflags(write=False)  # module constants: shared by every env, never mutated
READY_JOINT_POSITIONS.setflags(write=False)
