"""The tiny MoDem-V2 config of the online-engine tests: paper semantics at toy widths."""

from __future__ import annotations

from lerobot_modem.policy import ModemV2Config


def tiny_online_policy(seed_steps: int = 100, **overrides) -> ModemV2Config:
    """Seeding, the agency ramp and the horizon ramp all end after `seed_steps` env steps."""
    kwargs = dict(
        device="cpu", push_to_hub=False, latent_dim=16, mlp_dim=32, encoder_dim=32, num_channels=8,
        num_samples=30, num_elites=6, horizon=3, ensemble_size=3,
        seed_steps=seed_steps, agency_ramp_steps=seed_steps, horizon_ramp_steps=seed_steps,
    )  # fmt: skip
    kwargs.update(overrides)
    return ModemV2Config(**kwargs)
