"""Pre/post-processors of `modem_v2` (found by LeRobot from this module's name).

LeRobot's default pipeline: rename -> add batch dim -> device -> normalise, and unnormalise ->
cpu. With the config's normalization_mapping, images are passed through unchanged (IDENTITY:
LeRobot's loaders and env wrappers already give float images in [0, 1], which is the range the
conv stacks are trained on; depth images are expected in [0, 1] as well, scaled by the env or
robot), proprioception is standardised with the dataset's mean/std, and actions stay in the
task's normalised [-1, 1] space (IDENTITY) unless the config maps ACTION to MIN_MAX.
"""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline, make_default_pre_post_processors

from lerobot_modem.policy.configuration_modem_v2 import ModemV2Config


def make_modem_v2_pre_post_processors(
    config: ModemV2Config,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    return make_default_pre_post_processors(config, dataset_stats)
