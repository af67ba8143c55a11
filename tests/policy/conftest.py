"""Small MoDem-V2 configs and batches for fast CPU tests."""

from __future__ import annotations

import pytest
import torch

from lerobot_modem.policy import ModemV2Config, ModemV2Policy
from lerobot_modem.policy.layers import window_stacks
from lerobot_modem.policy.presets import visual_features

IMAGE = 32


def features(cameras=("left", "right"), depth=False, state_dim=7, size=IMAGE, action_dim=4):
    return visual_features(tuple(cameras), size, depth, state_dim, action_dim)


def tiny_config(method: str = "modem_v2", **overrides) -> ModemV2Config:
    """Paper semantics at toy widths: same code path, fast on 2 cores."""
    inputs, outputs = features(**overrides.pop("features", {}))
    kwargs = dict(
        method=method,
        input_features=inputs,
        output_features=outputs,
        device="cpu",
        push_to_hub=False,
        latent_dim=8,
        mlp_dim=32,
        encoder_dim=16,
        num_channels=4,
        num_samples=30,
        num_elites=6,
        horizon=3,
    )
    kwargs.update(overrides)
    return ModemV2Config(**kwargs)


def observation(cfg: ModemV2Config, batch: int = 1, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {k: torch.rand(batch, *f.shape, generator=g) for k, f in cfg.input_features.items()}


def training_batch(cfg: ModemV2Config, batch: int = 4, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    t_obs, t_act = len(cfg.observation_delta_indices), len(cfg.action_delta_indices)
    out = {k: torch.rand(batch, t_obs, *f.shape, generator=g) for k, f in cfg.input_features.items()}
    a_dim = cfg.output_features["action"].shape[0]
    out["action"] = torch.rand(batch, t_act, a_dim, generator=g) * 2 - 1
    if cfg.reward_delta_indices is not None:
        out["next.reward"] = (torch.rand(batch, t_act, generator=g) > 0.5).float()
    return out


def all_window_stacks(
    policy: ModemV2Policy, batch: dict[str, torch.Tensor], steps: int, dtype: torch.dtype | None = None
) -> dict[str, torch.Tensor]:
    """Each camera's frame stacks 0 .. steps-1 of a training window, time-major
    (steps, B, F*C, H, W): `layers.window_stacks` on the policy's camera frames."""
    return {
        cam: window_stacks(policy._camera_frames(batch, cam), steps, policy.config.frame_stack, dtype)
        for cam in policy.config.camera_names
    }


@pytest.fixture
def policy() -> ModemV2Policy:
    torch.manual_seed(0)
    return ModemV2Policy(tiny_config())
