import torch

from lerobot_modem.policy import ModemV2Policy
from lerobot_modem.policy.objectives import actor_loss, td_targets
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


def test_bc_critic_bootstraps_on_the_bc_latent():
    policy = make(actor_std=0.0)
    z_bc, z, r = torch.randn(5, 8), torch.randn(5, 8), torch.rand(5)
    base = td_targets(policy.model, policy.model_target, z_bc, z, r)
    moved = td_targets(policy.model, policy.model_target, z_bc + 1.0, z, r)
    assert (moved[0] - base[0]).abs().max() > 1e-6 and torch.allclose(moved[1:], base[1:])


def test_no_gradient_from_critic_j_into_actor_i():
    policy = make()
    model, k = policy.model, policy.config.ensemble_size
    zs = torch.randn(3, 6, 8)

    def actor_grads():
        model.zero_grad()
        torch.manual_seed(1)
        actor_loss(model, zs).backward()
        return [model.pi1.weight.grad[i].clone() for i in range(k)]

    base = actor_grads()
    assert base[0].abs().sum() == 0  # the BC actor is never trained by the actor loss
    assert model.q2.weight.grad is None or model.q2.weight.grad.abs().sum() == 0  # critics are constants
    for j in range(1, k):
        with torch.no_grad():
            model.q2.weight[2 * j : 2 * j + 2] += torch.randn_like(model.q2.weight[2 * j : 2 * j + 2])
        grads = actor_grads()
        for i in range(1, k):
            assert torch.equal(grads[i], base[i]) != (i == j), (i, j)
        base = grads


def test_world_model_loss_trains_only_the_unfrozen_parts():
    policy = make()
    policy.set_phase("online")
    policy.train()
    loss, info = policy.forward(training_batch(policy.config))
    loss.backward()
    m = policy.model
    assert all(p.grad is None for p in m.encoder_bc.parameters())
    assert m.pi1.weight.grad[0].abs().sum() == 0 and m.pi1.weight.grad[1:].abs().sum() > 0
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in m.encoder.parameters())
    assert (
        m.dynamics[0].weight.grad.abs().sum() > 0 and m.q2.weight.grad[:2].abs().sum() > 0
    )  # BC critic learns
    assert {"consistency_loss", "reward_loss", "value_loss", "pi_loss"} <= set(info)
    assert policy.last_priorities.shape == (4,) and (policy.last_priorities >= 0).all()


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
    from lerobot_modem.policy.modeling_modem_v2 import PER_WEIGHTS

    policy = make()
    policy.set_phase("initial_fit")
    batch = training_batch(policy.config)
    policy.eval()  # no augmentation: identical inputs
    torch.manual_seed(0)
    base, _ = policy.forward(dict(batch))
    torch.manual_seed(0)
    doubled, _ = policy.forward({**batch, PER_WEIGHTS: torch.full((4,), 2.0)})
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


def test_cached_bc_latents_give_the_same_loss():
    from lerobot_modem.policy.modeling_modem_v2 import BC_LATENTS

    policy = make()
    policy.set_phase("online")
    policy.eval()  # no augmentation: the cache holds unaugmented latents
    batch = training_batch(policy.config)
    h = policy.config.horizon
    z = [
        policy.model.encode(policy._stack_window(batch, t), policy._state(batch, t), "bc")
        for t in range(h + 1)
    ]
    window = {k: v[:, -policy.config.frame_stack :] for k, v in batch.items() if k.startswith("observation")}
    assert torch.allclose(policy.bc_latents(window), z[-1])
    torch.manual_seed(0)
    direct, _ = policy.forward(dict(batch))
    torch.manual_seed(0)
    cached, _ = policy.forward({**batch, BC_LATENTS: torch.stack(z, 1).detach()})
    assert torch.allclose(direct, cached)
