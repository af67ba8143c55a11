import json
from types import SimpleNamespace

import pytest
import torch
from lerobot.policies.tdmpc.configuration_tdmpc import TDMPCConfig

from lerobot_modem.policy import ModemV2Config, ModemV2Policy
from tests.policy.conftest import observation, tiny_config, training_batch


def test_save_and_load_reproduce_actions_exactly(tmp_path, policy):
    policy.initialize_learned_from_bc()
    policy.set_env_step(60_000)  # alpha ~ 0.55: both branches occur
    policy.eval()
    policy.save_pretrained(tmp_path)
    loaded = ModemV2Policy.from_pretrained(tmp_path)
    assert int(loaded.env_step) == 60_000
    policy.reset()
    loaded.reset()
    for s in range(5):
        obs = observation(policy.config, batch=2, seed=s)
        assert torch.equal(policy.select_action(obs), loaded.select_action(obs))


def test_a_next_latent_reward_saves_loads_and_plans_the_same(tmp_path):
    torch.manual_seed(0)
    policy = ModemV2Policy(tiny_config(reward_input="next_latent"))
    policy.initialize_learned_from_bc()
    with torch.no_grad():
        policy.model.reward[-1].weight.normal_()  # zero-initialised: give the plans a reward
    policy.set_env_step(10**6)  # alpha 1: every action is the model branch's plan
    policy.eval()
    policy.save_pretrained(tmp_path)
    loaded = ModemV2Policy.from_pretrained(tmp_path)
    assert loaded.config.reward_input == "next_latent"
    assert loaded.model.reward[0].weight.shape == (loaded.config.mlp_dim, loaded.config.latent_dim)
    for s in range(3):
        obs = observation(policy.config, batch=2, seed=s)
        assert torch.equal(policy.select_action(obs), loaded.select_action(obs))


def test_a_policy_that_planned_in_bfloat16_saves_and_loads(tmp_path):
    """The bf16 planning copy (planner_dtype bfloat16, or auto on an AMX / AVX512-BF16 CPU or a
    GPU) is a cache: never in the state dict, so `from_pretrained` of what the engine saved
    works; checkpoints that still hold it (written before the fix) load too."""
    from safetensors.torch import load_file, save_file

    torch.manual_seed(0)
    policy = ModemV2Policy(tiny_config(planner_dtype="bfloat16"))
    policy.initialize_learned_from_bc()
    policy.set_env_step(10**6)  # alpha 1: the model branch plans with the bf16 copy
    policy.eval()
    policy.select_action(observation(policy.config, batch=1, seed=0))
    assert policy._planning_model().dtype == torch.bfloat16
    assert not [k for k in policy.state_dict() if "planning" in k]
    policy.save_pretrained(tmp_path)
    assert int(ModemV2Policy.from_pretrained(tmp_path).env_step) == 10**6
    weights = tmp_path / "model.safetensors"
    old = load_file(weights)
    old.update({f"_planning_cache.{k}": v.to(torch.bfloat16) for k, v in policy.model.state_dict().items()})
    save_file(old, weights)
    loaded = ModemV2Policy.from_pretrained(tmp_path)
    assert torch.equal(loaded.model.pi1.weight, policy.model.pi1.weight)


def test_checkpoint_of_another_policy_type_is_a_clear_error(tmp_path):
    cfg = TDMPCConfig(device="cpu", push_to_hub=False)
    cfg._save_pretrained(tmp_path)
    with pytest.raises(TypeError, match="'tdmpc' config"):
        ModemV2Policy.from_pretrained(tmp_path)


def test_mismatched_weights_are_an_error(tmp_path, policy):
    policy.save_pretrained(tmp_path)
    cfg = json.loads((tmp_path / "config.json").read_text())
    cfg["mlp_dim"] = 64
    (tmp_path / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(RuntimeError):
        ModemV2Policy.from_pretrained(tmp_path)


def test_image_key_not_in_config_is_an_error(policy):
    obs = observation(policy.config)
    obs["observation.images.front"] = obs.pop("observation.images.left")
    with pytest.raises(ValueError, match="front.*not in the config"):
        policy.select_action(obs)


def test_missing_camera_is_an_error(policy):
    obs = observation(policy.config)
    del obs["observation.images.right"]
    with pytest.raises(ValueError, match="missing.*right"):
        policy.select_action(obs)


def test_image_of_another_size_is_an_error(policy):
    obs = observation(policy.config)
    obs["observation.images.left"] = torch.rand(1, 3, 48, 48)
    with pytest.raises(ValueError, match="left.*image size"):
        policy.select_action(obs)


def test_world_model_objective_without_reward_is_an_error():
    cfg = tiny_config(training_objective="world_model")
    policy = ModemV2Policy(cfg)
    batch = training_batch(cfg)
    batch["next.reward"] = 0.0  # what LeRobot's converter inserts when the dataset has no reward
    with pytest.raises(ValueError, match="next.reward"):
        policy.forward(batch)
    meta = SimpleNamespace(features={"observation.state": {}, "action": {}})
    with pytest.raises(ValueError, match="next.reward"):
        ModemV2Policy(tiny_config(training_objective="world_model"), dataset_meta=meta)


def test_unnormalised_actions_with_identity_mapping_are_an_error():
    stats = {"action": {"min": torch.tensor([-3.0, 0, 0, 0]), "max": torch.tensor([2.0, 1, 1, 1])}}
    with pytest.raises(ValueError, match="MIN_MAX"):
        ModemV2Policy(tiny_config(), dataset_stats=stats)


def test_frame_stack_repeats_the_first_frame_after_reset(policy):
    obs = observation(policy.config)
    stacked = policy._stack_online(obs)["left"]
    assert stacked.shape == (1, 6, 32, 32)
    assert torch.equal(stacked[:, :3], stacked[:, 3:])
    nxt = observation(policy.config, seed=1)
    stacked = policy._stack_online(nxt)["left"]
    assert torch.equal(stacked[:, :3], obs["observation.images.left"])
    assert torch.equal(stacked[:, 3:], nxt["observation.images.left"])


def test_rgbd_cameras_stack_four_channels_per_frame():
    policy = ModemV2Policy(tiny_config(features=dict(depth=True)))
    obs = observation(policy.config)
    assert policy._stack_online(obs)["left"].shape == (1, 8, 32, 32)
    assert policy.select_action(obs).shape == (1, 4)


def test_explore_flag_follows_module_mode(policy):
    policy.initialize_learned_from_bc()
    policy.set_env_step(10**6)
    policy.train()
    assert not policy.plan_settings(explore=policy.training).deterministic
    policy.eval()
    obs = observation(policy.config)
    policy.reset()
    a = policy.select_action(obs)
    policy.reset()
    assert torch.equal(a, policy.select_action(obs))


def test_other_config_class_is_rejected_at_construction():
    with pytest.raises(TypeError, match="modem_v2"):
        ModemV2Policy(TDMPCConfig(device="cpu"))
    assert isinstance(tiny_config(), ModemV2Config)


def test_metric_depth_is_scaled_or_refused():
    cfg = tiny_config(features=dict(depth=True))
    policy = ModemV2Policy(cfg)
    obs = observation(cfg)
    obs["observation.images.left_depth"] = torch.full((1, 1, 32, 32), 1250.0)  # mm, as lerobot-train gives
    with pytest.raises(ValueError, match="depth_unit=mm"):
        policy.select_action(obs)
    policy.config.depth_unit = "mm"
    policy.reset()
    stacked = policy._stack_online(obs)["left"]
    assert torch.allclose(stacked[:, 3], torch.full((1, 32, 32), 0.5))  # 1.25 m of a 2.5 m range
    assert policy.select_action(obs).shape == (1, 4)


@pytest.mark.parametrize("method", ["modem_v1", "bc"])
def test_the_bc_policy_and_what_follows_do_not_depend_on_the_ensemble_size(method):
    """Under one seed, modem_v2 (K=4) and the K=2 methods build the same BC encoder, BC actor and
    BC critic, and leave the global RNG in the same state (so BC training draws the same batches
    and shifts): every method of a seed starts from the same BC policy."""

    def build(**kw):
        torch.manual_seed(3)
        policy = ModemV2Policy(tiny_config(**kw))
        return policy, torch.rand(4)

    (big, after_big), (small, after_small) = build(ensemble_size=4), build(method=method)
    assert small.config.ensemble_size == 2 and torch.equal(after_big, after_small)
    a, b = big.model, small.model
    for name, p in a.encoder_bc.named_parameters():
        assert torch.equal(p, dict(b.encoder_bc.named_parameters())[name]), name
    for layer in ("pi1", "pi2", "pi3"):
        assert torch.equal(getattr(a, layer).weight[0], getattr(b, layer).weight[0]), layer
    for layer in ("q1", "q2"):
        assert torch.equal(getattr(a, layer).weight[:2], getattr(b, layer).weight[:2]), layer
    assert not torch.equal(a.pi1.weight[1], a.pi1.weight[2])  # members still differ


def test_a_gated_alpha_stays_under_its_cap_and_the_cap_survives_a_checkpoint(tmp_path):
    cfg = tiny_config(seed_steps=0, agency_ramp_steps=100, agency_gate_step=0.25)
    policy = ModemV2Policy(cfg)
    policy.set_env_step(80)  # the schedule says 0.8
    assert policy.agency_gated and policy.alpha() == 0.0  # nothing earned before an evaluation
    policy.record_gate_evaluation(0.5, episodes=30)
    assert policy.alpha() == 0.25 and policy.plan_settings(explore=True).alpha == 0.25
    policy.record_gate_evaluation(0.5, episodes=30)
    assert policy.alpha() == 0.5
    policy.record_gate_evaluation(0.1, episodes=30)  # worse than the best (0.5, at alpha 0.25): back to 0.25
    assert policy.alpha() == 0.25
    policy.save_pretrained(tmp_path)
    assert ModemV2Policy.from_pretrained(tmp_path).alpha() == 0.25
    policy.set_env_step(10)
    assert policy.alpha() == pytest.approx(0.1)  # the schedule, where it is below the cap


@pytest.mark.parametrize("method", ["modem_v1", "bc"])
def test_methods_without_agency_transfer_are_never_gated(method):
    policy = ModemV2Policy(tiny_config(method, seed_steps=0, agency_gate_step=0.25))
    policy.set_env_step(10)
    assert not policy.agency_gated and policy.alpha() == 1.0
    with pytest.raises(RuntimeError, match="not gated"):
        policy.record_gate_evaluation(1.0, episodes=30)


def test_a_gate_with_a_fixed_evaluation_alpha_is_refused():
    with pytest.raises(ValueError, match="eval_agency_alpha"):
        tiny_config(agency_gate_step=0.25, eval_agency_alpha=1.0)


def test_an_evaluation_that_ties_the_best_counts_as_no_worse_after_the_state_round_trip():
    """24/30 = 0.8 is not exactly representable: the stored best must compare equal to it."""
    policy = ModemV2Policy(tiny_config(seed_steps=0, agency_ramp_steps=100, agency_gate_step=0.25))
    policy.set_env_step(100)
    policy.record_gate_evaluation(24 / 30, episodes=30)
    policy.record_gate_evaluation(24 / 30, episodes=30)
    assert policy.alpha() == 0.5


def test_a_tolerant_gate_hands_over_on_an_evaluation_one_standard_error_below_the_best():
    """24/30 first, then 22/30: strictly worse (back to alpha 0), but within one standard error
    (0.073 at 24/30 over 30 episodes) with `agency_gate_tolerance` 1."""
    alphas = {}
    for tolerance in (0.0, 1.0):
        cfg = tiny_config(
            seed_steps=0, agency_ramp_steps=100, agency_gate_step=0.25, agency_gate_tolerance=tolerance
        )
        policy = ModemV2Policy(cfg)
        policy.set_env_step(100)
        policy.record_gate_evaluation(24 / 30, episodes=30)
        policy.record_gate_evaluation(22 / 30, episodes=30)
        alphas[tolerance] = policy.alpha()
        policy.record_gate_evaluation(19 / 30, episodes=30)  # 0.63: beyond a standard error of 0.8
        alphas[tolerance, "after a worse one"] = policy.alpha()
    assert alphas == {0.0: 0.0, 1.0: 0.5, (0.0, "after a worse one"): 0.0, (1.0, "after a worse one"): 0.25}


def test_a_probing_gate_acts_at_the_next_alpha_and_moves_the_cap_only_where_it_did_no_worse():
    cfg = tiny_config(seed_steps=10, agency_ramp_steps=100, agency_gate_step=0.25, agency_gate_probe=True)
    policy = ModemV2Policy(cfg)
    policy.set_env_step(0)  # seeding: the BC actor acts, so the evaluation only sets the bar
    assert policy.gate_alpha() == 0.0
    policy.record_gate_evaluation(0.5, episodes=30)
    assert policy.alpha() == 0.0
    policy.set_env_step(110)  # the schedule says 1
    with policy.gate_evaluation() as alpha:
        settings = policy.plan_settings(explore=False)
        assert alpha == 0.25 and settings.alpha == 0.25 and settings.mode == "plan"
    assert policy.plan_settings(explore=False).alpha == 0.0  # outside it: the cap
    policy.record_gate_evaluation(0.5, episodes=30)  # 0.25 did no worse: the cap moves there
    assert policy.alpha() == 0.25 and policy.gate_alpha() == 0.5
    policy.record_gate_evaluation(0.3, episodes=30)  # 0.5 did worse: the cap stays at 0.25
    assert policy.alpha() == 0.25 and policy.gate_alpha() == 0.5
    policy.record_gate_evaluation(0.6, episodes=30)
    assert policy.alpha() == 0.5 and policy.gate_alpha() == 0.75


def test_a_branch_gate_compares_the_two_branches_once_the_policy_plans_and_survives_a_checkpoint(tmp_path):
    cfg = tiny_config(
        seed_steps=10, agency_ramp_steps=100, agency_gate_step=0.25, agency_gate_rule="branches"
    )
    policy = ModemV2Policy(cfg)
    policy.set_env_step(5)
    assert policy.gate_alphas() == ()  # seeding: no model branch to compare
    policy.set_env_step(110)  # the schedule says 1
    assert policy.gate_alphas() == (0.0, 1.0) and policy.alpha() == 0.0
    for alpha in policy.gate_alphas():
        with policy.gate_evaluation(alpha) as acting:
            assert acting == alpha and policy.plan_settings(explore=False).alpha == alpha
    policy.record_branch_evaluation(0.6, 0.6, episodes=30)  # a tie: one step
    policy.record_branch_evaluation(0.6, 0.7, episodes=30)
    assert policy.alpha() == 0.5
    policy.save_pretrained(tmp_path)
    assert ModemV2Policy.from_pretrained(tmp_path).alpha() == 0.5
    policy.record_branch_evaluation(0.6, 0.5, episodes=30)  # worse: the BC branch alone
    assert policy.alpha() == 0.0
    with pytest.raises(RuntimeError, match="agency_gate_rule='best'"):
        policy.record_gate_evaluation(0.6, episodes=30)


def test_a_tolerant_branch_gate_counts_a_model_branch_within_its_standard_errors_as_no_worse():
    """22/30 against the BC branch's 24/30: worse strictly, within one standard error (0.073)."""
    caps = {}
    for tolerance in (0.0, 1.0):
        cfg = tiny_config(
            seed_steps=0, agency_ramp_steps=100, agency_gate_step=0.25, agency_gate_rule="branches",
            agency_gate_tolerance=tolerance,
        )  # fmt: skip
        policy = ModemV2Policy(cfg)
        policy.set_env_step(100)
        caps[tolerance] = policy.record_branch_evaluation(24 / 30, 22 / 30, episodes=30).cap
    assert caps == {0.0: 0.0, 1.0: 0.25}


def test_a_best_gate_refuses_a_branch_record_and_a_branch_gate_refuses_a_probe():
    policy = ModemV2Policy(tiny_config(seed_steps=0, agency_gate_step=0.25))
    with pytest.raises(RuntimeError, match="agency_gate_rule='branches'"):
        policy.record_branch_evaluation(0.5, 0.5, episodes=30)
    with pytest.raises(ValueError, match="agency_gate_probe"):
        tiny_config(agency_gate_step=0.25, agency_gate_rule="branches", agency_gate_probe=True)
    with pytest.raises(ValueError, match="agency_gate_rule"):
        tiny_config(agency_gate_step=0.25, agency_gate_rule="paired")


def test_a_gate_probe_without_a_gate_is_refused():
    with pytest.raises(ValueError, match="agency_gate_probe"):
        tiny_config(agency_gate_probe=True)


def test_a_negative_gate_tolerance_is_refused():
    with pytest.raises(ValueError, match="agency_gate_tolerance"):
        tiny_config(agency_gate_step=0.25, agency_gate_tolerance=-1.0)
