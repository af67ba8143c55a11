"""Per-task action spaces (world frame: robot base at (0, 0, 0.823), table top at z = 0.824).

Numbers follow the official envs (docs/official_code.md#simulated-tasks). One deliberate difference: our EE point
is the Panda-hand TCP between the fingertip pads, while the official Robotiq site sits higher, so
the lower z bounds are moved down to let the fingertips reach the objects (planar push 0.865 ->
0.84, bin pick 0.90 -> 0.85). Yaw is the flange yaw (franka_limits.HAND_MOUNT_YAW); the bin-pick
yaw range is shifted to suit our joint-7 limits (see BIN_PICK). Everything else is as published.
"""

from __future__ import annotations

import math

from lerobot_modem.control.action_space import ActionSpaceSpec

PLANAR_PUSH = ActionSpaceSpec(
    task="planar_push",
    position_low=(0.3, -0.4, 0.84),
    position_high=(0.8, 0.4, 0.965),
    yaw_range=(0.28, 1.28),
    gripper_fixed_closure=1.0,  # closed fingers make one compact pusher
    max_position_step=(0.15, 0.15, 0.15),
    max_yaw_step=0.5,
)

INCLINE_PUSH = ActionSpaceSpec(
    task="incline_push",
    position_low=(0.315, -0.3, 0.89),
    position_high=(0.695, 0.275, 1.175),
    yaw_range=None,
    # hand's long side across the slope, so it clears the bin's top wall (official yaw -2.36 is
    # the same hand pose up to the gripper's symmetry)
    fixed_yaw=3 * math.pi / 4,
    # open fingers, 8 cm apart, push the capsule at two points, so it cannot spin
    gripper_fixed_closure=0.0,
    max_position_step=(0.15, 0.15, 0.15),
)

BIN_PICK = ActionSpaceSpec(
    task="bin_pick",
    position_low=(0.368, -0.25, 0.85),
    position_high=(0.72, 0.25, 1.3),
    # The official [-pi, 0] is in the Robotiq frame; with our hand mounting the pi-wide range that
    # keeps joint 7 inside its limits for every grasp is [0, pi] (the parallel gripper is symmetric
    # under a half turn, so any pi-wide range covers all block orientations).
    yaw_range=(0.0, math.pi),
    has_gripper=True,
    max_position_step=(0.075, 0.075, 0.15),
    # Slower vertical moves near the bin floor (official: 0.075 m/step below z = 1.075).
    max_position_step_slow=(0.075, 0.075, 0.075),
    slow_below_z=1.075,
    max_yaw_step=0.5,
)

# 10-DoF three-finger hand (D'Manus-like): thumb ADB/MCP/PIP/DIP, index ADB/MCP/PIP, pinky ADB/MCP/PIP.
HAND_JOINT_NAMES = (
    "tf_adb",
    "tf_mcp",
    "tf_pip",
    "tf_dip",
    "ff_adb",
    "ff_mcp",
    "ff_pip",
    "pf_adb",
    "pf_mcp",
    "pf_pip",
)
_ADB, _MCP, _FLEX = (-0.75, 0.57), (-0.2, 2.14), (0.0, 2.0)
_HAND_RANGES = (_ADB, _MCP, _FLEX, _FLEX, _ADB, _MCP, _FLEX, _ADB, _MCP, _FLEX)

IN_HAND_REORIENT = ActionSpaceSpec(
    task="in_hand_reorient",
    position_low=(0.368, -0.25, 0.86),
    position_high=(0.72, 0.25, 1.3),
    # Official: [-pi, pi] in its own frame. Joint 7 (+-2.9 rad) cannot turn a full circle, so ours
    # is the widest range it reaches around our home posture.
    yaw_range=(-1.2, 4.3),
    hand_joint_names=HAND_JOINT_NAMES,
    hand_joint_low=tuple(r[0] for r in _HAND_RANGES),
    hand_joint_high=tuple(r[1] for r in _HAND_RANGES),
    max_position_step=(0.075, 0.075, 0.15),
    max_position_step_slow=(0.075, 0.075, 0.075),
    slow_below_z=0.95,
    max_yaw_step=0.5,
)

TASK_ACTION_SPACES: dict[str, ActionSpaceSpec] = {
    spec.task: spec for spec in (PLANAR_PUSH, INCLINE_PUSH, BIN_PICK, IN_HAND_REORIENT)
}


def action_space_for(task: str) -> ActionSpaceSpec:
    """The action space of a task key, or ValueError listing the known keys."""
    try:
        return TASK_ACTION_SPACES[task]
    except KeyError:
        raise ValueError(f"unknown task '{task}', expected one of {sorted(TASK_ACTION_SPACES)}") from None
