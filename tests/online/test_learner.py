"""The learner: separate optimisers and clips for the world model and the actors, moments kept
from the initial fit into online training, the PER round trip."""

import logging

import numpy as np
import pytest
import torch
from torch.utils._python_dispatch import TorchDispatchMode

from lerobot_modem.online.learner import Learner
from lerobot_modem.policy import ModemV2Policy
from tests.policy.conftest import tiny_config, training_batch


def make_policy(**kw) -> ModemV2Policy:
    torch.manual_seed(0)
    policy = ModemV2Policy(tiny_config(training_objective="world_model", **kw))
    policy.initialize_learned_from_bc()
    with torch.no_grad():  # non-zero critics, so the actor losses have a gradient
        for m in (policy.model, policy.model_target):
            m.q3.weight.normal_()
    return policy


def test_model_optimiser_and_its_moments_carry_over_from_the_initial_fit_to_online():
    policy = make_policy()
    learner = Learner(policy, phase="initial_fit")
    batch = training_batch(policy.config)
    for _ in range(3):
        learner.update(dict(batch))
    optimizer = learner.model_optimizer
    dynamics = policy.model.dynamics[0].weight
    moment = optimizer.state[dynamics]["exp_avg"].clone()
    assert optimizer.state[dynamics]["step"] == 3
    learner.set_phase("online")
    assert learner.model_optimizer is optimizer
    assert torch.equal(optimizer.state[dynamics]["exp_avg"], moment)
    learner.update(dict(batch))
    assert optimizer.state[dynamics]["step"] == 4
    # the learned encoder, frozen during the initial fit, starts its own moments now
    encoder_weight = next(policy.model.encoder.parameters())
    assert optimizer.state[encoder_weight]["step"] == 1


def test_the_world_model_and_the_actors_are_clipped_separately():
    """A spike in the actor gradients must not shrink the model's step (with one clip over
    both, a 1e9 actor spike scales the model's gradient below Adam's epsilon)."""
    steps = {}
    for spike in (1.0, 1e9):
        policy = make_policy(grad_clip_norm=1.0)
        learner = Learner(policy, phase="online")
        for layer in (policy.model.pi1, policy.model.pi2, policy.model.pi3):
            layer.weight.register_hook(lambda g, s=spike: g * s)
        before = policy.model.dynamics[0].weight.detach().clone()
        result = learner.update(dict(training_batch(policy.config)))
        steps[spike] = policy.model.dynamics[0].weight.detach() - before
        assert result.info["pi_grad_norm"] > 0 and result.info["grad_norm"] > 0
    assert steps[1.0].abs().max() > 0 and torch.equal(steps[1e9], steps[1.0])


def test_actor_optimiser_moves_only_the_learned_actors():
    policy = make_policy()
    learner = Learner(policy, phase="online")
    bc_actor = policy.model.pi1.weight[0].detach().clone()
    learned = policy.model.pi1.weight[1].detach().clone()
    learner.update(dict(training_batch(policy.config)))
    assert torch.equal(policy.model.pi1.weight[0], bc_actor)
    assert not torch.equal(policy.model.pi1.weight[1], learned)


def test_update_returns_priorities_and_applies_per_weights():
    policy = make_policy()
    learner = Learner(policy, phase="initial_fit")
    result = learner.update(dict(training_batch(policy.config)), np.full(4, 0.5, np.float32))
    assert result.priorities.shape == (4,) and (result.priorities >= 0).all()
    assert {"loss", "grad_norm", "model_loss"} <= set(result.info)


def test_checkpoint_round_trip():
    policy = make_policy()
    learner = Learner(policy, phase="online")
    learner.update(dict(training_batch(policy.config)))
    restored = Learner(make_policy(), phase="initial_fit")
    restored.load_state_dict(learner.state_dict())
    assert restored.phase == "online"
    assert (
        restored.model_optimizer.state_dict()["state"].keys()
        == learner.model_optimizer.state_dict()["state"].keys()
    )
    with pytest.raises(ValueError, match="not a MoDem-V2 learner checkpoint"):
        restored.load_state_dict({"state": {}, "param_groups": []})  # a bare torch optimiser's


class MatmulDtypes(TorchDispatchMode):
    """The input dtypes of every matmul and convolution run under it."""

    def __init__(self):
        super().__init__()
        self.seen = set()

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        if func.__name__.split(".")[0] in ("bmm", "baddbmm", "mm", "addmm", "convolution"):
            self.seen.add(args[0].dtype)
        return func(*args, **(kwargs or {}))


def test_a_bfloat16_update_runs_its_matmuls_in_bf16_and_keeps_float32_state():
    """update_dtype bfloat16: the convolutions and matmuls of the update run in bf16 (autocast),
    while weights, gradients, optimiser moments and the loss stay float32; the step is close to
    the float32 one (same batch, same start)."""
    batch = training_batch(tiny_config(training_objective="world_model"))
    steps = {}
    for dtype in ("float32", "bfloat16"):
        policy = make_policy(update_dtype=dtype)
        learner = Learner(policy, phase="online")
        torch.manual_seed(1)
        with MatmulDtypes() as mode:
            result = learner.update(dict(batch))
        assert mode.seen == {torch.float32 if dtype == "float32" else torch.bfloat16}, mode.seen
        assert all(p.dtype == torch.float32 for p in policy.parameters())
        moments = learner.model_optimizer.state_dict()["state"].values()
        assert all(s["exp_avg"].dtype == torch.float32 for s in moments)
        assert np.isfinite(result.info["loss"])
        steps[dtype] = (result.info["loss"], policy.model.dynamics[0].weight.detach().clone())
    assert steps["bfloat16"][0] == pytest.approx(steps["float32"][0], rel=0.05)
    assert torch.allclose(steps["bfloat16"][1], steps["float32"][1], atol=1e-3)


def test_a_bfloat16_update_crops_bf16_frames_with_the_values_autocast_would_cast_to(monkeypatch):
    """Under bf16 autocast the window's frames are converted once before the crops: the same
    update as cropping float32 frames and letting autocast cast each crop."""
    from lerobot_modem.policy import modeling_modem_v2

    batch = training_batch(tiny_config(training_objective="world_model"))
    cropped, crop = [], modeling_modem_v2.augment_window

    def spy(*args):
        images, shifts = crop(*args)
        cropped.append({x.dtype for steps in images.values() for x in steps})
        return images, shifts

    monkeypatch.setattr(modeling_modem_v2, "augment_window", spy)
    results = []
    for convert in (True, False):
        if not convert:
            monkeypatch.setattr(modeling_modem_v2, "_autocast_dtype", lambda device: None)
        policy = make_policy(update_dtype="bfloat16")
        torch.manual_seed(1)
        info = Learner(policy, phase="online").update(dict(batch)).info
        results.append((info, [p.detach().clone() for p in policy.parameters()]))
    (info, params), (ref_info, ref_params) = results
    assert cropped == [{torch.bfloat16}, {torch.float32}]  # the crops of each update's frames
    assert info == ref_info
    assert all(torch.equal(p, q) for p, q in zip(params, ref_params, strict=True))


@pytest.mark.parametrize("native", [False, True])
def test_auto_update_dtype_is_bfloat16_where_the_device_computes_it_natively(native, monkeypatch, caplog):
    from lerobot_modem.policy import modeling_modem_v2
    from lerobot_modem.utils import cpu

    monkeypatch.setattr(modeling_modem_v2, "_AUTO_LOGGED", set())
    reason = "fake CPU has native bf16" if native else "fake CPU has no native bf16"
    monkeypatch.setattr(cpu, "bf16_support", lambda device: (native, reason))
    learner = Learner(make_policy(update_dtype="auto"), phase="online")
    batch = training_batch(tiny_config(training_objective="world_model"))
    with caplog.at_level(logging.INFO, logger=modeling_modem_v2.__name__), MatmulDtypes() as mode:
        learner.update(dict(batch))
        learner.update(dict(batch))
    assert mode.seen == {torch.bfloat16 if native else torch.float32}, mode.seen
    expected = f"update_dtype=auto -> {'bfloat16' if native else 'float32'}: {reason}"
    assert [m for m in caplog.messages if m.startswith("update_dtype=")] == [expected]  # once


def test_update_dtype_is_checked():
    with pytest.raises(ValueError, match="update_dtype"):
        tiny_config(update_dtype="float16")
