import pytest
import torch

from lerobot_modem.policy import ModemV2Policy
from lerobot_modem.policy.objectives import actor_loss, actor_values, td_targets
from lerobot_modem.policy.planner import rank_estimates
from tests.policy.conftest import tiny_config, training_batch


def make(**kw):
    torch.manual_seed(0)
    policy = ModemV2Policy(tiny_config(training_objective="world_model", **kw))
    policy.initialize_learned_from_bc()
    # Non-zero critic outputs (they are zero-initialised), so the tests see real signals.
    with torch.no_grad():
        for m in (policy.model, policy.model_target):
            m.q3.weight.normal_()
    return policy


def test_each_critic_bootstraps_with_its_own_actor():
    policy = make(actor_std=0.0)
    model, k = policy.model, policy.config.ensemble_size
    z_bc, z, r = torch.randn(5, 8), torch.randn(5, 8), torch.rand(5)
    base = td_targets(model, policy.model_target, z_bc, z, r)
    assert base.shape == (k, 5)
    for j in range(k):
        with torch.no_grad():
            model.pi3.bias[j] += 0.5
        changed = (td_targets(model, policy.model_target, z_bc, z, r) - base).abs().amax(1) > 1e-6
        with torch.no_grad():
            model.pi3.bias[j] -= 0.5
        assert changed.tolist() == [i == j for i in range(k)], j


def test_ensemble_min_targets_are_the_min_over_every_learned_critic_at_the_own_action():
    """critic_target=ensemble_min: critic i >= 1 bootstraps on min over all learned target heads
    at pi_i's action (so never above its own-critic target); the BC critic's target is unchanged."""
    own = make(actor_std=0.0)
    pess = make(actor_std=0.0, critic_target="ensemble_min")
    model, target, k = pess.model, pess.model_target, pess.config.ensemble_size
    z_bc, z, r = torch.randn(5, 8), torch.randn(5, 8), torch.rand(5)
    y_own = td_targets(own.model, own.model_target, z_bc, z, r)
    y = td_targets(model, target, z_bc, z, r)
    assert torch.allclose(y[0], y_own[0]) and (y[1:] <= y_own[1:] + 1e-6).all()
    assert (y[1:] < y_own[1:] - 1e-6).any()  # the other critics disagree somewhere
    heads = 2 * (k - 1)
    for i in range(1, k):
        a_i = model.pi(z[None], slice(i, i + 1))[0]
        q = target.q(
            z[None].expand(heads, -1, -1), a_i[None].expand(heads, -1, -1), model.q_heads(slice(1, None))
        )
        expected = r + pess.config.discount * q.min(0).values
        assert torch.allclose(y[i], expected, atol=1e-6), i


def test_bc_critic_bootstraps_on_the_bc_latent():
    policy = make(actor_std=0.0)
    z_bc, z, r = torch.randn(5, 8), torch.randn(5, 8), torch.rand(5)
    base = td_targets(policy.model, policy.model_target, z_bc, z, r)
    moved = td_targets(policy.model, policy.model_target, z_bc + 1.0, z, r)
    assert (moved[0] - base[0]).abs().max() > 1e-6 and torch.allclose(moved[1:], base[1:])


def actor_grads(model, zs: torch.Tensor) -> list[torch.Tensor]:
    """Each actor's first-layer gradient of the actor loss on latents zs (same noise each call);
    checks that the BC actor gets none and that the critics stay constants."""
    model.zero_grad()
    torch.manual_seed(1)
    actor_loss(model, zs).backward()
    grads = [model.pi1.weight.grad[i].clone() for i in range(model.cfg.ensemble_size)]
    assert grads[0].abs().sum() == 0  # the BC actor is never trained by the actor loss
    assert model.q2.weight.grad is None or model.q2.weight.grad.abs().sum() == 0  # critics are constants
    return grads


def test_no_gradient_from_critic_j_into_actor_i():
    policy = make()
    model, k = policy.model, policy.config.ensemble_size
    zs = torch.randn(3, 6, 8)
    base = actor_grads(model, zs)
    for j in range(1, k):
        with torch.no_grad():
            model.q2.weight[2 * j : 2 * j + 2] += torch.randn_like(model.q2.weight[2 * j : 2 * j + 2])
        grads = actor_grads(model, zs)
        for i in range(1, k):
            assert torch.equal(grads[i], base[i]) != (i == j), (i, j)
        base = grads


def test_ensemble_rank_actors_maximise_the_planners_value_over_every_learned_critic():
    policy = make(actor_objective="ensemble_rank")
    model, k = policy.model, policy.config.ensemble_size
    kl = k - 1
    z, a = torch.randn(5, 8), torch.rand(kl, 5, model.action_dim) * 2 - 1
    value, magnitude = actor_values(model, z, a)
    heads = torch.stack(
        [
            model.q_learned(z[None].expand(2 * kl, -1, -1), a[i][None].expand(2 * kl, -1, -1))
            for i in range(kl)
        ],
        1,
    )  # (2 Kl heads, Kl actors, N)
    assert torch.allclose(value, rank_estimates(model, heads), atol=1e-6)
    assert torch.allclose(magnitude, heads.mean(0), atol=1e-6)
    # v2's ranking is mean - 10 std: the value of an action the critics disagree on is lower
    assert policy.config.value_std_weight < 0 and (value < heads.mean(0)).all()

    zs = torch.randn(3, 6, 8)
    base = actor_grads(model, zs)
    with torch.no_grad():  # one learned critic changes: every learned actor's gradient changes
        model.q2.weight[2:4] += torch.randn_like(model.q2.weight[2:4])
    grads = actor_grads(model, zs)
    assert all(not torch.equal(grads[i], base[i]) for i in range(1, k))


def test_the_value_floor_lifts_the_td_targets_to_the_returns_the_batch_carries():
    """value_floor='return': every critic regresses onto max(r + gamma Qbar', G_t), G_t the
    batch's `return_to_go`; the official 'none' ignores the key, and the floor without the key
    (a dataset batch) is refused by name."""
    from lerobot_modem.policy import RETURN_TO_GO

    def value_loss(policy, returns):
        policy.set_phase("online")
        policy.train()
        batch = training_batch(policy.config)
        if returns is not None:
            batch[RETURN_TO_GO] = torch.full_like(batch["next.reward"], returns)
        torch.manual_seed(0)
        return policy.losses(batch).info["value_loss"]

    official = value_loss(make(), None)
    assert value_loss(make(), 50.0) == official  # 'none' reads no returns
    floored = make(value_floor="return")
    assert value_loss(floored, -50.0) == pytest.approx(official, rel=1e-5)  # below every target: no change
    assert value_loss(floored, 50.0) > 100 * official  # above them: the targets are the returns
    with pytest.raises(ValueError, match=RETURN_TO_GO):
        value_loss(floored, None)


def test_world_model_loss_trains_only_the_unfrozen_parts():
    policy = make()
    policy.set_phase("online")
    policy.train()
    out = policy.losses(training_batch(policy.config))
    loss, info = out.loss, out.info
    loss.backward()
    m = policy.model
    assert all(p.grad is None for p in m.encoder_bc.parameters())
    assert m.pi1.weight.grad[0].abs().sum() == 0 and m.pi1.weight.grad[1:].abs().sum() > 0
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in m.encoder.parameters())
    assert (
        m.dynamics[0].weight.grad.abs().sum() > 0 and m.q2.weight.grad[:2].abs().sum() > 0
    )  # BC critic learns
    assert {"consistency_loss", "reward_loss", "value_loss", "pi_loss"} <= set(info)
    assert out.priorities.shape == (4,) and (out.priorities >= 0).all()


def test_a_next_latent_reward_reads_only_the_latent_the_dynamics_predict():
    """reward_input='next_latent': R(d(z, a)); the action reaches the reward only through d, and
    the reward loss trains the dynamics (with R(z, a) it reaches d only through later steps)."""
    from lerobot_modem.policy.layers import mlp_forward

    policy = make(reward_input="next_latent")
    m = policy.model
    with torch.no_grad():
        m.reward[-1].weight.normal_()
    g = torch.Generator().manual_seed(0)
    z, a = torch.randn(5, policy.config.latent_dim, generator=g), torch.rand(5, 4, generator=g) * 2 - 1
    z_next, r = m.next(z, a)
    assert torch.allclose(r, mlp_forward(m.reward, z_next).squeeze(-1))
    assert m.reward[0].in_features == policy.config.latent_dim
    with torch.no_grad():  # an action the dynamics ignore changes no predicted reward
        m.dynamics[0].weight[:, policy.config.latent_dim :] = 0
    assert torch.equal(m.next(z, a)[1], m.next(z, -a)[1])
    m.zero_grad()
    m.next(z, a)[1].sum().backward()
    assert m.dynamics[-1].weight.grad.abs().sum() > 0


def test_the_reward_input_does_not_change_a_seeds_other_networks():
    """The same seed gives the same BC encoder, actors and critics with either reward input, so a
    comparison of the two starts from the same BC policy."""
    a, b = make(reward_input="latent_action").model, make(reward_input="next_latent").model
    other = {k: v for k, v in b.state_dict().items() if not k.startswith("reward.")}
    assert other and all(torch.equal(v, a.state_dict()[k]) for k, v in other.items())
    # R(z')'s first layer: the latent columns of R(z, a)'s draw
    assert torch.equal(b.reward[0].weight, a.reward[0].weight[:, : a.cfg.latent_dim])


def test_initial_fit_keeps_learned_encoder_and_actors_frozen():
    policy = make()
    policy.set_phase("initial_fit")
    policy.train()
    loss, info = policy.forward(training_batch(policy.config))
    loss.backward()
    m = policy.model
    assert all(p.grad is None for p in m.encoder.parameters())
    assert m.pi1.weight.grad is None and "pi_loss" not in info
    assert m.dynamics[0].weight.grad.abs().sum() > 0


def test_per_weights_scale_the_model_loss():
    policy = make()
    policy.set_phase("initial_fit")
    batch = training_batch(policy.config)
    policy.eval()  # no augmentation: identical inputs
    torch.manual_seed(0)
    base, _ = policy.forward(dict(batch))
    torch.manual_seed(0)
    doubled = policy.losses(dict(batch), per_weights=torch.full((4,), 2.0)).loss
    assert torch.allclose(doubled, 2 * base)


def test_padded_steps_do_not_count():
    policy = make()
    policy.set_phase("initial_fit")
    policy.eval()
    batch = training_batch(policy.config)
    torch.manual_seed(0)
    base, _ = policy.forward(dict(batch))
    pad = torch.zeros(4, policy.config.horizon, dtype=torch.bool)
    pad[:, -1] = True
    changed = dict(batch)
    changed["action_is_pad"] = pad
    changed["next.reward"] = batch["next.reward"].clone()
    changed["next.reward"][:, -1] = 100.0  # garbage on the padded step
    torch.manual_seed(0)
    masked, _ = policy.forward(changed)
    assert masked < base + 1.0


def test_bc_loss_trains_bc_encoder_and_bc_actor_only():
    torch.manual_seed(0)
    policy = ModemV2Policy(tiny_config())
    policy.train()
    loss, info = policy.forward(training_batch(policy.config))
    loss.backward()
    m = policy.model
    assert "bc_loss" in info
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in m.encoder_bc.parameters())
    assert m.pi1.weight.grad[0].abs().sum() > 0 and m.pi1.weight.grad[1:].abs().sum() == 0
    assert all(p.grad is None for p in m.encoder.parameters()) and m.dynamics[0].weight.grad is None


def test_ema_update_every_second_step():
    policy = make()
    with torch.no_grad():
        policy.model.reward[0].weight.add_(1.0)
    before = policy.model_target.reward[0].weight.clone()
    policy.update()
    assert torch.equal(policy.model_target.reward[0].weight, before)
    policy.update()
    expected = before + 0.01 * (policy.model.reward[0].weight - before)
    assert torch.allclose(policy.model_target.reward[0].weight, expected)


def test_the_bc_critic_trains_on_the_random_shifted_observations(monkeypatch):
    """Q_0's latents come from the same augmented frames as the learned critics' (official), not
    from a cache of un-augmented ones, which Q_0 could memorise row by row."""
    policy = make(random_shift_pad=4)
    policy.set_phase("online")
    policy.train()
    batch = training_batch(policy.config)
    seen: dict[str, list] = {"bc": [], "learned": []}
    encode = type(policy.model).encode

    def spy(model, images, state, which, dtype=None):
        if model is policy.model:
            seen[which].append({k: v.detach().clone() for k, v in images.items()})
        return encode(model, images, state, which, dtype)

    monkeypatch.setattr(type(policy.model), "encode", spy)
    torch.manual_seed(0)
    policy.losses(dict(batch))
    h = policy.config.horizon
    assert len(seen["bc"]) == h + 1 and len(seen["learned"]) == 1
    raw = policy._stack_window(batch, 0)
    for cam, x in seen["bc"][0].items():
        assert torch.equal(x, seen["learned"][0][cam])  # the frames the learned encoder saw at t = 0
        assert not torch.equal(x, raw[cam])  # ... which are shifted, not the raw stack


def _reference_world_model_loss(model, target, seq, weights, bc_latents):
    """The objective written step by step (as it was before the Q terms were batched over the
    horizon): the batched `world_model_loss` must compute exactly this."""
    cfg = model.cfg
    k, horizon, b = cfg.ensemble_size, seq.action.shape[0], seq.action.shape[1]
    with torch.no_grad():
        next_z = torch.stack(
            [
                target.encode({c: v[t] for c, v in seq.images.items()}, seq.state[t], "learned")
                for t in range(1, horizon + 1)
            ]
        )
    z = model.encode({c: v[0] for c, v in seq.images.items()}, seq.state[0], "learned")
    zs = [z.detach()]
    consistency = reward_loss = value_loss = priority = torch.zeros(b)
    for t in range(horizon):
        a_t, r_t = seq.action[t], seq.reward[t]
        q_bc = model.q(bc_latents[t][None].expand(2, -1, -1), a_t[None].expand(2, -1, -1), heads=slice(0, 2))
        n = 2 * (k - 1)
        q_learned = model.q(
            z[None].expand(n, -1, -1), a_t[None].expand(n, -1, -1), heads=model.q_heads(slice(1, None))
        )
        q = torch.cat([q_bc, q_learned], 0).reshape(k, 2, b)
        z, r_hat = model.next(z, a_t)
        y = td_targets(model, target, bc_latents[t + 1], next_z[t], r_t)
        if seq.returns is not None:
            y = torch.maximum(y, seq.returns[t][None])
        w_t = (cfg.rho**t) * seq.valid[t].float()
        consistency = consistency + w_t * ((z - next_z[t]) ** 2).mean(-1).clamp(max=cfg.loss_clamp)
        reward_loss = reward_loss + w_t * ((r_hat - r_t) ** 2).clamp(max=cfg.loss_clamp)
        td = ((q - y[:, None]) ** 2).sum(1).mean(0)
        value_loss = value_loss + w_t * td.clamp(max=cfg.loss_clamp)
        priority = priority + w_t * (q[1:] - y[1:, None]).abs().mean((0, 1)).detach()
        zs.append(z.detach())
    per_sample = (
        cfg.consistency_coef * consistency + cfg.reward_coef * reward_loss + cfg.value_coef * value_loss
    )
    model_loss = (weights * per_sample).mean() / horizon
    info = {
        "consistency_loss": consistency.mean() / horizon,
        "reward_loss": reward_loss.mean() / horizon,
        "value_loss": value_loss.mean() / horizon,
        "model_loss": model_loss,
        "priority": priority.clamp(max=cfg.loss_clamp),
    }
    pi = actor_loss(model, torch.stack(zs, 0))
    info["pi_loss"] = pi
    return model_loss + pi, info


@pytest.mark.parametrize(
    "method, reward_input, floor",
    [
        ("modem_v2", "latent_action", False),
        ("modem_v1", "latent_action", False),
        ("modem_v2", "next_latent", False),
        ("modem_v2", "latent_action", True),
    ],
)
def test_world_model_loss_equals_the_step_by_step_objective(method, reward_input, floor):
    from lerobot_modem.policy.objectives import Sequence, world_model_loss

    torch.manual_seed(0)
    policy = ModemV2Policy(
        tiny_config(method, training_objective="world_model", actor_std=0.0, reward_input=reward_input)
    )
    policy.initialize_learned_from_bc()
    with torch.no_grad():
        for m in (policy.model, policy.model_target):
            m.q3.weight.normal_()
            m.reward[-1].weight.normal_()
    cfg, model, target = policy.config, policy.model, policy.model_target
    g = torch.Generator().manual_seed(1)
    b, h = 6, cfg.horizon
    images = {
        cam: torch.rand(h + 1, b, 3 * cfg.frame_stack, *cfg.image_size, generator=g)
        for cam in cfg.camera_names
    }
    seq = Sequence(
        images,
        torch.randn(h + 1, b, 7, generator=g),
        torch.rand(h, b, 4, generator=g) * 2 - 1,
        torch.rand(h, b, generator=g),
        torch.rand(h, b, generator=g) > 0.2,
        # returns on both sides of the TD targets, so the floor moves some of them
        returns=torch.randn(h, b, generator=g) * 3 if floor else None,
    )
    bc_latents = torch.randn(h + 1, b, cfg.latent_dim, generator=g)
    weights = torch.rand(b, generator=g) + 0.5
    params = [p for p in model.parameters() if p.requires_grad]

    def run(loss_and_info):
        model.zero_grad()
        loss, info = loss_and_info
        loss.backward()
        return loss.detach(), info, [None if p.grad is None else p.grad.clone() for p in params]

    loss, info, grads = run(world_model_loss(model, target, seq, weights, True, True, bc_latents=bc_latents))
    ref_loss, ref_info, ref_grads = run(_reference_world_model_loss(model, target, seq, weights, bc_latents))
    assert torch.allclose(loss, ref_loss, rtol=1e-5, atol=1e-6)
    for key, value in ref_info.items():
        assert torch.allclose(info[key], value.detach(), rtol=1e-5, atol=1e-6), key
    for p_grad, ref in zip(grads, ref_grads, strict=True):
        assert (p_grad is None) == (ref is None)
        if ref is not None:
            assert torch.allclose(p_grad, ref, rtol=1e-4, atol=1e-6)


def test_actor_pull_towards_the_batch_actions():
    """With a critic that prefers a_0 = +1 everywhere, the paper's actor loss drives the actors
    to the bound; the pull keeps their step towards the batch's actions."""
    policy = make()
    model = policy.model
    model.q = lambda z, a, heads=slice(None), detach_params=False: 10.0 + 5.0 * a[..., 0]
    zs, actions = torch.randn(3, 6, 8), torch.full((2, 6, 4), -0.5)

    def grad_on_first_action(weight):
        model.zero_grad()
        actor_loss(model, zs, actions, None, weight).backward()
        return model.pi3.bias.grad[1:, 0, 0]  # d loss / d (pre-tanh) a_0 of each learned actor

    assert (grad_on_first_action(0.0) < 0).all()  # descent raises a_0 towards +1
    assert (grad_on_first_action(1000.0) > 0).all()  # ... the pull wins and lowers it to -0.5


def test_actor_pull_target_bc_actor_pulls_towards_the_bc_actors_action():
    """actor_pull_target=bc_actor: the learned actors (copies of the BC actor right after the
    initial fit) feel no pull at all; 'replay' pulls them towards the batch's actions."""
    from unittest import mock

    from lerobot_modem.policy import objectives

    pulled = {}
    real = objectives.actor_loss

    def spy(model, zs, actions, valid, bc_weight):
        with torch.no_grad():
            mu = model.pi(zs[0][None], slice(1, 2))[0]
        pulled["distance"] = float((mu - actions[0]).abs().max())
        return real(model, zs, actions, valid, bc_weight)

    for target, moved in (("replay", True), ("bc_actor", False)):
        policy = make(actor_pull_target=target)
        policy.set_phase("online")
        with mock.patch("lerobot_modem.policy.objectives.actor_loss", spy):
            policy.losses(training_batch(policy.config))
        # at t = 0 the rollout's latent is the learned encoder's, which equals the BC encoder's
        # right after the copy, so there the bc_actor target is pi_1's own action
        assert (pulled["distance"] > 1e-3) == moved, target


def test_actor_pull_target_successes_pulls_towards_successful_actions_and_the_bc_actor_elsewhere():
    """actor_pull_target=successes: windows of successful episodes pull towards their actions,
    the others towards the frozen BC actor's action at the same states."""
    from lerobot_modem.policy.objectives import Sequence, actor_pull_targets

    policy = make(actor_pull_target="successes")
    model, h, b = policy.model, policy.config.horizon, 6
    z_bc = torch.randn(h, b, policy.config.latent_dim)
    action = torch.rand(h, b, model.action_dim) * 2 - 1
    success = torch.tensor([True, False, True, False, False, True])
    seq = Sequence(
        {}, torch.zeros(h + 1, b, 1), action, torch.zeros(h, b), torch.ones(h, b, dtype=torch.bool), success
    )
    pulled = actor_pull_targets(model, seq, z_bc)
    bc = model.pi_bc(z_bc.reshape(h * b, -1)).reshape(h, b, -1)
    assert torch.equal(pulled[:, success], action[:, success])
    assert torch.allclose(pulled[:, ~success], bc[:, ~success])
    assert not torch.allclose(pulled, bc) and not torch.allclose(pulled, action)
    with pytest.raises(ValueError, match="no episode success"):
        actor_pull_targets(model, Sequence({}, seq.state, action, seq.reward, seq.valid), z_bc)


def test_a_successes_pull_needs_the_episode_success_in_the_batch():
    """The policy's losses name the missing batch key (a dataset batch has none); with it, the
    pull trains."""
    from lerobot_modem.policy import EPISODE_SUCCESS

    policy = make(actor_pull_target="successes")
    policy.set_phase("online")
    batch = training_batch(policy.config)
    with pytest.raises(ValueError, match=EPISODE_SUCCESS):
        policy.losses(batch)
    batch[EPISODE_SUCCESS] = torch.tensor([True, False, True, False])
    assert torch.isfinite(policy.losses(batch).loss)


def test_the_pull_fades_with_the_agency_schedule():
    """Weight actor_bc_weight * (1 - alpha): full at alpha = 0, none for the v1 presets (alpha = 1
    after seeding), so they train the paper's loss."""
    from unittest import mock

    from lerobot_modem.policy import objectives

    seen = []
    real = objectives.world_model_loss

    def spy(*args, **kwargs):
        seen.append(kwargs["actor_bc_weight"])
        return real(*args, **kwargs)

    for method, step, expected in (("modem_v2", 0, 2.5), ("modem_v2", 10**9, 0.0), ("modem_v1", 10**9, 0.0)):
        policy = make(method=method, actor_bc_weight=2.5, seed_steps=10, agency_ramp_steps=100)
        policy.set_phase("online")
        policy.set_env_step(step)
        with mock.patch("lerobot_modem.policy.modeling_modem_v2.world_model_loss", spy):
            policy.losses(training_batch(policy.config))
        assert seen[-1] == pytest.approx(expected), method


@pytest.mark.parametrize("cameras", [("left",), ("left", "right")])
def test_cached_bc_camera_features_give_the_bc_latents_of_the_drawn_crops(cameras):
    """The replay's cache of the frozen BC encoder's camera parts under every shift gives the
    same loss as running the BC encoder on this update's random-shifted frames."""
    policy = make(features=dict(cameras=cameras), random_shift_pad=2)
    policy.set_phase("online")
    policy.train()
    batch = training_batch(policy.config)
    h, f = policy.config.horizon, policy.config.frame_stack
    windows = [
        {k: v[:, t : t + f] for k, v in batch.items() if k.startswith("observation")} for t in range(h + 1)
    ]
    features = torch.stack([policy.bc_camera_features(w) for w in windows], 1)  # (B, H+1, cams, S, L)
    assert features.shape[2:4] == (len(cameras), 25)
    torch.manual_seed(0)
    direct = policy.losses(dict(batch))
    torch.manual_seed(0)
    cached = policy.losses(dict(batch), bc_features=features)
    assert torch.allclose(direct.loss, cached.loss, rtol=1e-5, atol=1e-6)
    assert direct.info["value_loss"] == pytest.approx(cached.info["value_loss"], rel=1e-5)
    torch.manual_seed(0)  # the features of other crops (shifts reversed) change the BC critic's loss
    wrong = policy.losses(dict(batch), bc_features=features.flip(3))
    assert abs(wrong.info["value_loss"] - direct.info["value_loss"]) > 1e-6
