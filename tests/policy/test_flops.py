import pytest
import torch  # noqa: F401
from torch.utils.flop_counter import FlopCounterMode

from lerobot_modem.policy import ModemV2Policy, kernels
from lerobot_modem.policy.flops import planner_flops
from lerobot_modem.policy.planner import PlanSettings, plan
from tests.policy.conftest import observation, tiny_config


@pytest.mark.parametrize(
    "method, alpha, branch, reward_input",
    [
        ("modem_v2", 1.0, "model", "latent_action"),
        ("modem_v2", 1.0, "model", "next_latent"),
        ("modem_v1", 1.0, "model", "latent_action"),
        ("modem_v2", 0.0, "bc", "latent_action"),
    ],
)
def test_analytical_flops_match_the_planner(method, alpha, branch, reward_input):
    cfg = tiny_config(method, features=dict(depth=True), iterations=2, reward_input=reward_input)
    policy = ModemV2Policy(cfg)
    obs = observation(cfg)
    images, state = policy._stack_online(obs), policy._state(obs, None)
    # (the PyTorch path: the counter sees aten matmuls, not the fused kernels' dot products)
    with kernels.disabled(), FlopCounterMode(display=False) as counter:
        plan(policy.model, images, state, PlanSettings(alpha=alpha, horizon=3))
    assert counter.get_total_flops() == planner_flops(cfg, horizon=3, branch=branch)


def test_paper_config_flops_are_in_the_expected_range():
    from lerobot.configs.types import FeatureType, PolicyFeature

    from lerobot_modem.policy import ModemV2Config

    inputs = {
        f"observation.images.{c}{d}": PolicyFeature(FeatureType.VISUAL, (1 if d else 3, 224, 224))
        for c in ("left", "right")
        for d in ("", "_depth")
    }
    inputs["observation.state"] = PolicyFeature(FeatureType.STATE, (23,))
    cfg = ModemV2Config(
        input_features=inputs, output_features={"action": PolicyFeature(FeatureType.ACTION, (6,))}
    )
    flops = planner_flops(cfg)
    assert 15e9 < flops < 22e9  # ~18 GFLOP per action: the 80 ms budget is a FLOP problem
    with pytest.raises(ValueError, match="branch"):
        planner_flops(cfg, branch="x")
