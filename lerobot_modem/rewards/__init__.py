"""Real-world sparse reward detectors and reward back-filling (docs/hardware.md, paper appendix).

Pure functions over images and trajectories, shared by the robots (robot-side success checks),
the online engine, and the demo labelling after `lerobot-record`.
"""

from lerobot_modem.rewards.backfill import (
    LOW_HEIGHT_M,
    backfill_in_hand_rewards,
    backfill_pick_rewards,
    heights_above_table,
    last_step_below,
    mcp_joints_open,
)
from lerobot_modem.rewards.colour import LuvColourDetector, mean_uv, push_rewards, uv_angle
from lerobot_modem.rewards.depth import UprightDepthDetector, pixels_nearer_than
from lerobot_modem.rewards.image_difference import ImageDifferenceDetector, mean_abs_difference
from lerobot_modem.rewards.masks import rectangle_mask, window_mask

__all__ = [
    "LOW_HEIGHT_M",
    "ImageDifferenceDetector",
    "LuvColourDetector",
    "UprightDepthDetector",
    "backfill_in_hand_rewards",
    "backfill_pick_rewards",
    "heights_above_table",
    "last_step_below",
    "mcp_joints_open",
    "mean_abs_difference",
    "mean_uv",
    "pixels_nearer_than",
    "push_rewards",
    "rectangle_mask",
    "uv_angle",
    "window_mask",
]
