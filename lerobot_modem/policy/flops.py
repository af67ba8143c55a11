"""Analytical FLOPs of one planning call (2 x multiply-accumulates of every matmul and conv).

The benchmark divides these by the measured time to get the planner's achieved throughput, and
compares it with the machine's measured matmul throughput. A test checks them against PyTorch's
FlopCounterMode on the real planner, so the count cannot drift from the code.
"""

from __future__ import annotations

from lerobot_modem.policy.configuration_modem_v2 import ModemV2Config
from lerobot_modem.policy.layers import conv_geometry


def _mlp(rows: int, dims: list[int]) -> int:
    return sum(2 * rows * a * b for a, b in zip(dims[:-1], dims[1:], strict=False))


def encoder_flops(cfg: ModemV2Config, batch: int = 1) -> int:
    """One encoder (BC or learned) on `batch` observations."""
    total = 0
    for cam in cfg.camera_names:
        c_in = sum(cfg.input_features[k].shape[0] for k in cfg.camera_keys(cam)) * cfg.frame_stack
        s = cfg.image_size[0]
        for k, _, out in conv_geometry(cfg.image_size[0], cfg.max_conv_layers):
            total += 2 * batch * out * out * cfg.num_channels * c_in * k * k
            s, c_in = out, cfg.num_channels
        total += 2 * batch * cfg.num_channels * s * s * cfg.latent_dim
    state_dim = sum(cfg.input_features[k].shape[0] for k in cfg.state_keys)
    total += _mlp(batch, [state_dim, cfg.encoder_dim, cfg.latent_dim])
    total += _mlp(batch, [cfg.latent_dim, cfg.encoder_dim, cfg.latent_dim])
    return total


def planner_flops(cfg: ModemV2Config, horizon: int | None = None, branch: str = "model") -> int:
    """FLOPs of one `plan()` call for one observation in the given branch ('model' or 'bc')."""
    h = cfg.horizon if horizon is None else horizon
    latent, hidden, a = cfg.latent_dim, cfg.mlp_dim, cfg.output_features["action"].shape[0]
    n, kl = cfg.num_samples, cfg.num_learned
    actor = [latent, hidden, hidden, a]
    dyn = [latent + a, hidden, hidden, latent]
    rew = [latent if cfg.reward_input == "next_latent" else latent + a, hidden, hidden, 1]
    critic = [latent + a, hidden, hidden, 1]
    total = encoder_flops(cfg)
    if branch == "bc":
        # pi_0 at z_bc, then min of Q_0's two heads on N sampled actions.
        return total + _mlp(1, actor) + 2 * _mlp(n, critic)
    if branch != "model":
        raise ValueError(f"branch: expected 'model' or 'bc', got {branch!r}")
    if cfg.sampling == "policy":
        rollout = h * (_mlp(n, actor) + _mlp(n, dyn) + _mlp(n, rew))
    else:
        # Policy trajectories are rolled out once; every iteration re-evaluates all N.
        p = cfg.num_policy_samples
        rollout = h * (_mlp(p, actor) + _mlp(p, dyn) + _mlp(p, rew)) + cfg.iterations * h * (
            _mlp(n, dyn) + _mlp(n, rew)
        )
    j = max(kl - 1, 1)
    evaluations = 1 if cfg.sampling == "policy" else cfg.iterations
    # Terminal: every learned actor proposes at z_H; each of the 2 Kl heads computes its latent
    # part once and scores J actions through the rest of the critic MLP.
    terminal = kl * _mlp(n, actor)
    per_head = 2 * n * latent * hidden + j * (2 * n * a * hidden + _mlp(n, critic[1:]))
    terminal += 2 * kl * per_head
    return total + rollout + evaluations * terminal
