"""Cartesian control layer shared by the sim envs and the real Franka (README, Layout).

Normalised action space per task, workspace clip, per-step limits, EMA smoothing, Franka limits.
The sim adds its own IK on top (lerobot_modem.envs); the real arm takes these targets via franky.
"""

from lerobot_modem.control.action_space import (
    ActionSpaceSpec,
    EECommand,
    clip_to_workspace,
    ema,
    ema_yaw,
    limit_step,
    limit_yaw_step,
    normalise_command,
    normalise_target,
    unnormalise_action,
    validate_action,
    wrap_angle,
    yaw_into_range,
)
from lerobot_modem.control.pipeline import ActionPipeline
from lerobot_modem.control.task_spaces import TASK_ACTION_SPACES, action_space_for

__all__ = [
    "TASK_ACTION_SPACES",
    "ActionPipeline",
    "ActionSpaceSpec",
    "EECommand",
    "action_space_for",
    "clip_to_workspace",
    "ema",
    "ema_yaw",
    "limit_step",
    "limit_yaw_step",
    "normalise_command",
    "normalise_target",
    "unnormalise_action",
    "validate_action",
    "wrap_angle",
    "yaw_into_range",
]
