"""MoDem-V2 planning (Algorithm 1) as a pure function.

`plan(model, images, state, settings, planner_state, generator)` -> (action, new planner_state,
info). It reads the networks of `model` but changes nothing; all randomness comes from
`generator`, so a seeded generator gives reproducible actions. Branches:

* actor   (seeding, `bc` method): the BC actor pi_0 (+ truncated noise when exploring).
* BC      (probability 1 - alpha): N actions sampled from pi_0 around z_bc, scored by the BC critic
          Q_0 alone (one step, no model rollout; the dynamics are never called).
* model   (probability alpha), policy-centred: N trajectories split evenly over the learned actors,
          each rolled out H steps through d with a_t ~ pi_i(z_t); return sum_t gamma^t R +
          gamma^H Q where critic i scores only the terminal actions of the *other* actors;
          ranked by w_min*min + w_mean*mean + w_std*std over the 2(K-1) estimates.
* model, gaussian (MoDem v1): 95% N(mean, std^2) samples (mean warm-started from the previous
          step's shifted mean, std starting at prior_std) + 5% pi_1 rollouts, MPPI with momentum.

Both planning branches keep the top elites (the BC branch: every sample), weight them by
softmax(temperature * (v - v_max)) (the BC branch within a trust region around pi_0); while
exploring they sample one elite (the model branch adds noise with the elites' std, >=
exploration_std), or with `exploration='planned_mean'` take the deterministic action plus noise of
a fixed std; in deterministic mode they return the weighted elite mean (the BC branch:
pi_0 plus the weights' shift of the samples' mean). Non-finite values never win and a
non-finite action is replaced by the BC actor's action (counted in `info.nan_fallbacks`).

Precision: `planning_model.planning_copy` makes a bf16 model to plan with; given the float32 model as `reference`,
the trajectories ranked around the elite boundary are re-evaluated in float32 with the same noise
(`cfg.planner_rescore`, policy-centred sampling), so the elite set is the float32 planner's.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import torch
from torch import Tensor

from lerobot_modem.policy.layers import truncated_noise_action
from lerobot_modem.policy.planning_model import terminal_q
from lerobot_modem.policy.world_model import WorldModel

# Values that are not finite are replaced by this (finite, so softmax stays defined).
_INVALID_VALUE = -1e9


@dataclass(frozen=True)
class PlanSettings:
    """Per-call planning settings, derived from the config and the schedules at the env step."""

    mode: str = "plan"
    """'plan' (Algorithm 1) or 'actor' (the BC actor only: seeding and the `bc` method)."""
    alpha: float = 1.0
    """Probability of the model branch (agency transfer)."""
    horizon: int = 5
    deterministic: bool = False
    """No exploration noise, weighted elite mean instead of a sampled elite."""
    bc_min_ess: float | None = None
    """The BC branch's trust region at this step (None: the config's `bc_branch_min_ess`)."""


@dataclass
class PlannerState:
    """What planning carries from one control step to the next (reset at episode start)."""

    mean: Tensor | None = None
    """(B, H_max, A) MPPI mean of the previous step (gaussian sampler warm start)."""
    use_model: Tensor | None = None
    """(B,) bool: the branch drawn at the episode's first planned step (`agency_draw='episode'`)."""


@dataclass
class PlanInfo:
    used_model: Tensor
    """(B,) bool: which rows took the model branch."""
    actor_only: bool = False
    """The BC actor acted alone (seeding, the `bc` method): no planning branch ran."""
    nan_fallbacks: int = 0
    """Rows whose planned action was non-finite and were replaced by the BC action."""
    candidates: Tensor | None = None
    """(b, N, A) first actions of the last planning branch evaluated (diagnostics, tests)."""
    prior_mask: Tensor | None = None
    """(N,) True for the gaussian sampler's prior samples."""
    initial_mean: Tensor | None = None
    """(b, h, A) mean the gaussian sampler started from (the shifted warm start)."""
    values: dict[str, Tensor] = field(default_factory=dict)
    rescored: int = 0
    """Trajectories re-evaluated in float32 at the elite boundary (bf16 planning, see `plan`)."""

    def branch(self, row: int = 0) -> str:
        """Which part of the agent chose row `row`'s action: 'actor', 'bc' or 'model' (the
        online dataset's `policy_branch`)."""
        if self.actor_only:
            return "actor"
        return "model" if bool(self.used_model[row]) else "bc"


def _rows(images: dict[str, Tensor], state: Tensor, rows: Tensor) -> tuple[dict[str, Tensor], Tensor]:
    if rows.all():  # (the usual case: no copy of the image stacks)
        return images, state
    return {k: v[rows] for k, v in images.items()}, state[rows]


@torch.no_grad()
def plan(
    model: WorldModel,
    images: dict[str, Tensor],
    state: Tensor,
    settings: PlanSettings,
    planner_state: PlannerState | None = None,
    generator: torch.Generator | None = None,
    reference: WorldModel | None = None,
) -> tuple[Tensor, PlannerState, PlanInfo]:
    """One control step of Algorithm 1 for a batch of B observations -> actions (B, A) in [-1, 1].

    `reference`: the float32 model a lower-precision `model` was copied from (`planning_copy`).
    A BC branch with its own temperature then runs on it (in float32), and the
    `cfg.planner_rescore` policy-centred trajectories ranked nearest the elite boundary are
    evaluated again in float32 with the same noise, so bf16's rounding (about 0.5% of a value,
    as large as the gap between neighbouring ranks there) does not decide which trajectories
    are elites."""
    cfg = model.cfg
    planner_state = planner_state or PlannerState()
    images = {k: v.float() for k, v in images.items()}
    state = state.float()
    batch, device = state.shape[0], state.device
    action = torch.zeros(batch, model.action_dim, device=device)

    drawn = planner_state.use_model
    if settings.mode == "actor" or not cfg.use_planner:
        use_model = torch.zeros(batch, dtype=torch.bool, device=device)
    elif cfg.agency_draw == "episode" and drawn is not None and drawn.shape == (batch,):
        use_model = drawn  # (alpha may have moved since: the episode keeps the branch it drew)
    else:
        use_model = _draw_branch(settings.alpha, batch, device, generator)
        if cfg.agency_draw == "episode":
            drawn = use_model
    info = PlanInfo(used_model=use_model, actor_only=settings.mode == "actor" or not cfg.use_planner)
    new_state = PlannerState(mean=planner_state.mean, use_model=drawn)

    # With its own (sharp) temperature the BC branch runs in float32 whatever the planner's
    # dtype (one small pass): bf16's 8 mantissa bits round Q_0's values (about 1 apart in 128)
    # below the hundredths between pi_0's samples, so the weights tie and the branch could not
    # use what Q_0 has learned (measured on a planar-push run planning in bf16: every training
    # episode identical whatever the BC branch's temperature). At the shared temperature its
    # weights are uniform to ~1e-4 anyway, and it stays in the planner's dtype, as the BC actor.
    sharp_bc = reference is not None and cfg.bc_branch_temperature is not None and not info.actor_only
    bc_model = reference if sharp_bc else model
    if (~use_model).any():
        rows = ~use_model
        z_bc = bc_model.encode(*_rows(images, state, rows), which="bc")
        if info.actor_only:
            std = 0.0 if settings.deterministic else bc_noise_std(cfg)
            action[rows] = bc_model.pi_bc(z_bc, std, generator).float()
        else:
            action[rows] = _bc_branch(bc_model, z_bc, settings, generator, info)
    if use_model.any():
        rows = use_model
        z_full = model.encode(*_rows(images, state, rows), which="learned", dtype=torch.float32)
        z = z_full.to(model.dtype)
        if cfg.sampling == "policy":
            rescore = None
            if reference is not None and reference is not model and cfg.planner_rescore > 0:
                rescore = (reference, z_full)
            pi0 = None
            if cfg.model_branch_first_action == "bc_actor":  # in float32 where there is a reference
                bc_net = reference if reference is not None else model
                pi0 = bc_net.pi_bc(bc_net.encode(*_rows(images, state, rows), which="bc")).float()
            action[rows] = _policy_branch(model, z, settings, generator, info, rescore, pi0)
        else:
            warm = planner_state.mean is not None and planner_state.mean.shape[0] == batch
            prev = planner_state.mean[rows] if warm else None
            action[rows], mean = _gaussian_branch(model, z, prev, settings, generator, info)
            full = torch.zeros(batch, cfg.horizon, model.action_dim, device=device)
            if planner_state.mean is not None and planner_state.mean.shape == full.shape:
                full.copy_(planner_state.mean)
            full[rows] = 0.0
            full[rows, : mean.shape[1]] = mean
            new_state.mean = full

    bad = ~torch.isfinite(action).all(dim=-1)
    if bad.any():
        # The BC actor is the safe fallback: it is what the agent started from.
        z_bc = model.encode(*_rows(images, state, bad), which="bc")
        action[bad] = model.pi_bc(z_bc).float()
        info.nan_fallbacks = int(bad.sum())
        if not torch.isfinite(action).all():
            raise FloatingPointError(
                "MoDem-V2 planner: the planned action and the BC fallback are both non-finite; "
                "the model weights are broken. Refusing to send an action."
            )
    return action.clamp(-1.0, 1.0), new_state, info


def _draw_branch(alpha: float, batch: int, device, generator) -> Tensor:
    """(B,) bool: which rows the model branch acts, each with probability alpha (agency transfer;
    alpha 0 and 1 take no random numbers)."""
    if alpha >= 1.0:
        return torch.ones(batch, dtype=torch.bool, device=device)
    if alpha <= 0.0:
        return torch.zeros(batch, dtype=torch.bool, device=device)
    return torch.rand(batch, device=device, generator=generator) < alpha


def _sanitize(values: Tensor, actions: Tensor) -> Tensor:
    """Non-finite values (or values of non-finite actions) can never be elites."""
    ok = torch.isfinite(values) & torch.isfinite(actions).flatten(2).all(-1)
    return torch.where(ok, values, torch.full_like(values, _INVALID_VALUE))


def _select(
    values: Tensor,
    first: Tensor,
    settings: PlanSettings,
    model: WorldModel,
    generator,
    num_elites: int | None = None,
    min_ess: float = 0.0,
    centre: Tensor | None = None,
    final_noise: bool = True,
    planned_noise_std: float | None = None,
    temperature: float | None = None,
) -> Tensor:
    """Elites -> softmax weights -> sampled elite + noise (explore) or weighted mean (deterministic).

    values: (b, N) float32; first: (b, N, A) first actions; `num_elites` (default: the config's);
    `min_ess` > 0: per row, the temperature is lowered until the weights' effective sample size
    is at least that fraction of the elites (see `trust_region_temperature`). `centre` (b, A):
    the action the samples were drawn around; the deterministic action is then centre + the
    weighted mean's shift from the samples' plain mean, so equal values give exactly `centre`
    (the plain mean of N noisy samples is off by ~std / sqrt(N) in a random direction every
    step, a jitter that measurably cost a closed-loop BC policy success). `final_noise`: while
    exploring, add noise with the elites' std (>= exploration_std) to the sampled elite.
    With `cfg.exploration == 'planned_mean'` exploring is the deterministic action plus truncated
    noise of std `planned_noise_std` (default: exploration_std). `temperature`: the inverse
    temperature (default: the config's)."""
    cfg = model.cfg
    values = _sanitize(values, first)
    k = min(cfg.num_elites if num_elites is None else num_elites, values.shape[1])
    elite_v, elite_a = _elites(values, first, k)
    elite_a = elite_a.float()
    temperature = cfg.temperature if temperature is None else temperature
    if min_ess > 0.0:
        temperature = trust_region_temperature(elite_v, temperature, min_ess)
    w = torch.softmax(temperature * (elite_v - elite_v[:, :1]), dim=1)
    mean, std = _weighted_mean_std(w, elite_a, cfg)
    invalid_rows = (elite_v[:, 0] <= _INVALID_VALUE) | ~torch.isfinite(mean).all(-1)
    if settings.deterministic or cfg.exploration == "planned_mean":
        out = mean if centre is None else centre.float() + mean - first.float().mean(1)
        if not settings.deterministic:
            std_out = cfg.exploration_std if planned_noise_std is None else planned_noise_std
            out = truncated_noise_action(out, std_out, cfg.noise_clip, generator)
    else:
        pick = torch.multinomial(w, 1, generator=generator).squeeze(1)
        out = elite_a[torch.arange(out_rows := elite_a.shape[0], device=first.device), pick]
        if final_noise:
            out = out + std * torch.randn(out_rows, first.shape[-1], device=first.device, generator=generator)
    # Rows with no valid candidate are handed to the NaN fallback of plan().
    return _invalidate(out.clamp(-1.0, 1.0), invalid_rows)


def _elites(values: Tensor, candidates: Tensor, k: int) -> tuple[Tensor, Tensor]:
    """The top-k values (b, N) -> (b, k) and their candidates (b, N, ...) -> (b, k, ...)."""
    elite_v, elite_i = values.topk(k, dim=1)
    trailing = candidates.shape[2:]
    index = elite_i.reshape(*elite_i.shape, *(1,) * len(trailing)).expand(*elite_i.shape, *trailing)
    return elite_v, candidates.gather(1, index)


def _weighted_mean_std(w: Tensor, elite_a: Tensor, cfg) -> tuple[Tensor, Tensor]:
    """Weights w (b, k) over elites (b, k, ...) -> their weighted mean and std (b, ...), the std
    clamped to [exploration_std, prior_std] (the spread of the final noise / the next MPPI fit)."""
    w = w.reshape(*w.shape, *(1,) * (elite_a.dim() - 2))
    mean = (w * elite_a).sum(1)
    std = ((w * (elite_a - mean[:, None]) ** 2).sum(1)).sqrt().clamp(cfg.exploration_std, cfg.prior_std)
    return mean, std


def effective_sample_size(w: Tensor) -> Tensor:
    """(sum w)^2 / sum w^2 over the last dim: N for uniform weights, 1 for a single winner."""
    return w.sum(-1) ** 2 / (w**2).sum(-1).clamp_min(1e-30)


def trust_region_temperature(values: Tensor, temperature: float, min_ess: float, steps: int = 30) -> Tensor:
    """(b, 1) inverse temperatures: per row, `temperature`, or the largest smaller one whose
    softmax weights over `values` (b, N) keep an effective sample size >= min_ess * N.

    A trust region for the BC branch: the weighted samples stay close to pi_0's own
    distribution (for Gaussian samples and a linear Q, ESS / N = exp(-shift^2 / sigma^2), so
    min_ess = 0.9 bounds the mean's shift by 0.32 sigma per direction), however sharp the action
    dependence of an early Q_0 is; where Q_0 is flat the full temperature applies. Found by
    bisection (the ESS falls monotonically as the inverse temperature grows)."""
    n = values.shape[-1]
    centred = values - values.max(dim=-1, keepdim=True).values
    lo = torch.zeros(values.shape[0], 1, device=values.device, dtype=values.dtype)
    hi = torch.full_like(lo, temperature)
    ok = effective_sample_size(torch.softmax(hi * centred, dim=-1)) >= min_ess * n
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        good = (effective_sample_size(torch.softmax(mid * centred, dim=-1)) >= min_ess * n)[:, None]
        lo, hi = torch.where(good, mid, lo), torch.where(good, hi, mid)
    return torch.where(ok[:, None], torch.full_like(lo, temperature), lo)


def _invalidate(out: Tensor, invalid_rows: Tensor) -> Tensor:
    """Rows with no valid candidate become NaN, which plan() replaces by the BC action."""
    return torch.where(invalid_rows[:, None], torch.full_like(out, float("nan")), out)


def bc_noise_std(cfg) -> float:
    """Std of the BC policy's exploration around pi_0 (seeding, BC branch samples)."""
    return cfg.actor_std if cfg.bc_noise_std is None else cfg.bc_noise_std


def _bc_branch(model: WorldModel, z_bc: Tensor, settings: PlanSettings, generator, info: PlanInfo) -> Tensor:
    """N one-step actions around pi_0(z_bc), scored by min(Q_0^1, Q_0^2)(z_bc, a) (or the lower
    confidence bound of `bc_branch_value_std_weight`, `bc_branch_values`), weighted by
    softmax over `bc_branch_elites` of them (default: all, as the paper's Algorithm 1).

    Why not the official top-64: with an early, unsure Q_0 a hard top-12.5% moves every action
    ~1.6 sigma along grad_a Q_0, which made the BC policy worse and less safe (measured on the
    64 px planar push: BC actor 0.27 success / 0 violations, this branch with top-64 0.00 / 8,
    with all samples 0.20 / 0). Over all samples, an unsure (flat) Q_0 gives ~uniform weights,
    i.e. pi_0's own action; a Q_0 that has learned differences moves the action by them."""
    cfg = model.cfg
    b, n = z_bc.shape[0], cfg.num_samples
    pi0 = model.pi_bc(z_bc)
    samples = truncated_noise_action(
        pi0[:, None].expand(b, n, -1), bc_noise_std(cfg), cfg.noise_clip, generator
    )
    q = model.q_bc(z_bc[:, None].expand(b, n, -1).reshape(b * n, -1), samples.reshape(b * n, -1)).float()
    values = bc_branch_values(q, cfg.bc_branch_value_std_weight).reshape(b, n)
    info.candidates, info.values["bc"] = samples.float(), values
    k = n if cfg.bc_branch_elites is None else cfg.bc_branch_elites
    # While exploring, the picked sample is pi_0 + the BC noise, the seeding policy's own
    # distribution: the model branch's final noise on top would explore more violently than
    # seeding did (measured on the incline push: no success and ~20 violations per training
    # episode with it, vs 3 of 19 successes and ~13 violations while seeding).
    return _select(
        values, samples, settings, model, generator, k,
        cfg.bc_branch_min_ess if settings.bc_min_ess is None else settings.bc_min_ess, pi0,
        final_noise=False, planned_noise_std=bc_noise_std(cfg), temperature=cfg.bc_branch_temperature,
    )  # fmt: skip


def bc_branch_values(q: Tensor, std_weight: float | None) -> Tensor:
    """Q_0's two heads' values (2, M) -> the BC branch's score of each sample (M,): their min
    (`std_weight` None, the official code) or mean + std_weight * their unbiased std (a lower
    confidence bound, as the model branch's mean - 10 std; the min is the bound at -1/sqrt(2))."""
    if std_weight is None:
        return q.min(0).values
    return q.mean(0) + std_weight * q.std(0, unbiased=True)


def _terminal_estimates(
    model: WorldModel, z_h: Tensor, returns: Tensor, discount_h: float, generator, noise: Tensor | None = None
) -> Tensor:
    """The 2(K-1) value estimates G + gamma^H q_{i,k} of each trajectory.

    z_h: (M, latent); returns: (M,). Every learned actor j proposes a_j = pi_j(z_H); head k of
    learned critic i scores max_{j != i} Q_i^k(z_H, a_j) — critic i never scores the actions of
    the actor it was used to optimise (with one learned pair the exclusion is disabled).
    `noise` (Kl, M, A): the actors' exploration noise, instead of drawing it from `generator`."""
    cfg = model.cfg
    kl = cfg.num_learned
    a = model.pi_learned(z_h[None].expand(kl, -1, -1), cfg.actor_std, generator, noise)  # (Kl, M, A)
    if kl == 1:
        others = torch.zeros(1, 1, dtype=torch.long, device=z_h.device)
    else:
        others = torch.tensor(
            [[j for j in range(kl) if j != i] for i in range(kl)], dtype=torch.long, device=z_h.device
        )
    a_heads = a[others].repeat_interleave(2, dim=0)  # (2Kl, J, M, A): heads 2i, 2i+1 -> critic i
    q = terminal_q(model, z_h, a_heads, model.learned_heads, cfg.planner_chunk_rows).float()  # (2Kl, J, M)
    return returns[None] + discount_h * q.max(dim=1).values  # (2Kl, M)


def rank_estimates(model: WorldModel, estimates: Tensor) -> Tensor:
    """The ranking value of value estimates (E, ...) -> (...): w_min * min + w_mean * mean +
    w_std * std over the E estimates (the method's `value_*_weight`s)."""
    cfg = model.cfg
    std = estimates.std(0, unbiased=True) if estimates.shape[0] > 1 else torch.zeros_like(estimates[0])
    return (
        cfg.value_min_weight * estimates.min(0).values
        + cfg.value_mean_weight * estimates.mean(0)
        + cfg.value_std_weight * std
    )


def _policy_branch(
    model: WorldModel,
    z: Tensor,
    settings: PlanSettings,
    generator,
    info: PlanInfo,
    rescore: tuple[WorldModel, Tensor] | None = None,
    pi0: Tensor | None = None,
) -> Tensor:
    """Policy-centred rollouts: N/(K-1) trajectories per learned actor, a_t ~ pi_i(z_t).

    `rescore`: (float32 reference model, float32 latent) to re-evaluate the trajectories at the
    elite boundary with (see `plan`). `pi0` (b, A) float32, the BC actor's action, with
    `cfg.model_branch_first_action == 'bc_actor'`: every trajectory's first action is drawn
    around it instead (the BC policy's noise, `bc_noise_std`), the later ones from the learned
    actors, and the soft selection is centred at it."""
    cfg = model.cfg
    b, kl, latent, a_dim = z.shape[0], cfg.num_learned, z.shape[-1], model.action_dim
    n = cfg.num_samples // kl
    z_0 = z[None, :, None].expand(kl, b, n, latent).reshape(kl * b * n, latent)  # actor-major rows
    noise, actions = [], []
    if pi0 is not None:
        first_bc = truncated_noise_action(
            pi0[None, :, None].expand(kl, b, n, a_dim), bc_noise_std(cfg), cfg.noise_clip, generator
        ).reshape(kl, b * n, a_dim)

    def learned_actors(t: int, z_t: Tensor) -> Tensor:
        # The noise is drawn here (as pi would draw it) and kept, so a re-score can replay it.
        if t == 0 and pi0 is not None:  # kept in float32: a re-score replays these very actions
            noise.append(None)
            actions.append(first_bc)
            return first_bc.reshape(-1, a_dim).to(z_t.dtype)
        noise.append(_actor_noise((kl, b * n, a_dim), z.device, generator, cfg.actor_std))
        actions.append(model.pi_learned(z_t.view(kl, b * n, latent), cfg.actor_std, noise=noise[-1]))
        return actions[-1].reshape(-1, a_dim)

    z_h, returns, discount = _discounted_rollout(model, z_0, settings.horizon, learned_actors)
    first = actions[0]  # (Kl, b*n, A)
    noise.append(_actor_noise((kl, kl * b * n, a_dim), z.device, generator, cfg.actor_std))
    estimates = _terminal_estimates(model, z_h, returns, discount, None, noise[-1])
    # Samples are actor-major (Kl, b, n); the selection wants (b, Kl * n).
    values = rank_estimates(model, estimates).reshape(kl, b, n).permute(1, 0, 2).reshape(b, kl * n)
    if rescore is not None:
        given = None if pi0 is None else first
        values = _rescore_boundary(*rescore, values, noise, settings.horizon, info, given)
    first = first.reshape(kl, b, n, a_dim).permute(1, 0, 2, 3).reshape(b, kl * n, a_dim)
    info.candidates, info.values["model"] = first.float(), values
    if cfg.model_branch_min_ess > 0:
        # soft selection within a trust region around the learned actors' own (noise-free) mean
        # (or the BC actor's action, which the first actions were then drawn around)
        centre = pi0 if pi0 is not None else model.pi_learned(z[None].expand(kl, -1, -1)).float().mean(0)
        return _select(values, first, settings, model, generator, kl * n, cfg.model_branch_min_ess, centre)
    return _select(values, first, settings, model, generator)


def _actor_noise(shape: tuple[int, ...], device: torch.device, generator, std: float) -> Tensor | None:
    """The standard normal draw `truncated_noise_action` makes (None when the actors are noiseless)."""
    return torch.randn(shape, device=device, generator=generator) if std > 0 else None


def _rescore_boundary(
    reference: WorldModel,
    z: Tensor,
    values: Tensor,
    noise: list[Tensor | None],
    horizon: int,
    info: PlanInfo,
    first: Tensor | None = None,
) -> Tensor:
    """Re-evaluate in float32 the `planner_rescore` trajectories ranked around the elite
    boundary: same start latent z (b, latent), same actors' noise (`noise`: one (Kl, b*n, A)
    per step, then the terminal proposals' (Kl, Kl*b*n, A)), so each gets the value the float32
    planner would give it. values: (b, Kl*n) in the selection layout -> values with those replaced.
    `first` (Kl, b*n, A): the trajectories' given first actions (drawn around the BC actor)."""
    cfg = reference.cfg
    b, total = values.shape
    kl, n = cfg.num_learned, total // cfg.num_learned
    w = min(cfg.planner_rescore, total)
    k = min(cfg.num_elites, total)
    lo = max(0, min(k - w // 2, total - w))
    idx = values.argsort(dim=1, descending=True)[:, lo : lo + w]  # (b, w) sample indices
    actor, row = (idx // n).reshape(-1), (torch.arange(b, device=z.device)[:, None] * n + idx % n).reshape(-1)
    m = len(actor)
    pick = torch.arange(m, device=z.device)

    def own_actor(t: int, z_t: Tensor) -> Tensor:
        if t == 0 and first is not None:
            return first[actor, row].to(z_t.dtype)
        # every learned actor on every row, then each row's own actor (5x a small actor pass
        # instead of one weight gather per row)
        mu = reference.pi_learned(z_t[None].expand(kl, -1, -1))[actor, pick]
        eps = None if noise[t] is None else noise[t][actor, row]
        return truncated_noise_action(mu, cfg.actor_std, cfg.noise_clip, noise=eps)

    z_t, returns, discount = _discounted_rollout(reference, z.float()[row // n], horizon, own_actor)
    term = None if noise[-1] is None else noise[-1][:, actor * (b * n) + row]
    new = rank_estimates(reference, _terminal_estimates(reference, z_t, returns, discount, None, term))
    info.rescored = m
    return values.scatter(1, idx, new.reshape(b, w).to(values.dtype))


def _discounted_rollout(
    model: WorldModel, z: Tensor, horizon: int, action_at: Callable[[int, Tensor], Tensor]
) -> tuple[Tensor, Tensor, float]:
    """Roll latents z (M, latent) through d for `horizon` steps with a_t = action_at(t, z_t):
    -> (z_H, the discounted reward sum_t gamma^t R(z_t, a_t) (M,) in float32, gamma^H)."""
    returns = torch.zeros(z.shape[0], device=z.device)
    discount = 1.0
    for t in range(horizon):
        z, r = model.next(z, action_at(t, z))
        returns += discount * r.float()
        discount *= model.cfg.discount
    return z, returns, discount


def _rollout_given(model: WorldModel, z: Tensor, actions: Tensor, generator) -> Tensor:
    """Value of given action sequences. z: (M, latent); actions: (M, h, A) -> (M,) ranking value."""
    z_h, returns, discount = _discounted_rollout(
        model, z, actions.shape[1], lambda t, z_t: actions[:, t].to(z_t.dtype)
    )
    return rank_estimates(model, _terminal_estimates(model, z_h, returns, discount, generator))


def _gaussian_branch(
    model: WorldModel, z: Tensor, prev_mean: Tensor | None, settings: PlanSettings, generator, info: PlanInfo
) -> tuple[Tensor, Tensor]:
    """MoDem v1: MPPI over N(mean, std^2) prior samples plus pi_1-guided trajectories."""
    cfg = model.cfg
    b, latent, a_dim, h = z.shape[0], z.shape[-1], model.action_dim, settings.horizon
    n_prior, n_pol = cfg.num_prior_samples, cfg.num_policy_samples
    # Policy trajectories are drawn once per step; only the prior samples are refit.
    pol = []

    def pi_1(t: int, z_t: Tensor) -> Tensor:  # the first learned actor (v1 has one)
        pol.append(model.pi(z_t[None], slice(1, 2), cfg.actor_std, generator)[0])
        return pol[-1]

    _discounted_rollout(model, z[:, None].expand(b, n_pol, latent).reshape(b * n_pol, latent), h, pi_1)
    pol = [a.float() for a in pol]
    pol_actions = torch.stack(pol, 1).reshape(b, n_pol, h, a_dim)

    mean = torch.zeros(b, h, a_dim, device=z.device)
    if prev_mean is not None:
        # Warm start: the previous plan shifted by one control step (its first action was executed).
        shifted = torch.cat([prev_mean[:, 1:], torch.zeros_like(prev_mean[:, :1])], dim=1)
        mean = shifted[:, :h].float().clone()
    info.initial_mean = mean.clone()
    std = torch.full_like(mean, cfg.prior_std)
    z_all = z[:, None].expand(b, cfg.num_samples, latent).reshape(-1, latent)
    for _ in range(cfg.iterations):
        eps = torch.randn(b, n_prior, h, a_dim, device=z.device, generator=generator)
        prior = (mean[:, None] + std[:, None] * eps).clamp(-1.0, 1.0)
        actions = torch.cat([prior, pol_actions], dim=1)  # (b, N, h, A)
        values = _rollout_given(model, z_all, actions.reshape(-1, h, a_dim), generator).reshape(b, -1)
        values = _sanitize(values, actions)
        elite_v, elite_a = _elites(values, actions, min(cfg.num_elites, values.shape[1]))
        w = torch.softmax(cfg.temperature * (elite_v - elite_v[:, :1]), dim=1)
        new_mean, std = _weighted_mean_std(w, elite_a, cfg)
        mean = cfg.momentum * mean + (1.0 - cfg.momentum) * new_mean
    info.candidates = actions[:, :, 0]
    info.prior_mask = torch.arange(cfg.num_samples, device=z.device) < n_prior
    info.values["model"] = values
    if settings.deterministic:
        out = mean[:, 0]
    elif cfg.exploration == "planned_mean":
        out = truncated_noise_action(mean[:, 0], cfg.exploration_std, cfg.noise_clip, generator)
    else:
        pick = torch.multinomial(w, 1, generator=generator).squeeze(1)
        out = elite_a[torch.arange(b, device=z.device), pick, 0]
        out = out + std[:, 0] * torch.randn(b, a_dim, device=z.device, generator=generator)
    return _invalidate(out.clamp(-1.0, 1.0), elite_v[:, 0] <= _INVALID_VALUE), mean
