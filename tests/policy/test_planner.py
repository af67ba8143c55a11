import logging
from dataclasses import replace

import pytest
import torch

from lerobot_modem.policy import ModemV2Policy, planner
from lerobot_modem.policy.planner import PlannerState, PlanSettings, _select, plan, rank_estimates
from lerobot_modem.policy.planning_model import planning_copy
from tests.policy.conftest import observation, tiny_config


def make(method="modem_v2", seed=0, **kw):
    torch.manual_seed(seed)
    policy = ModemV2Policy(tiny_config(method, **kw))
    policy.model.copy_bc_to_learned()
    return policy


def inputs(policy, batch=1, seed=0):
    obs = observation(policy.config, batch, seed)
    policy.reset()
    return policy._stack_online(obs), policy._state(obs, None)


def set_constant_actors(model, actions):
    """Actor i outputs exactly actions[i] (tanh of a bias, zero weights)."""
    with torch.no_grad():
        model.pi3.weight.zero_()
        for i, a in enumerate(actions):
            model.pi3.bias[i, 0] = torch.atanh(torch.as_tensor(a, dtype=torch.float32))


class Raise(torch.nn.Module):
    def forward(self, *args):
        raise AssertionError("must not be called")


def test_alpha_zero_never_calls_the_dynamics():
    policy = make()
    policy.model.next = Raise().forward  # d(z, a) and R(z, a)
    policy.model.encoder = Raise()  # nor the learned encoder
    images, state = inputs(policy, batch=3)
    action, _, info = plan(policy.model, images, state, PlanSettings(alpha=0.0, horizon=3))
    assert not info.used_model.any() and torch.isfinite(action).all()


@pytest.mark.parametrize("elites, shifted", [(None, False), (6, True)])
def test_bc_branch_at_alpha_zero_stays_with_pi0_while_q0_is_unsure(elites, shifted):
    """At alpha = 0 the agent must not be worse than its BC actor. Q_0 here barely varies
    (slope 1e-3 along a_0, an untrained critic's noise): weighting every sample keeps the
    deterministic action at pi_0's; the official hard top-k (here 6 of 30) still moves it
    ~1.6 sigma along that gradient, however small it is."""
    policy = make(num_samples=300, num_elites=6, bc_branch_elites=elites, actor_std=0.1)
    model = policy.model
    model.q = lambda z, a, heads=slice(None), detach_params=False: 1e-3 * a[..., 0]
    images, state = inputs(policy, batch=4)
    g = torch.Generator().manual_seed(0)
    settings = PlanSettings(alpha=0.0, horizon=1, deterministic=True)
    action, _, info = plan(model, images, state, settings, generator=g)
    pi0 = model.pi(model.encode(images, state, "bc")[None], slice(0, 1))[0]
    shift = (action - pi0)[:, 0]
    assert (shift.abs() > 0.1).all() if shifted else (shift.abs() < 0.03).all(), shift


def test_trust_region_keeps_the_weights_effective_sample_size():
    from lerobot_modem.policy.planner import effective_sample_size, trust_region_temperature

    values = torch.randn(3, 255, generator=torch.Generator().manual_seed(0)) * torch.tensor(
        [[1e-3], [1.0], [30.0]]
    )
    t = trust_region_temperature(values, 0.5, 0.9)
    assert t[0].item() == 0.5  # a flat Q keeps the configured temperature
    ess = effective_sample_size(torch.softmax(t * (values - values.max(-1, keepdim=True).values), -1))
    assert (ess[1:] / 255 - 0.9).abs().max() < 1e-3 and (t[1:] < 0.5).all()


@pytest.mark.parametrize("min_ess, bounded", [(0.9, True), (0.0, False)])
def test_bc_branch_trust_region_bounds_the_shift_from_pi0(min_ess, bounded):
    """A sharp Q_0 (slope 30 along a_0, an overconfident early critic): with the trust region
    the deterministic action moves at most ~0.32 sigma from pi_0 (ESS/N >= 0.9), without it
    about 1.5 sigma."""
    shift = bc_branch_shift(make(num_samples=510, actor_std=0.1, bc_branch_min_ess=min_ess), slope=30.0)
    assert (shift < 0.04).all() if bounded else (shift > 0.08).all(), shift


def bc_branch_shift(policy, slope: float, settings: PlanSettings | None = None):
    """The deterministic BC branch's move from pi_0 along a_0 (4 observations) under a linear
    Q_0 = slope * a_0 (`settings`: the step's, default alpha 0)."""
    model = policy.model
    model.q = lambda z, a, heads=slice(None), detach_params=False: slope * a[..., 0]
    images, state = inputs(policy, batch=4)
    settings = settings or PlanSettings(alpha=0.0, horizon=1, deterministic=True)
    action, _, _ = plan(model, images, state, settings, generator=torch.Generator().manual_seed(0))
    pi0 = model.pi(model.encode(images, state, "bc")[None], slice(0, 1))[0]
    return (action - pi0)[:, 0]


@pytest.mark.parametrize("bc_temperature, lo, hi", [(None, 0.0, 0.003), (1e4, 0.018, 0.032)])
def test_bc_branch_temperature_lets_a_trained_q0_move_the_action_within_the_trust_region(
    bc_temperature, lo, hi
):
    """Q_0 with slope 0.3 along a_0: its values of pi_0's samples (noise 0.03) differ by about a
    hundredth, as a trained Q_0's do. At the shared inverse temperature 0.5 the weights are
    nearly uniform (shift ~ 0.5 * 0.3 * 0.03^2, nothing); at 1e4 the trust region alone sets
    them, ESS/N = 0.5, so the action moves ~ sqrt(ln 2) sigma = 0.025 up Q_0's slope."""
    policy = make(
        num_samples=510, bc_noise_std=0.03, bc_branch_min_ess=0.5, bc_branch_temperature=bc_temperature
    )
    shift = bc_branch_shift(policy, slope=0.3)
    assert ((shift >= lo) & (shift < hi)).all(), shift


@pytest.mark.parametrize("ramp", [True, False])
def test_bc_branch_trust_region_widens_as_the_agency_schedule_ramps(ramp):
    """With the ramp the sharp BC branch is pi_0 at the end of seeding (ESS floor 1: uniform
    weights) and moves ~0.025 up Q_0's slope once the schedule's alpha is 1 (ESS 0.5), also
    when the success gate holds the acting alpha at 0; without it, 0.025 from the start."""
    policy = make(
        num_samples=510, bc_noise_std=0.03, bc_branch_min_ess=0.5, bc_branch_temperature=1e4,
        bc_branch_trust_ramp=ramp, seed_steps=100, agency_ramp_steps=400, agency_gate_step=0.2,
    )  # fmt: skip
    shifts = []
    for step in (100, 500):
        policy.set_env_step(step)
        settings = replace(policy.plan_settings(explore=False), alpha=0.0)
        shifts.append(bc_branch_shift(policy, 0.3, settings))
    assert policy.alpha() == 0.0  # the gate's cap: no gate evaluation has run
    start, end = shifts
    assert ((end > 0.018) & (end < 0.032)).all(), end
    assert (start.abs() < 0.003).all() if ramp else ((start > 0.018) & (start < 0.032)).all(), start


def test_bc_branch_temperature_must_be_positive():
    with pytest.raises(ValueError, match="bc_branch_temperature"):
        make(bc_branch_temperature=0.0)


def test_bc_branch_values_are_the_heads_min_or_their_lower_confidence_bound():
    q = torch.tensor([[1.0, 2.0, 5.0], [3.0, 2.0, 1.0]])  # (2 heads, 3 samples)
    assert torch.equal(planner.bc_branch_values(q, None), torch.tensor([1.0, 2.0, 1.0]))
    # the min is the bound at w = -1/sqrt(2): the heads' unbiased std is |q1 - q2| / sqrt(2)
    torch.testing.assert_close(planner.bc_branch_values(q, -(0.5**0.5)), torch.tensor([1.0, 2.0, 1.0]))
    torch.testing.assert_close(
        planner.bc_branch_values(q, -3.0), torch.tensor([2.0 - 3.0 * 2**0.5, 2.0, 3.0 - 6.0 * 2**0.5])
    )


@pytest.mark.parametrize(
    "std_weight, lo, hi", [(None, 0.02, 0.032), (-3.0, 0.003, 0.015), (-10.0, -0.001, 0.005)]
)
def test_a_pessimistic_bc_branch_moves_less_where_q0s_heads_disagree(std_weight, lo, hi):
    """Q_0's heads agree that a_0 above pi_0's is better but not by how much (slopes 0.4 and
    0.2): the min follows the smaller slope ~0.025 up (the sharp branch at ESS 0.5); ranked by
    mean - 3 std the disagreement (std slope 0.14 per unit, x 3) outweighs the mean's 0.3 and the
    action stays within ~0.01 of pi_0; at -10 (the model branch's weight) at pi_0."""
    policy = make(
        num_samples=510, bc_noise_std=0.03, bc_branch_min_ess=0.5, bc_branch_temperature=1e4,
        bc_branch_value_std_weight=std_weight,
    )  # fmt: skip
    model = policy.model
    images, state = inputs(policy, batch=1)
    pi0 = model.pi(model.encode(images, state, "bc")[None], slice(0, 1))[0]

    def q(z, a, heads=slice(None), detach_params=False):  # head 0: slope 0.4, head 1: 0.2
        x = a[..., 0] - pi0[0, 0]
        return torch.stack([0.4 * x[0], 0.2 * x[1]])

    model.q = q
    settings = PlanSettings(alpha=0.0, horizon=1, deterministic=True)
    action, _, _ = plan(model, images, state, settings, generator=torch.Generator().manual_seed(0))
    shift = float((action - pi0)[0, 0].detach())
    assert lo <= shift < hi, shift


def test_bc_branch_value_std_weight_must_be_a_pessimism():
    with pytest.raises(ValueError, match="bc_branch_value_std_weight"):
        make(bc_branch_value_std_weight=1.0)


@pytest.mark.parametrize("deterministic", [False, True])
def test_bc_branch_samples_around_pi0_with_the_bc_noise_std(deterministic):
    """The BC branch's samples (and so its exploring action, and the scale of its deterministic
    shift from pi_0) have the BC policy's noise std, not the learned actors'."""
    policy = make(actor_std=0.1, bc_noise_std=0.02, num_samples=400)
    images, state = inputs(policy, batch=2)
    settings = PlanSettings(alpha=0.0, horizon=1, deterministic=deterministic)
    _, _, info = plan(policy.model, images, state, settings, generator=torch.Generator().manual_seed(0))
    pi0 = policy.model.pi(policy.model.encode(images, state, "bc")[None], slice(0, 1))[0]
    spread = (info.candidates - pi0[:, None]).std().item()
    assert 0.018 < spread < 0.022, spread


def test_exploring_bc_branch_explores_like_the_seeding_policy():
    """At alpha = 0 the exploring action is one of the samples pi_0 + actor noise (std 0.1),
    not that plus the model branch's final noise (which would make it ~0.14)."""
    policy = make(actor_std=0.1, exploration_std=0.1)
    images, state = inputs(policy, batch=256)
    settings = PlanSettings(alpha=0.0, horizon=1, deterministic=False)
    action, _, _ = plan(policy.model, images, state, settings, generator=torch.Generator().manual_seed(0))
    pi0 = policy.model.pi(policy.model.encode(images, state, "bc")[None], slice(0, 1))[0]
    spread = (action - pi0).std().item()
    assert 0.085 < spread < 0.11, spread


def test_alpha_one_never_takes_the_bc_branch():
    policy = make()
    policy.model.encoder_bc = Raise()
    images, state = inputs(policy, batch=3)
    action, _, info = plan(policy.model, images, state, PlanSettings(alpha=1.0, horizon=3))
    assert info.used_model.all() and action.shape == (3, 4)


@pytest.mark.parametrize(
    ("settings", "use_planner", "branch"),
    [
        (PlanSettings(mode="actor"), True, "actor"),
        (PlanSettings(alpha=0.5), False, "actor"),  # the `bc` method
        (PlanSettings(alpha=0.0, horizon=3), True, "bc"),
        (PlanSettings(alpha=1.0, horizon=3), True, "model"),
    ],
)
def test_the_plan_info_says_which_branch_acted(settings, use_planner, branch):
    policy = make(use_planner=use_planner)
    images, state = inputs(policy, batch=2)
    _, _, info = plan(policy.model, images, state, settings)
    assert [info.branch(row) for row in range(2)] == [branch, branch]


def test_intermediate_alpha_mixes_branches_per_row():
    policy = make()
    images, state = inputs(policy, batch=64)
    g = torch.Generator().manual_seed(0)
    _, _, info = plan(policy.model, images, state, PlanSettings(alpha=0.5, horizon=2), generator=g)
    assert 10 < int(info.used_model.sum()) < 54


def branches_over_an_episode(policy, steps=6, batch=32, seed=0):
    """(steps, B) which rows the model branch acted at each step of one episode at alpha 0.5,
    the planner's state carried from step to step as `select_action` carries it."""
    images, state = inputs(policy, batch=batch)
    g, planner_state, used = torch.Generator().manual_seed(seed), PlannerState(), []
    for _ in range(steps):
        _, planner_state, info = plan(
            policy.model, images, state, PlanSettings(alpha=0.5, horizon=1), planner_state, generator=g
        )
        used.append(info.used_model)
    return torch.stack(used)


def test_agency_drawn_per_step_alternates_the_branches_within_an_episode():
    used = branches_over_an_episode(make())
    assert (used != used[0]).any(dim=0).float().mean() > 0.5  # most rows switched branch


def test_agency_drawn_per_episode_keeps_each_rows_branch_until_reset():
    policy = make(agency_draw="episode")
    used = branches_over_an_episode(policy)
    assert (used == used[0]).all() and 4 < int(used[0].sum()) < 28  # alpha 0.5 still mixes rows
    again = branches_over_an_episode(policy, seed=1)  # a new episode (a fresh planner state)
    assert (again != used).any()
    actor = plan(policy.model, *inputs(policy, batch=2), PlanSettings(mode="actor", alpha=0.5))[1]
    assert actor.use_model is None  # seeding draws nothing: the first planned step draws


def evaluation_branches(policy, episodes=12, steps=3) -> list[str]:
    """The branch of each episode of one deterministic evaluation (asserting it kept it)."""
    policy.eval()
    firsts = []
    for episode in range(episodes):
        policy.reset()
        branches = []
        for t in range(steps):
            policy.select_action(observation(policy.config, 1, seed=10 * episode + t))
            branches.append(policy.last_plan_info.branch())
        assert len(set(branches)) == 1, branches
        firsts.append(branches[0])
    return firsts


def test_policy_redraws_the_episodes_branch_after_reset_and_repeats_each_evaluation():
    """Deterministic mode re-seeds its generator at every reset: the episode's draw must still
    differ between episodes (alpha 0.5 evaluates both branches), and each evaluation repeat."""
    policy = make(agency_draw="episode", eval_agency_alpha=0.5)
    firsts = evaluation_branches(policy)
    assert set(firsts) == {"bc", "model"}, firsts
    assert evaluation_branches(policy) == firsts


def test_agency_draw_is_checked():
    with pytest.raises(ValueError, match="agency_draw"):
        tiny_config("modem_v2", agency_draw="episodes")


def test_dynamics_are_rolled_out_for_the_planning_horizon():
    policy = make()
    calls = []
    inner = policy.model.next
    policy.model.next = lambda z, a: calls.append(1) or inner(z, a)
    images, state = inputs(policy)
    plan(policy.model, images, state, PlanSettings(alpha=1.0, horizon=2))
    assert len(calls) == 2


def test_policy_centred_samples_split_evenly_over_learned_actors():
    policy = make(actor_std=0.0)
    k = policy.config.num_learned
    actions = [[0.0] * 4] + [[0.1 * (i + 1)] * 4 for i in range(k)]
    set_constant_actors(policy.model, actions)
    images, state = inputs(policy)
    _, _, info = plan(policy.model, images, state, PlanSettings(alpha=1.0, horizon=2, deterministic=True))
    first = info.candidates[0, :, 0]
    n = policy.config.num_samples // k
    for i in range(k):
        assert torch.allclose(first[i * n : (i + 1) * n], torch.full((n,), 0.1 * (i + 1)), atol=1e-5)


def test_a_model_branch_drawn_around_the_bc_actor_refines_pi0s_action():
    """model_branch_first_action=bc_actor: every trajectory's first action is pi_0's plus the BC
    noise (the learned actors' proposals elsewhere), and with equal values the soft selection
    returns exactly pi_0's action; the default draws them around the learned actors."""
    k = None
    for first_action, centre in (("bc_actor", -0.3), ("learned_actors", None)):
        policy = make(
            actor_std=0.0, bc_noise_std=0.05, model_branch_min_ess=0.9, model_branch_first_action=first_action
        )
        k = policy.config.num_learned
        set_constant_actors(policy.model, [[-0.3] * 4] + [[0.1 * (i + 1)] * 4 for i in range(k)])
        images, state = inputs(policy)
        settings = PlanSettings(alpha=1.0, horizon=2, deterministic=True)
        action, _, info = plan(
            policy.model, images, state, settings, generator=torch.Generator().manual_seed(0)
        )
        first = info.candidates[0]
        if centre is None:  # the learned actors' own (noise-free) actions, their mean at the end
            n = policy.config.num_samples // k
            assert torch.allclose(first[:n, 0], torch.full((n,), 0.1), atol=1e-5)
            assert torch.allclose(action, torch.full_like(action, 0.1 * (k + 1) / 2), atol=1e-5)
            continue
        assert (first - centre).abs().max() > 0.01  # drawn with the BC noise ...
        assert abs(float(first.mean()) - centre) < 0.01  # ... around pi_0
        assert torch.allclose(action, torch.full_like(action, centre), atol=1e-6)  # zero critics: ties


def test_the_model_branch_first_action_is_checked():
    with pytest.raises(ValueError, match="model_branch_first_action"):
        tiny_config(model_branch_first_action="elites")


@pytest.mark.parametrize("method, expect_own", [("modem_v2", False), ("centering", True)])
def test_terminal_scoring_excludes_the_own_actor(method, expect_own, monkeypatch):
    policy = make(method, actor_std=0.0)
    k = policy.config.num_learned
    codes = [0.0] + [0.1 * (i + 1) for i in range(k)]
    set_constant_actors(policy.model, [[c] * 4 for c in codes])
    seen = {}
    original = planner.terminal_q

    def spy(model, z, a, heads, chunk_rows):
        seen["a"], seen["heads"] = a.clone(), heads
        return original(model, z, a, heads, chunk_rows)

    monkeypatch.setattr(planner, "terminal_q", spy)
    images, state = inputs(policy)
    plan(policy.model, images, state, PlanSettings(alpha=1.0, horizon=1, deterministic=True))
    a = seen["a"][..., 0]  # (2(K-1), J, M): the action code each head scored
    assert seen["heads"] == slice(2, 2 * policy.config.ensemble_size)  # learned critics only
    for head in range(a.shape[0]):
        critic = head // 2  # learned critic index (actor codes[critic + 1])
        scored = {round(float(x), 4) for x in a[head].unique()}
        own = round(codes[critic + 1], 4)
        if expect_own:
            assert scored == {own}  # one learned pair: the exclusion is disabled
        else:
            others = {round(c, 4) for j, c in enumerate(codes[1:]) if j != critic}
            assert scored == others


def test_ranking_is_mean_plus_w2_std():
    policy = make()
    est = torch.tensor([[1.0, 0.0], [3.0, 0.0]])  # 2 estimates x 2 trajectories
    ranked = rank_estimates(policy.model, est)
    std = est.std(0, unbiased=True)
    assert torch.allclose(ranked, est.mean(0) - 10.0 * std)
    assert ranked[1] > ranked[0]  # the uncertain trajectory loses despite its higher mean
    v1 = make("modem_v1")
    assert torch.allclose(rank_estimates(v1.model, est), est.min(0).values)


def test_elites_and_temperature_in_deterministic_selection():
    policy = make(num_elites=2, temperature=0.5)
    values = torch.tensor([[0.0, 2.0, 1.0, -5.0]])
    first = torch.tensor([[[0.0], [1.0], [0.5], [-1.0]]])
    out = _select(values, first, PlanSettings(deterministic=True), policy.model, None)
    w = torch.softmax(torch.tensor([0.5 * 0.0, 0.5 * -1.0]), 0)  # elites: value 2 (a=1), value 1 (a=.5)
    assert torch.allclose(out, (w[0] * 1.0 + w[1] * 0.5).reshape(1, 1))


def test_exploration_samples_an_elite_with_noise():
    policy = make(num_elites=1, exploration_std=0.1)
    values = torch.tensor([[0.0, 2.0, 1.0]]).repeat(200, 1)
    first = torch.tensor([[[0.0], [0.5], [0.9]]]).repeat(200, 1, 1)
    out = _select(
        values, first, PlanSettings(deterministic=False), policy.model, torch.Generator().manual_seed(0)
    )
    assert abs(out.mean().item() - 0.5) < 0.03 and 0.07 < out.std().item() < 0.13


def test_planned_mean_exploration_is_the_weighted_mean_plus_fixed_noise():
    """exploration='planned_mean': the elites' mean (not a drawn elite), plus noise of
    exploration_std (not the elites' 0.45 spread)."""
    policy = make(num_elites=2, temperature=0.0, exploration_std=0.05, exploration="planned_mean")
    values = torch.tensor([[0.0, 2.0, 1.0]]).repeat(400, 1)
    first = torch.tensor([[[0.0], [0.9], [0.0]]]).repeat(400, 1, 1)  # elites 0.9 and 0.0, mean 0.45
    out = _select(
        values, first, PlanSettings(deterministic=False), policy.model, torch.Generator().manual_seed(0)
    )
    assert abs(out.mean().item() - 0.45) < 0.01 and 0.04 < out.std().item() < 0.06
    det = _select(values, first, PlanSettings(deterministic=True), policy.model, None)
    assert torch.allclose(det, torch.full_like(det, 0.45))


@pytest.mark.parametrize("method", ["modem_v2", "modem_v1"])
def test_planned_mean_exploration_without_noise_is_the_deterministic_plan(method):
    """With zero noise stds the model branches (policy-centred, gaussian) explore with their
    deterministic action, whatever elite the official rule would draw."""
    alpha = 1.0
    kw = dict(exploration="planned_mean", exploration_std=0.0, bc_noise_std=0.0, num_samples=60)
    policy = make(method, actor_std=0.1, **kw)
    images, state = inputs(policy, batch=3)
    acts = {}
    for deterministic in (False, True):
        settings = PlanSettings(alpha=alpha, horizon=2, deterministic=deterministic)
        acts[deterministic], _, info = plan(
            policy.model, images, state, settings, generator=torch.Generator().manual_seed(4)
        )
    assert info.branch() == "model"
    assert torch.allclose(acts[False], acts[True], atol=1e-6)
    policy.config.exploration = "sampled_elite"  # the official rule draws an elite: it differs
    explored, _, _ = plan(
        policy.model,
        images,
        state,
        PlanSettings(alpha=alpha, horizon=2),
        generator=torch.Generator().manual_seed(4),
    )
    assert not torch.allclose(explored, acts[True], atol=1e-3)


def test_planned_mean_exploration_uses_the_bc_noise_std_in_the_bc_branch():
    """The BC branch's exploring action stays as close to pi_0 as seeding's (bc_noise_std), not
    the model branch's exploration_std."""
    policy = make(actor_std=0.1, bc_noise_std=0.02, exploration_std=0.1, exploration="planned_mean")
    images, state = inputs(policy, batch=256)
    g = torch.Generator().manual_seed(0)
    explored, _, _ = plan(policy.model, images, state, PlanSettings(alpha=0.0, horizon=1), generator=g)
    det, _, _ = plan(
        policy.model, images, state, PlanSettings(alpha=0.0, horizon=1, deterministic=True), generator=g
    )
    spread = (explored - det).std().item()
    assert 0.017 < spread < 0.023, spread


def test_exploration_mode_is_checked():
    with pytest.raises(ValueError, match="exploration"):
        tiny_config("modem_v2", exploration="mean")


def test_v1_draws_95_percent_prior_samples_and_5_percent_policy():
    policy = make("modem_v1", num_samples=200, num_elites=10, actor_std=0.0)
    set_constant_actors(policy.model, [[0.0] * 4, [0.3] * 4])
    images, state = inputs(policy)
    _, _, info = plan(
        policy.model,
        images,
        state,
        PlanSettings(alpha=1.0, horizon=2),
        generator=torch.Generator().manual_seed(1),
    )
    prior = info.prior_mask
    assert int(prior.sum()) == 190 and int((~prior).sum()) == 10
    cand = info.candidates[0]
    assert torch.allclose(cand[~prior], torch.full_like(cand[~prior], 0.3), atol=1e-5)
    # N(0, 2^2) clamped to the box: wide, and a good share at the bounds.
    assert cand[prior].std() > 0.6 and (cand[prior].abs() == 1.0).float().mean() > 0.3


def test_v1_warm_starts_from_the_shifted_previous_mean():
    policy = make("modem_v1", num_samples=100, num_elites=10)
    images, state = inputs(policy)
    settings = PlanSettings(alpha=1.0, horizon=3)
    g = torch.Generator().manual_seed(0)
    _, s1, info1 = plan(policy.model, images, state, settings, PlannerState(), g)
    assert torch.equal(info1.initial_mean, torch.zeros_like(info1.initial_mean))
    assert s1.mean.shape == (1, policy.config.horizon, 4) and s1.mean.abs().sum() > 0
    _, s2, info2 = plan(policy.model, images, state, settings, s1, g)
    expected = torch.cat([s1.mean[:, 1:], torch.zeros_like(s1.mean[:, :1])], 1)[:, :3]
    assert torch.allclose(info2.initial_mean, expected)


def test_deterministic_mode_is_reproducible():
    a, b = make(seed=3), make(seed=3)
    for p in (a, b):
        p.eval()
        p.set_env_step(10**6)
    obs = [observation(a.config, 1, seed=s) for s in range(4)]
    acts = [[p.select_action(o) for o in obs] for p in (a, b)]
    for x, y in zip(*acts, strict=True):
        assert torch.equal(x, y)
    a.reset()  # re-seeded: the episode repeats exactly
    assert torch.equal(a.select_action(obs[0]), acts[0][0])


def test_nan_values_fall_back_to_the_bc_action_and_are_counted():
    policy = make()
    with torch.no_grad():
        policy.model.reward[-1].bias.fill_(float("nan"))
    images, state = inputs(policy, batch=2)
    action, _, info = plan(policy.model, images, state, PlanSettings(alpha=1.0, horizon=2))
    bc = policy.model.pi(policy.model.encode(images, state, "bc")[None], slice(0, 1))[0]
    assert info.nan_fallbacks == 2 and torch.allclose(action, bc)


def test_policy_counts_nan_fallbacks(policy):
    policy.set_env_step(10**6)
    with torch.no_grad():
        policy.model.dynamics[0].weight.fill_(float("inf"))
    policy.select_action(observation(policy.config))
    assert int(policy.nan_fallbacks) == 1


def test_non_finite_bc_fallback_raises_instead_of_acting():
    policy = make()
    with torch.no_grad():
        for p in policy.model.parameters():
            p.fill_(float("nan"))
    images, state = inputs(policy)
    with pytest.raises(FloatingPointError, match="non-finite"):
        plan(policy.model, images, state, PlanSettings(alpha=1.0, horizon=2))


def test_bfloat16_planning_runs_and_stays_close():
    policy = make(actor_std=0.0)
    images, state = inputs(policy)
    settings = PlanSettings(alpha=1.0, horizon=2, deterministic=True)
    bf16 = planning_copy(policy.model, torch.bfloat16)
    assert bf16.dtype == torch.bfloat16 and policy.model.dtype == torch.float32
    _, _, i32 = plan(policy.model, images, state, settings, generator=torch.Generator().manual_seed(0))
    _, _, i16 = plan(bf16, images, state, settings, generator=torch.Generator().manual_seed(0))
    v32, v16 = i32.values["model"], i16.values["model"]
    assert torch.isfinite(v16).all() and (v32 - v16).abs().max() < 0.05 * (v32.abs().max() + 1)


@pytest.mark.parametrize(("bc_temperature", "float32"), [(1e4, True), (None, False)])
def test_a_sharp_bc_branch_scores_in_float32_under_a_bfloat16_planner(bc_temperature, float32):
    """With a bf16 planning copy and its float32 reference, a BC branch with its own temperature
    gives the float32 planner's action exactly: Q_0 (slope 0.3, values a hundredth apart between
    samples) weighted in bf16 would tie. At the shared temperature (weights uniform to ~1e-4) it
    stays in the planner's dtype, as the BC actor does."""
    policy = make(
        num_samples=255, bc_noise_std=0.03, bc_branch_min_ess=0.5, bc_branch_temperature=bc_temperature
    )
    model = policy.model
    model.q = lambda z, a, heads=slice(None), detach_params=False: 0.3 * a[..., 0]
    bf16 = planning_copy(model, torch.bfloat16)
    bf16.q = lambda z, a, heads=slice(None), detach_params=False: (0.3 * a[..., 0]).to(torch.bfloat16)
    images, state = inputs(policy, batch=3)
    settings = PlanSettings(alpha=0.0, horizon=1, deterministic=True)
    exact, _, _ = plan(model, images, state, settings, generator=torch.Generator().manual_seed(0))
    mixed, _, _ = plan(
        bf16, images, state, settings, generator=torch.Generator().manual_seed(0), reference=model
    )
    assert torch.equal(mixed, exact) is float32


def test_seeding_and_bc_method_act_with_the_bc_actor():
    for policy in (make(), make("bc")):
        policy.eval()
        policy.set_env_step(0 if policy.config.use_planner else 10**6)
        obs = observation(policy.config)
        action = policy.select_action(obs)
        images, state = policy._stack_online(obs), policy._state(obs, None)
        bc = policy.model.pi(policy.model.encode(images, state, "bc")[None], slice(0, 1))[0]
        assert torch.allclose(action, bc)


@pytest.mark.parametrize("bc_noise_std, expected", [(None, 0.1), (0.03, 0.03), (0.0, 0.0)])
def test_seeding_noise_is_bc_noise_std_defaulting_to_the_actor_std(bc_noise_std, expected):
    """The seeding policy (BC actor alone, exploring) adds noise of std bc_noise_std around pi_0;
    None keeps the official actor_std."""
    policy = make(actor_std=0.1, bc_noise_std=bc_noise_std)
    images, state = inputs(policy, batch=512)
    settings = PlanSettings(alpha=0.0, horizon=1, deterministic=False, mode="actor")
    action, _, _ = plan(policy.model, images, state, settings, generator=torch.Generator().manual_seed(0))
    pi0 = policy.model.pi(policy.model.encode(images, state, "bc")[None], slice(0, 1))[0]
    spread = (action - pi0).std().item()
    assert abs(spread - expected) <= 0.1 * expected + 1e-6, spread


def test_policy_refreshes_its_bf16_copy_when_weights_change(policy):
    policy.config.planner_dtype = "bfloat16"
    first = policy._planning_model()
    assert first.dtype == torch.bfloat16 and policy._planning_model() is first
    with torch.no_grad():
        policy.model.reward[0].weight.add_(1.0)
    assert policy._planning_model() is not first


@pytest.mark.parametrize("fused", [False, True])
def test_policy_refreshes_its_bf16_copy_after_an_optimiser_step(policy, fused):
    """A fused Adam step (the online Learner's) writes the weights without bumping their version
    counters: the planner then acted with the weights of its first call for the whole run."""
    policy.config.planner_dtype = "bfloat16"
    first = policy._planning_model()
    optimizer = torch.optim.Adam(policy.model.reward.parameters(), lr=0.1, fused=fused)
    policy.model.reward[0].weight.sum().backward()
    optimizer.step()
    refreshed = policy._planning_model()
    assert refreshed is not first
    torch.testing.assert_close(
        refreshed.reward[0].weight.float(), policy.model.reward[0].weight, atol=0.02, rtol=0.01
    )


@pytest.fixture
def detected(monkeypatch):
    """`detected(native)`: the bf16 detector answers `native` for every device, and the "auto"
    choices logged so far are forgotten (so the log line is emitted again)."""
    from lerobot_modem.policy import modeling_modem_v2
    from lerobot_modem.utils import cpu

    monkeypatch.setattr(modeling_modem_v2, "_AUTO_LOGGED", set())

    def set_native(native):
        reason = "fake CPU has native bf16 (amx_bf16)" if native else "fake CPU has no native bf16"
        monkeypatch.setattr(cpu, "bf16_support", lambda device: (native, reason))

    return set_native


def test_auto_planner_dtype_is_float32_without_native_bf16_and_says_why(policy, detected, caplog):
    detected(False)
    assert policy.config.planner_dtype == "auto"  # the default
    with caplog.at_level(logging.INFO, logger="lerobot_modem.policy.modeling_modem_v2"):
        assert policy._planning_model() is policy.model
        assert policy._planning_model() is policy.model
    lines = [r.getMessage() for r in caplog.records if r.name == "lerobot_modem.policy.modeling_modem_v2"]
    assert lines == ["planner_dtype=auto -> float32: fake CPU has no native bf16"]  # once


def test_auto_planner_dtype_is_bfloat16_with_native_bf16(policy, detected, caplog):
    detected(True)
    with caplog.at_level(logging.INFO, logger="lerobot_modem.policy.modeling_modem_v2"):
        assert policy._planning_model().dtype == torch.bfloat16
    assert "planner_dtype=auto -> bfloat16: fake CPU has native bf16 (amx_bf16)" in caplog.messages
    valued(policy).eval()
    policy.set_env_step(10**7)
    policy.select_action(observation(policy.config))
    assert policy.last_plan_info.rescored == policy.config.planner_rescore > 0


@pytest.mark.parametrize("dtype", ["float32", "bfloat16"])
@pytest.mark.parametrize("native", [False, True])
def test_explicit_planner_dtype_ignores_the_detector(policy, detected, caplog, dtype, native):
    detected(native)
    policy.config.planner_dtype = dtype
    with caplog.at_level(logging.INFO, logger="lerobot_modem.policy.modeling_modem_v2"):
        assert policy._planning_model().dtype == getattr(torch, dtype)
    assert not [m for m in caplog.messages if "planner_dtype=auto" in m]


def valued(policy, seed=0):
    """Random reward and critic outputs (they are zero-initialised), so trajectories differ in value."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for w in (policy.model.reward[-1].weight, policy.model.q3.weight):
            w.copy_(torch.randn(w.shape, generator=g))
    return policy


def plan_pair(policy, rescore, seed=0, batch=1):
    """fp32 and bf16 plans of `batch` observations on the same samples (bf16 with `rescore`)."""
    policy.config.planner_rescore = rescore
    images, state = inputs(policy, batch=batch, seed=seed)
    settings = PlanSettings(alpha=1.0, horizon=3, deterministic=True)
    bf16 = planning_copy(policy.model, torch.bfloat16)
    a32, _, i32 = plan(policy.model, images, state, settings, generator=torch.Generator().manual_seed(seed))
    a16, _, i16 = plan(
        bf16, images, state, settings, generator=torch.Generator().manual_seed(seed), reference=policy.model
    )
    return (a32, i32), (a16, i16)


@pytest.mark.parametrize(
    "batch, first_action", [(1, "learned_actors"), (3, "learned_actors"), (3, "bc_actor")]
)
def test_bf16_rescore_of_every_trajectory_gives_the_float32_plan(batch, first_action):
    policy = valued(make(num_samples=40, num_elites=8, model_branch_first_action=first_action))
    (a32, i32), (a16, i16) = plan_pair(policy, rescore=40, batch=batch)
    v32, v16 = i32.values["model"], i16.values["model"]
    assert i16.rescored == 40 * batch
    assert torch.allclose(v16, v32, rtol=1e-5, atol=1e-5)
    for row in range(batch):
        assert set(v16[row].topk(8).indices.tolist()) == set(v32[row].topk(8).indices.tolist())
    # the elites' first actions are still the bf16 rollout's (within bf16 rounding)
    assert (a16 - a32).abs().max() < 2e-2


def test_bf16_rescore_replaces_the_values_around_the_elite_boundary_only():
    policy = valued(make(num_samples=40, num_elites=8))
    _, (_, plain) = plan_pair(policy, rescore=0)
    (_, i32), (_, fixed) = plan_pair(policy, rescore=6)
    assert plain.rescored == 0 and fixed.rescored == 6
    v0, v1, v32 = plain.values["model"][0], fixed.values["model"][0], i32.values["model"][0]
    changed = (v0 != v1).nonzero().flatten()
    boundary = v0.argsort(descending=True)[5:11]  # ranks num_elites - 3 .. num_elites + 2
    assert set(changed.tolist()) <= set(boundary.tolist()) and len(changed) > 0
    assert torch.allclose(v1[boundary], v32[boundary], rtol=1e-5, atol=1e-5)
    assert (v0[boundary] - v32[boundary]).abs().max() > 1e-5  # bf16 alone is not exact


def test_float32_planning_never_rescores():
    policy = valued(make())
    images, state = inputs(policy)
    _, _, info = plan(policy.model, images, state, PlanSettings(alpha=1.0, horizon=2), reference=policy.model)
    assert info.rescored == 0


def test_policy_rescores_when_planning_in_bf16(policy):
    valued(policy).eval()
    policy.config.planner_dtype = "bfloat16"
    policy.set_env_step(10**7)  # past seeding and the agency ramp: the model branch
    policy.select_action(observation(policy.config))
    assert policy.last_plan_info.used_model.all()
    assert policy.last_plan_info.rescored == policy.config.planner_rescore > 0
