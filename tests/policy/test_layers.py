import torch
import torch.nn.functional as F  # noqa: N812

from lerobot_modem.policy import ModemV2Policy
from lerobot_modem.policy.layers import random_shift
from tests.policy.conftest import tiny_config, training_batch


def test_random_shift_is_a_replicate_padded_crop_per_image():
    torch.manual_seed(0)
    images, pad = torch.rand(40, 2, 9, 11), 2
    out = random_shift(images, pad, torch.Generator().manual_seed(1))
    padded = F.pad(images, (pad, pad, pad, pad), mode="replicate")
    offsets = set()
    for i in range(len(images)):
        matches = [
            (dy, dx)
            for dy in range(2 * pad + 1)
            for dx in range(2 * pad + 1)
            if torch.equal(out[i], padded[i, :, dy : dy + 9, dx : dx + 11])
        ]
        assert matches, i
        offsets.add(matches[0])
    assert len(offsets) > 10  # offsets differ between images
    assert torch.equal(random_shift(images, 0), images)


def test_all_window_stacks_equal_the_per_step_stacks():
    cfg = tiny_config(training_objective="world_model", features=dict(depth=True))
    policy = ModemV2Policy(cfg)
    batch = training_batch(cfg)
    steps = cfg.horizon + 1
    stacked = policy._stack_all_windows(batch, steps)
    for cam in cfg.camera_names:
        expected = torch.stack([policy._stack_window(batch, t)[cam] for t in range(steps)], 0)
        assert torch.equal(stacked[cam], expected)
