"""The modem_v2 processors: LeRobot's pipeline with a floor on degenerate state statistics."""

import torch

from lerobot_modem.policy import ModemV2Policy, make_modem_v2_pre_post_processors
from tests.policy.conftest import tiny_config


def stats(std: list[float]) -> dict:
    return {"observation.state": {"mean": torch.zeros(len(std)), "std": torch.tensor(std)}}


def test_a_dimension_the_demos_never_moved_gives_a_bounded_input():
    """Demo std 1e-3 (a closed gripper, the hand's tilt): a 1 cm / 0.01 rad change must not
    become a normalised input of 10."""
    cfg = tiny_config()
    pre, _ = make_modem_v2_pre_post_processors(cfg, stats([0.2, 0.001, 0.0, 0.3, 0.1, 0.05, 1e-4]))
    x = {"observation.state": torch.full((1, 7), 0.01)}
    out = pre(x)["observation.state"][0]
    assert out.abs().max() <= 0.01 / cfg.state_std_floor + 1e-6
    assert torch.allclose(out[[0, 3]], torch.tensor([0.01 / 0.2, 0.01 / 0.3]))  # others as before


def test_the_floor_is_saved_with_the_processor(tmp_path):
    cfg = tiny_config(state_std_floor=0.1)
    pre, post = make_modem_v2_pre_post_processors(cfg, stats([0.2, 0.001, 0.0, 0.3, 0.1, 0.05, 1e-4]))
    pre.save_pretrained(tmp_path)
    post.save_pretrained(tmp_path)
    ModemV2Policy(cfg).save_pretrained(tmp_path)
    from lerobot.processor import PolicyProcessorPipeline

    loaded = PolicyProcessorPipeline.from_pretrained(tmp_path, config_filename="policy_preprocessor.json")
    x = {"observation.state": torch.full((1, 7), 0.05)}
    assert torch.allclose(loaded(x)["observation.state"], pre(x)["observation.state"])
    assert loaded(x)["observation.state"].abs().max() <= 0.5 + 1e-6


def test_floor_zero_keeps_the_datasets_std():
    cfg = tiny_config(state_std_floor=0.0)
    pre, _ = make_modem_v2_pre_post_processors(cfg, stats([0.2, 0.001, 0.5, 0.3, 0.1, 0.05, 0.2]))
    out = pre({"observation.state": torch.full((1, 7), 0.01)})["observation.state"][0]
    assert torch.allclose(out[1], torch.tensor(10.0), rtol=1e-4)
