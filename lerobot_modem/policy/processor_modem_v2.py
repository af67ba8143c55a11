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

import numpy as np
import torch
from lerobot.configs import FeatureType, NormalizationMode
from lerobot.processor import PolicyAction, PolicyProcessorPipeline, make_default_pre_post_processors

from lerobot_modem.policy.configuration_modem_v2 import ModemV2Config


def make_modem_v2_pre_post_processors(
    config: ModemV2Config,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    return make_default_pre_post_processors(config, floor_state_std(config, dataset_stats))


def floor_state_std(
    config: ModemV2Config, dataset_stats: dict[str, dict[str, Any]] | None
) -> dict[str, dict[str, Any]] | None:
    """Stats with every MEAN_STD-normalised state dimension's std raised to `state_std_floor`.

    Ten demonstrations hardly move some dimensions (a closed gripper's opening, the hand's tilt,
    a fixed goal): their std is 1e-3 or 0, so a tilt the demos never showed became a normalised
    input of 15-300 to the frozen BC encoder, pi_0 and Q_0 (measured on the planar-push demos:
    p99 of |normalised state| over BC rollouts 297 without the floor, 5.6 with 0.05). The floor
    is baked into the saved processor, so a checkpoint normalises exactly as it trained."""
    if not dataset_stats or config.state_std_floor <= 0:
        return dataset_stats
    out = dict(dataset_stats)
    for key, feature in config.input_features.items():
        mode = config.normalization_mapping.get(feature.type.value)
        if feature.type not in (FeatureType.STATE, FeatureType.ENV) or mode is not NormalizationMode.MEAN_STD:
            continue
        stats = dataset_stats.get(key)
        if stats is None or "std" not in stats:
            continue
        std = stats["std"]
        floored = torch.clamp(torch.as_tensor(std), min=config.state_std_floor)
        out[key] = {**stats, "std": floored if isinstance(std, torch.Tensor) else np.asarray(floored)}
    return out
