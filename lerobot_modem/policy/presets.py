"""Ready-made feature sets and size presets for benchmarks, the quickstart and tests."""

from __future__ import annotations

from lerobot.configs.types import FeatureType, PolicyFeature

# A preset that meets the 80 ms control period with margin on 2 CPU cores in float32:
# three learned pairs (six terminal estimates, each critic scoring the two other actors),
# half the population. Same algorithm, same code path as the paper's configuration.
CPU_REALTIME: dict[str, object] = dict(ensemble_size=4, num_samples=255, num_elites=32)


def visual_features(
    cameras: tuple[str, ...] = ("left", "right"),
    image_size: int = 224,
    depth: bool = True,
    state_dim: int = 23,
    action_dim: int = 6,
) -> tuple[dict[str, PolicyFeature], dict[str, PolicyFeature]]:
    """Policy input/output features of a camera task (defaults: the paper's bin pick, 2 RGB-D
    cameras at 224 px, 23-D proprioception, 6-D action)."""
    inputs: dict[str, PolicyFeature] = {}
    for cam in cameras:
        inputs[f"observation.images.{cam}"] = PolicyFeature(FeatureType.VISUAL, (3, image_size, image_size))
        if depth:
            inputs[f"observation.images.{cam}_depth"] = PolicyFeature(
                FeatureType.VISUAL, (1, image_size, image_size)
            )
    inputs["observation.state"] = PolicyFeature(FeatureType.STATE, (state_dim,))
    return inputs, {"action": PolicyFeature(FeatureType.ACTION, (action_dim,))}
