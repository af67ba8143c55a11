"""Training objectives of MoDem-V2 (paper appendix, official coefficients).

* `bc_loss`: phase 1, MSE(pi_0(h_bc(aug(o_0))), a_0) into the BC encoder and the BC actor.
* `world_model_loss`: over H-step subtrajectories with weights rho^t:
  consistency ||d(z_t, a_t) - sg(h_target(o_{t+1}))||^2 (x2), reward (x0.5), TD (x0.1) with
  targets r_t + gamma * min_k Qbar_i^k(z', pi_i(z')) -- each critic bootstraps with its own actor --
  and the actor losses: actor i maximises only its own critic i.

Choices where the official code is fragile (documented in README):
* The value loss is averaged over the K critics (sum over each critic's two heads), so its
  weight does not grow with the ensemble size (official: a sum over all 2K heads).
* TD bootstraps from the EMA encoder's latent of o_{t+1}, already computed for the consistency
  target (official: a second pass of the online encoder under no_grad).
* One optimiser and one backward pass (what `lerobot-train` runs): the actor losses use the
  critics' weights as constants, so they move only the actors, and the model losses never reach
  the actors; frozen parts (BC encoder, BC actor) get exactly zero gradient.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor

from lerobot_modem.policy.layers import (
    random_shift,
    random_shift_stacks,
    random_shift_steps_with_offsets,
    shift_index,
    truncated_noise_action,
    window_stacks,
)
from lerobot_modem.policy.planner import rank_estimates
from lerobot_modem.policy.world_model import WorldModel


@dataclass
class Sequence:
    """A batch of H-step subtrajectories, already frame-stacked (time-major).

    images[cam]: T = H + 1 frame-stack batches (B, F*C, H, W), as a (T, B, F*C, H, W) tensor or a
    list of T tensors (what `augment_steps` returns); state: (T, B, D); action: (H, B, A);
    reward: (H, B); valid: (H, B) bool, False where a step is padding past the episode end;
    success: (B,) bool, the window's episode succeeded (None where the batch does not say);
    returns: (H, B), each step's discounted return to its episode's end, the floor of the TD
    targets (None: no floor, the official targets)."""

    images: dict[str, Tensor | list[Tensor]]
    state: Tensor
    action: Tensor
    reward: Tensor
    valid: Tensor
    success: Tensor | None = None
    returns: Tensor | None = None


def augment(images: dict[str, Tensor], pad: int, enabled: bool) -> dict[str, Tensor]:
    """Independent random shift per image, per camera and per time step (never at planning).

    images[cam]: (..., F*C, H, W), e.g. the window's frame stacks as views (T, B, F*C, H, W):
    the crop reads them in place, so the stacks are never copied before it. The shifted frames
    are channels-last in memory, which the convs consume directly."""
    if not enabled or pad <= 0:
        return images
    return {cam: random_shift(x, pad) for cam, x in images.items()}


def augment_steps(images: dict[str, Tensor], pad: int, enabled: bool) -> dict[str, list[Tensor]]:
    """`augment` of a window's frame stacks (T, B, F*C, H, W) -> T batches (B, F*C, H, W) per
    camera (the same shifts and values as `augment`, each step in its own buffer)."""
    return augment_steps_with_shifts(images, pad, enabled)[0]


def augment_steps_with_shifts(
    images: dict[str, Tensor], pad: int, enabled: bool
) -> tuple[dict[str, list[Tensor]], dict[str, Tensor]]:
    """`augment_steps`, and per camera the (T, B) `layers.shift_index` of every crop (the
    zero shift where nothing is augmented), to look up cached features of the same crops."""
    if not enabled or pad <= 0:
        centre = shift_index(torch.tensor(max(pad, 0)), torch.tensor(max(pad, 0)), max(pad, 0))
        return (
            {cam: list(x.unbind(0)) for cam, x in images.items()},
            {cam: torch.full(x.shape[:2], int(centre), dtype=torch.long) for cam, x in images.items()},
        )
    out, shifts = {}, {}
    for cam, x in images.items():
        out[cam], shifts[cam] = random_shift_steps_with_offsets(x, pad)
    return out, shifts


def augment_window(
    frames: dict[str, Tensor],
    steps: int,
    stack: int,
    pad: int,
    enabled: bool,
    dtype: torch.dtype | None = None,
) -> tuple[dict[str, list[Tensor]], dict[str, Tensor]]:
    """`augment_steps_with_shifts` of a window's frame stacks 0 .. steps-1, from its frames:
    frames[cam] (B, L, C, H, W), uint8 (x / 255) or float; stacks in `dtype` (None: float32 for
    uint8 frames, else the frames'). The same draws and values as stacking, then cropping, with
    the crops cut straight from the frames (`layers.random_shift_stacks`)."""
    if not enabled or pad <= 0:
        stacks = {cam: window_stacks(x, steps, stack, dtype) for cam, x in frames.items()}
        return augment_steps_with_shifts(stacks, pad, enabled)
    out, shifts = {}, {}
    for cam, x in frames.items():
        out[cam], shifts[cam] = random_shift_stacks(x, steps, stack, pad, dtype)
    return out, shifts


def bc_loss(
    model: WorldModel, images: dict[str, Tensor], state: Tensor, action: Tensor, valid: Tensor
) -> Tensor:
    """images[cam]: (B, F*C, H, W) augmented; state (B, D); action (B, A); valid (B,)."""
    z = model.encode(images, state, which="bc")
    a = model.pi_bc(z)
    per_sample = F.mse_loss(a, action, reduction="none").mean(-1)
    return (per_sample * valid).sum() / valid.sum().clamp_min(1)


@torch.no_grad()
def td_targets(
    model: WorldModel,
    target: WorldModel,
    z_bc_next: Tensor,
    z_next: Tensor,
    reward: Tensor,
    generator: torch.Generator | None = None,
) -> Tensor:
    """y_i = r + gamma * min_k Qbar_i^k(z'_i, pi_i(z'_i, sigma)) for every critic i -> (K, B).

    Critic 0 (BC) bootstraps on the BC latent with the BC actor, so it learns the value of the
    frozen BC policy; critic i >= 1 on the learned latent with its own actor pi_i. With
    `cfg.critic_target == "ensemble_min"` critic i >= 1 bootstraps on the min over the heads of
    *every* learned critic at pi_i's action: where the data do not pin the value down the
    critics disagree and the target takes the lowest, so an actor that leaves the data cannot
    raise its own critic's target alone. (Tried against the learned critics' inflation measured
    in `docs/results/actor_collapse_checks.csv`; it did not prevent the collapse on the incline
    push: `docs/results/tuning_runs.csv`.)"""
    cfg = model.cfg
    k, b = cfg.ensemble_size, reward.shape[0]
    z = torch.cat([z_bc_next[None], z_next[None].expand(k - 1, -1, -1)], 0)  # (K, B, L)
    a = model.pi(z, slice(None), cfg.actor_std, generator)  # actor i on latent i
    if cfg.critic_target != "ensemble_min" or k <= 2:
        q = target.q(z.repeat_interleave(2, 0), a.repeat_interleave(2, 0)).reshape(k, 2, b).min(1).values
        return reward[None] + cfg.discount * q  # (K, B)
    q_bc = target.q_bc(z[0], a[0]).min(0).values
    kl = k - 1  # every learned head on every learned actor's action: (2 Kl, Kl * B) -> (Kl, B)
    z_all = z_next.repeat(kl, 1)[None].expand(2 * kl, -1, -1)
    a_all = a[1:].reshape(1, kl * b, -1).expand(2 * kl, -1, -1)
    q_learned = target.q_learned(z_all, a_all).reshape(2 * kl, kl, b).min(0).values
    return reward[None] + cfg.discount * torch.cat([q_bc[None], q_learned], 0)


def world_model_loss(
    model: WorldModel,
    target: WorldModel,
    seq: Sequence,
    weights: Tensor | None,
    train_encoder: bool,
    train_actors: bool,
    bc_latents: Tensor | None = None,
    actor_bc_weight: float = 0.0,
) -> tuple[Tensor, dict[str, Tensor]]:
    """The MoDem-V2 model objective (+ actor losses). Returns (loss, info with per-sample
    'priority' for PER). `bc_latents` (H+1, B, L): the frozen BC encoder's latents of the
    window, when the caller has them (else computed here, from the augmented frames).
    `actor_bc_weight`: weight of the actors' pull towards the batch's actions (`actor_loss`)."""
    cfg = model.cfg
    k, horizon, b = cfg.ensemble_size, seq.action.shape[0], seq.action.shape[1]

    def step(t: int) -> dict[str, Tensor]:
        return {c: v[t] for c, v in seq.images.items()}

    # One encoder pass per step: latents are per row, so this equals one pass over the window,
    # and each step's crops stay the buffer `augment_steps` made. One (H * B)-row batch of them
    # would be a buffer above glibc's mmap threshold (31 MB at 64 px, batch 64), mapped and
    # faulted in afresh at every update; the convolutions cost the same per image at 64 and 320
    # rows in a one-thread profile of the online loop (2-core AVX2 CPU).
    with torch.no_grad():
        if bc_latents is None:
            bc_latents = torch.stack([model.encode(step(t), seq.state[t], "bc") for t in range(horizon + 1)])
        z_bc = bc_latents
        next_z = torch.stack([target.encode(step(t), seq.state[t], "learned") for t in range(1, horizon + 1)])
    z = model.encode(step(0), seq.state[0], which="learned")
    if not train_encoder:
        z = z.detach()
    # The latent rollout is the only sequential part; every other term is a function of (t, b)
    # and is evaluated for all H steps at once, as (H * B)-row batches.
    zs, r_hat = [z], []
    for t in range(horizon):
        z, r_t = model.next(z, seq.action[t])
        zs.append(z)
        r_hat.append(r_t)
    z_roll, r_hat = torch.stack(zs), torch.stack(r_hat)  # (H+1, B, L), (H, B)
    rows = horizon * b
    a = seq.action.reshape(1, rows, -1)
    # Every critic head in one call: the BC critic's two heads on the BC latents, the learned
    # critics' on the rollout (`q_bc` and `q_learned` in one pass, so each critic parameter's
    # gradient is one tensor, not a slice's scattered into a zero-filled copy per call).
    z_heads = torch.cat(
        [
            z_bc[:horizon].reshape(1, rows, -1).expand(2, -1, -1),
            z_roll[:horizon].reshape(1, rows, -1).expand(2 * (k - 1), -1, -1),
        ]
    )
    q = model.q(z_heads, a.expand(2 * k, -1, -1)).reshape(k, 2, horizon, b)
    y = td_targets(
        model, target, z_bc[1:].reshape(rows, -1), next_z.reshape(rows, -1), seq.reward.reshape(rows)
    )
    if seq.returns is not None:  # cfg.value_floor == 'return': no target below what was earned
        y = torch.maximum(y, seq.returns.reshape(1, rows).to(y.dtype))
    y = y.reshape(k, 1, horizon, b)
    rho = torch.tensor([cfg.rho**t for t in range(horizon)], dtype=z.dtype, device=z.device)
    w = rho[:, None] * seq.valid.to(z.dtype)  # (H, B)
    clamp = cfg.loss_clamp
    consistency = (w * ((z_roll[1:] - next_z) ** 2).mean(-1).clamp(max=clamp)).sum(0)
    reward_loss = (w * ((r_hat - seq.reward) ** 2).clamp(max=clamp)).sum(0)
    td = ((q - y) ** 2).sum(1).mean(0)  # mean over critics of the sum over two heads: (H, B)
    value_loss = (w * td.clamp(max=clamp)).sum(0)
    # PER priority from the learned critics only (the BC critic scores another policy).
    priority = (w * (q[1:] - y[1:]).detach().abs().mean((0, 1))).sum(0)
    per_sample = (
        cfg.consistency_coef * consistency + cfg.reward_coef * reward_loss + cfg.value_coef * value_loss
    )
    if weights is None:
        weights = torch.ones(b, device=z.device)
    # 1/H as the official gradient hook: the loss does not grow with the horizon.
    model_loss = (weights * per_sample).mean() / horizon
    info = {
        "consistency_loss": (consistency.mean() / horizon).detach(),
        "reward_loss": (reward_loss.mean() / horizon).detach(),
        "value_loss": (value_loss.mean() / horizon).detach(),
        "model_loss": model_loss.detach(),
        "priority": priority.clamp(max=cfg.loss_clamp),
    }
    loss = model_loss
    if train_actors:
        pull_to = actor_pull_targets(model, seq, z_bc[:horizon])
        pi = actor_loss(model, z_roll.detach(), pull_to, seq.valid, actor_bc_weight)
        info["pi_loss"] = pi.detach()
        loss = loss + pi
    return loss, info


@torch.no_grad()
def actor_pull_targets(model: WorldModel, seq: Sequence, z_bc: Tensor) -> Tensor:
    """The actions the actors' pull pulls towards (`cfg.actor_pull_target`) -> (H, B, A).
    z_bc: (H, B, L) the BC latents of the window's first H observations."""
    target = model.cfg.actor_pull_target
    if target == "replay":
        return seq.action
    bc = model.pi_bc(z_bc.reshape(-1, z_bc.shape[-1])).reshape(seq.action.shape)
    if target == "bc_actor":  # the frozen BC actor's action at each window state
        return bc
    if seq.success is None:
        raise ValueError("actor_pull_target='successes': the sequence carries no episode success")
    return torch.where(seq.success[None, :, None], seq.action, bc)


def actor_loss(
    model: WorldModel,
    zs: Tensor,
    actions: Tensor | None = None,
    valid: Tensor | None = None,
    bc_weight: float = 0.0,
) -> Tensor:
    """Sum over learned actors i of sum_t rho^t * -mean_B min_k Q_i^k(z_t, pi_i(z_t, sigma)), with
    `bc_weight` > 0: + bc_weight * mean_B ||pi_i(z_t) - a_t||^2 over the steps with a batch
    action a_t (the window's actions; padded steps excluded), Q scaled by its batch mean |Q|.

    zs: (T, B, L) detached latents; actions (H, B, A), valid (H, B). The critics' weights enter
    as constants, and member i of the actor ensemble only ever meets member i of the critic
    ensemble, so no gradient flows from critic j into actor i != j, and none into the BC actor.

    Why the pull (0 = the paper's loss): a critic fitted on ten demos and the noisy BC policy's
    data extrapolates freely off those actions, and an unregularised actor follows it to the
    action bounds within a thousand updates (measured on the incline push: every learned actor
    at y = -1 in every state, the model branch then 0.00 success and violent), long before the
    planner's own data could correct the critic. With the Q term scaled by mean |Q| (as TD3+BC),
    the weight is a ratio that does not depend on the reward scale."""
    cfg = model.cfg
    kl, t, b = cfg.num_learned, zs.shape[0], zs.shape[1]
    z = zs.reshape(1, t * b, -1).expand(kl, -1, -1)
    mu_all = model.pi_learned(z)  # noise-free proposals (Kl, T*B, A), also what the pull reads
    a = truncated_noise_action(mu_all, cfg.actor_std, cfg.noise_clip)  # = pi_learned(z, actor_std)
    q, magnitude = actor_values(model, zs.reshape(t * b, -1), a)
    q, magnitude = q.reshape(kl, t, b), magnitude.reshape(kl, t, b)
    rho = cfg.rho ** torch.arange(t, device=zs.device, dtype=q.dtype)
    if bc_weight <= 0.0 or actions is None:
        return -(rho[None, :, None] * q).mean(-1).sum()
    scale = magnitude.detach().abs().mean((1, 2), keepdim=True).clamp_min(1e-3)  # per actor
    h = actions.shape[0]
    mu = mu_all[:, : h * b].reshape(kl, h, b, -1)
    mask = (valid if valid is not None else torch.ones_like(actions[..., 0], dtype=torch.bool)).to(q.dtype)
    pull = ((mu - actions[None]) ** 2).sum(-1) * mask[None]  # (Kl, H, B)
    pull = pull.sum(-1) / mask.sum(-1).clamp_min(1.0)[None]  # (Kl, H)
    objective = -(rho[None, :, None] * q / scale).mean(-1)  # (Kl, T)
    objective[:, :h] = objective[:, :h] + bc_weight * rho[None, :h] * pull
    return objective.sum()


def actor_values(model: WorldModel, z: Tensor, a: Tensor) -> tuple[Tensor, Tensor]:
    """What each learned actor maximises at its actions a (Kl, N, A) from latents z (N, L),
    with the critics' weights as constants -> (value (Kl, N), magnitude (Kl, N)): the value's
    scale, for the pull's normalisation (`cfg.actor_objective`):

    * 'own_critic': min of critic i's two heads at actor i's action (the magnitude is the value);
    * 'ensemble_rank': the planner's ranking value (`planner.rank_estimates`) over the heads of
      every learned critic at actor i's action; the magnitude is their mean, so a penalised
      value near 0 does not inflate the pull's normalisation."""
    cfg = model.cfg
    kl, n = cfg.num_learned, z.shape[0]
    if cfg.actor_objective == "own_critic" or kl == 1:
        zk = z[None].expand(2 * kl, -1, -1)
        q = model.q_learned(zk, a.repeat_interleave(2, 0), detach_params=True).reshape(kl, 2, n).min(1).values
        return q, q
    heads = 2 * kl  # every learned head on every actor's actions: (2 Kl, Kl * N) -> (2 Kl, Kl, N)
    z_all = z.repeat(kl, 1)[None].expand(heads, -1, -1)
    a_all = a.reshape(1, kl * n, -1).expand(heads, -1, -1)
    q = model.q_learned(z_all, a_all, detach_params=True).reshape(heads, kl, n)
    return rank_estimates(model, q), q.mean(0)
