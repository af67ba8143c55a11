import contextlib

import pytest
import torch
import torch.nn.functional as F  # noqa: N812

from lerobot_modem.policy import ModemV2Policy, kernels, layers
from lerobot_modem.policy.layers import (
    all_shifts,
    conv_all_shifts,
    conv_forward,
    conv_stack,
    elu,
    random_shift,
    random_shift_steps,
    tanh,
)
from lerobot_modem.policy.objectives import augment, augment_steps
from lerobot_modem.policy.planning_model import float32_parts, planning_copy, terminal_q
from tests.policy.conftest import all_window_stacks, tiny_config, training_batch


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
    stacked = all_window_stacks(policy, batch, steps)
    converted = all_window_stacks(policy, batch, steps, torch.bfloat16)
    for cam in cfg.camera_names:
        expected = torch.stack([policy._stack_window(batch, t)[cam] for t in range(steps)], 0)
        assert torch.equal(stacked[cam], expected)
        assert converted[cam].dtype == torch.bfloat16 and torch.equal(converted[cam], expected.bfloat16())


def _reference_shift(images: torch.Tensor, pad: int, seed: int) -> torch.Tensor:
    """The definition: offsets dy (all images) then dx drawn from `seed`; image i is the crop
    padded[i, :, dy_i : dy_i + H, dx_i : dx_i + W] of its replicate-padded version."""
    flat = images.reshape(-1, *images.shape[-3:])
    g = torch.Generator().manual_seed(seed)
    dy = torch.randint(0, 2 * pad + 1, (len(flat),), generator=g)
    dx = torch.randint(0, 2 * pad + 1, (len(flat),), generator=g)
    padded = F.pad(flat, (pad, pad, pad, pad), mode="replicate")
    h, w = images.shape[-2:]
    crops = [
        padded[i, :, a : a + h, b : b + w]
        for i, (a, b) in enumerate(zip(dy.tolist(), dx.tolist(), strict=True))
    ]
    return torch.stack(crops).reshape(images.shape)


@pytest.mark.parametrize("block", [None, 1, 2])  # images per CPU block (None: all in one)
@pytest.mark.parametrize("pad", [1, 3, 5, 12])  # 12: more than the image width
def test_random_shift_equals_the_padded_crop_definition_on_strided_frame_stacks(pad, block, monkeypatch):
    # A window's frame stacks as views (T, B, F*C, H, W) that share frames, as forward() builds
    # them: the crop reads them in place and must equal the definition image by image.
    torch.manual_seed(0)
    b, f, c, h, w, steps = 3, 2, 3, 12, 10, 4
    if block is not None:
        monkeypatch.setattr(layers, "_SHIFT_BLOCK_BYTES", block * h * (w + 2 * pad) * f * c * 4)
    frames = torch.rand(b, f - 1 + steps, c, h, w)
    stacks = frames.unfold(1, f, 1).permute(1, 0, 5, 2, 3, 4).reshape(steps, b, f * c, h, w)
    assert not stacks.is_contiguous()
    out = random_shift(stacks, pad, torch.Generator().manual_seed(7))
    assert out.shape == stacks.shape
    assert torch.equal(out, _reference_shift(stacks, pad, 7))
    # Channels-last frames, and the (T*B) batch the encoders take is a view, not a copy.
    flat_out = out.reshape(steps * b, f * c, h, w)
    assert flat_out.data_ptr() == out.data_ptr()
    assert flat_out.is_contiguous(memory_format=torch.channels_last)
    # Per step, in separate buffers: the same draws and values.
    per_step = random_shift_steps(stacks, pad, torch.Generator().manual_seed(7))
    assert len(per_step) == steps
    for t, x in enumerate(per_step):
        assert torch.equal(x, out[t]) and x.is_contiguous(memory_format=torch.channels_last)


@pytest.mark.parametrize("fused", [True, False])  # the CPU kernel, and the stacked-window path
@pytest.mark.parametrize("stored", ["uint8_channels_last", "float32", "bfloat16"])
@pytest.mark.parametrize("out_dtype", [None, torch.bfloat16])
@pytest.mark.parametrize("stack,c,pad", [(2, 3, 3), (3, 4, 12), (1, 1, 1)])
def test_random_shift_stacks_equal_the_crops_of_the_stacked_window(fused, stored, out_dtype, stack, c, pad):
    """Crops cut straight from a window's frames: the draws and values of stacking the window
    (uint8 frames read as x / 255, then `out_dtype`) and cropping each step's stacks."""
    if fused and not kernels.available():
        pytest.skip("fused kernels not built here")
    torch.manual_seed(0)
    b, h, w, steps = 3, 11, 9, 4
    raw = torch.randint(0, 256, (b, stack - 1 + steps, h, w, c), dtype=torch.uint8)
    frames = raw.permute(0, 1, 4, 2, 3)  # the replay's channels-last frames, as a view
    if stored != "uint8_channels_last":
        frames = (frames.float() / 255).to(getattr(torch, stored))
    as_float = layers.frames_as_float(frames)
    expected_stacks = layers.window_stacks(as_float, steps, stack, out_dtype)
    with contextlib.nullcontext() if fused else kernels.disabled():
        torch.manual_seed(3)
        crops, shifts = layers.random_shift_stacks(frames, steps, stack, pad, out_dtype)
    torch.manual_seed(3)
    expected, expected_shifts = layers.random_shift_steps_with_offsets(expected_stacks, pad)
    assert torch.equal(shifts, expected_shifts) and shifts.shape == (steps, b)
    assert len(crops) == steps
    for x, y in zip(crops, expected, strict=True):
        assert x.dtype == y.dtype == (out_dtype or as_float.dtype)
        assert x.shape == (b, stack * c, h, w) and x.is_contiguous(memory_format=torch.channels_last)
        assert torch.equal(x, y)
    assert len({x.data_ptr() for x in crops}) == steps  # each step in its own buffer


def test_random_shift_stacks_without_a_pad_are_the_stacks():
    frames = torch.randint(0, 256, (2, 4, 3, 5, 5), dtype=torch.uint8)
    crops, shifts = layers.random_shift_stacks(frames, 3, 2, 0)
    stacks = layers.window_stacks(frames, 3, 2)
    assert all(torch.equal(x, stacks[t]) for t, x in enumerate(crops)) and not shifts.any()
    assert torch.equal(stacks[1], (frames[:, 1:3].float() / 255).flatten(1, 2))


def test_random_shift_offsets_stay_within_pad_and_are_independent_per_image():
    # Each image is a ramp (value = its row * 100 + its column), so the offset of a crop can be
    # read off its centre pixel: the shift is an integer in [-pad, pad] on each axis.
    pad, n, h, w = 3, 400, 16, 16
    ramp = (torch.arange(h)[:, None] * 100 + torch.arange(w)[None]).float()
    images = ramp.expand(n, 2, h, w)  # a stride-0 batch: any strides are accepted
    out = random_shift(images, pad, torch.Generator().manual_seed(0))
    centre = out[:, 0, h // 2, w // 2]
    sy = torch.div(centre, 100, rounding_mode="floor") - h // 2
    sx = centre % 100 - w // 2
    assert sy.abs().max() <= pad and sx.abs().max() <= pad
    assert set(sy.long().tolist()) == set(range(-pad, pad + 1))
    assert set(sx.long().tolist()) == set(range(-pad, pad + 1))
    assert abs(torch.corrcoef(torch.stack([sy, sx]))[0, 1]) < 0.2  # dy and dx drawn independently
    assert torch.equal(out[:, 0], out[:, 1])  # every channel of one image moves together
    assert torch.equal(
        out[:, 0],
        ramp[
            (torch.arange(h)[None, :, None] + sy[:, None, None].long()).clamp(0, h - 1),
            (torch.arange(w)[None, None, :] + sx[:, None, None].long()).clamp(0, w - 1),
        ],
    )


def test_augment_shifts_each_window_step_independently_and_the_stacked_frames_together():
    # One frame stack (both of its frames) is one image with one shift; every step t and every
    # sample b of a window gets its own shift (docs/algorithm.md: augmentation in every model update).
    cfg = tiny_config(training_objective="world_model", features=dict(cameras=("top",)))
    policy = ModemV2Policy(cfg)
    batch = training_batch(cfg, batch=6)
    key = cfg.camera_keys("top")[0]
    h = cfg.image_size[0]
    ramp = (torch.arange(h)[:, None] * 100 + torch.arange(h)[None]).float()
    batch[key] = ramp.expand_as(batch[key]).clone()
    steps = cfg.horizon + 1
    stacks = all_window_stacks(policy, batch, steps)
    torch.manual_seed(3)
    out = augment(stacks, 3, True)["top"]  # (T, B, F*C, H, W)
    assert torch.equal(augment(stacks, 3, False)["top"], stacks["top"])
    torch.manual_seed(3)
    assert torch.equal(torch.stack(augment_steps(stacks, 3, True)["top"]), out)
    assert torch.equal(torch.stack(augment_steps(stacks, 3, False)["top"]), stacks["top"])
    centre = out[..., h // 2, h // 2]  # (T, B, F*C)
    assert (centre == centre[..., :1]).all()  # all frames and channels of one stack move together
    offsets = centre[..., 0].flatten().tolist()
    assert len(set(offsets)) > steps  # steps and samples differ


def test_conv_forward_equals_the_sequential_stack_in_chunks_and_with_autograd(monkeypatch):
    torch.manual_seed(0)
    net, _ = conv_stack(6, 8, 32, 6)
    x = torch.rand(10, 6, 32, 32).contiguous(memory_format=torch.channels_last)
    expected = net(x)
    monkeypatch.setattr(layers, "_CONV_CHUNK_BYTES", 3 * 8 * 13 * 13 * 4)  # 4 chunks of <= 3 rows
    with torch.no_grad():
        assert torch.allclose(conv_forward(net, x), expected, atol=1e-6)
    out = conv_forward(net, x)  # in-place ReLUs under autograd: same values and gradients
    assert torch.allclose(out, expected, atol=1e-6)
    grads = torch.autograd.grad(out.square().sum(), list(net.parameters()))
    expected_grads = torch.autograd.grad(expected.square().sum(), list(net.parameters()))
    for g, e in zip(grads, expected_grads, strict=True):
        assert torch.allclose(g, e, atol=1e-5)


@pytest.mark.parametrize(
    ("size", "pad", "layers_"),
    [(64, 3, 6), (32, 1, 6), (50, 2, 6), (37, 4, 3), (20, 3, 2)],  # 64 px: the quickstart's geometry
)
def test_conv_all_shifts_equals_the_stack_on_every_padded_crop(size, pad, layers_):
    """The shared pass gives, for each shift in `all_shifts` order, the conv stack's output on
    that crop of the replicate-padded frames (the crop `random_shift` draws)."""
    torch.manual_seed(0)
    net, flat = conv_stack(6, 8, size, layers_)
    x = torch.rand(5, 6, size, size)
    padded = F.pad(x, (pad,) * 4, mode="replicate")
    dy, dx = all_shifts(pad)
    with torch.no_grad():
        expected = torch.stack(
            [
                net(padded[:, :, a : a + size, b : b + size])
                for a, b in zip(dy.tolist(), dx.tolist(), strict=True)
            ],
            1,
        )
    out = conv_all_shifts(net, x, pad)
    assert out.shape == (5, (2 * pad + 1) ** 2, flat)
    torch.testing.assert_close(out, expected, rtol=1e-5, atol=1e-6)
    assert not torch.allclose(out[:, 0], out[:, -1])  # the shifts' outputs differ
    torch.testing.assert_close(conv_all_shifts(net, x, 0), net(x)[:, None], rtol=1e-5, atol=1e-6)


def test_conv_all_shifts_refuses_a_stack_it_cannot_share():
    """Only convolutions and ReLUs keep a crop's output a crop of the larger map's output."""
    net = torch.nn.Sequential(torch.nn.Conv2d(3, 4, 3, 2), torch.nn.BatchNorm2d(4), torch.nn.Flatten())
    with pytest.raises(TypeError, match="conv_stack"):
        conv_all_shifts(net, torch.rand(2, 3, 16, 16), 2)


FUSED = pytest.param(True, marks=pytest.mark.skipif(not kernels.available(), reason="no fused kernels here"))


@pytest.mark.parametrize("fused", [FUSED, False])  # the fused kernel, the PyTorch fast path
def test_fast_elu_matches_elu_in_every_dtype_and_mode(fused):
    x = torch.linspace(-20, 5, 100_001)  # above the fast path's size threshold
    x = torch.cat([x, -torch.logspace(-12, 0, 1001)])  # tiny negatives: expm1, not exp - 1
    with contextlib.ExitStack() as stack:
        if not fused:
            stack.enter_context(kernels.disabled())
        # (float32: within 2 ulp of 1 on the fused path, where ELU is near -1)
        for dtype, tol in ((torch.float32, 2.4e-7 if fused else 1e-7), (torch.bfloat16, 0.0)):
            xd = x.to(dtype)
            expected = F.elu(xd.float()).to(dtype) if dtype == torch.bfloat16 else F.elu(xd)
            with torch.no_grad():
                got = elu(xd.clone())
            err = (got.float() - expected.float()).abs()
            assert got.dtype == dtype and err.max() <= tol
            if fused and dtype == torch.float32:  # relative accuracy near 0 too (a few ulp)
                assert (err / expected.abs().clamp_min(1e-30)).max() < 5e-7
    small = torch.randn(8, requires_grad=True)
    elu(small * 1.0).sum().backward()  # with autograd: the kernel in place, ELU's backward
    assert torch.allclose(small.grad, torch.where(small > 0, 1.0, small.exp()).detach())


@pytest.mark.skipif(not FUSED, reason="the fused kernels are not built here")
@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_elu_with_autograd_matches_f_elu_in_value_and_gradient(dtype):
    torch.manual_seed(0)
    w = torch.randn(16, 300, requires_grad=True)
    x, weights = torch.randn(200, 16) * 3, torch.randn(300)

    def run(activation):
        w.grad = None
        y = activation((x @ w).to(dtype))  # a matmul's output, as in the networks
        (y.float() * weights).sum().backward()
        return y.detach().float(), w.grad.clone()

    (got, grad), (expected, ref_grad) = run(elu), run(F.elu)
    assert (got - expected).abs().max() <= (
        1e-7 if dtype == torch.float32 else 0.0
    ) * expected.abs().max() + 1e-7
    # bf16: the backward reads the rounded output (y + 1 for x < 0), as bf16 as the gradient itself
    assert (grad - ref_grad).abs().max() <= (1e-6 if dtype == torch.float32 else 4e-3) * ref_grad.abs().max()


def test_fast_tanh_matches_tanh_in_value_and_gradient():
    x = torch.cat(
        [torch.linspace(-30, 30, 200_001), torch.logspace(-12, 0, 1001), -torch.logspace(-12, 0, 1001)]
    )
    with torch.no_grad():
        got = tanh(x)
    # float32 rounding of the sigmoid near 0.5: absolute, not relative, accuracy near 0
    assert got.dtype == torch.float32 and (got - torch.tanh(x)).abs().max() <= 2.4e-7
    assert got.abs().max() <= 1.0 and got[0] == -1.0 and got[200_000] == 1.0
    leaf = x.clone().requires_grad_(True)
    weights = torch.randn_like(x)
    (tanh(leaf) * weights).sum().backward()  # through the autograd Function
    expected = weights * (1 - torch.tanh(x) ** 2)
    assert (leaf.grad - expected).abs().max() <= 5e-7 * weights.abs().max()
    # bf16 (the fused kernel on CPU, else torch.tanh): PyTorch's bf16 values, and its gradient
    half = x.to(torch.bfloat16)
    for context in (contextlib.nullcontext(), kernels.disabled()):
        with context:
            assert torch.equal(tanh(half), torch.tanh(half))
            leaf, ref = half.clone().requires_grad_(True), half.clone().requires_grad_(True)
            (tanh(leaf) * weights.bfloat16()).sum().backward()
            (torch.tanh(ref) * weights.bfloat16()).sum().backward()
            assert torch.equal(leaf.grad, ref.grad)


@pytest.mark.parametrize(
    "rows, fused", [(30, True), (510, FUSED), (510, False)]
)  # batched over heads / head by head in row blocks, with the fused kernels or PyTorch ops
def test_terminal_critic_forms_equal_the_training_critic(rows, fused):
    torch.manual_seed(0)
    model = ModemV2Policy(tiny_config()).model
    with torch.no_grad():
        model.q3.weight.normal_()
    g = torch.Generator().manual_seed(0)
    z, a = torch.randn(rows, 8, generator=g), torch.rand(10, 4, rows, 4, generator=g) * 2 - 1
    heads = model.q_heads(slice(1, None))
    with torch.no_grad(), contextlib.ExitStack() as stack:
        if not fused:
            stack.enter_context(kernels.disabled())
        got = terminal_q(model, z, a, heads, chunk_rows=700)
        zs = z[None].expand(10, -1, -1)
        expected = torch.stack([model.q(zs, a[:, j], heads) for j in range(4)], 1)
    assert torch.allclose(got, expected, atol=1e-5, rtol=1e-5)


def test_bf16_planning_copy_keeps_the_exact_float32_weights_where_it_stays_float32():
    model = ModemV2Policy(tiny_config()).model
    with torch.no_grad():
        for p in model.parameters():
            p.normal_()  # values that bf16 cannot hold exactly
    low = planning_copy(model, torch.bfloat16)
    kept = float32_parts(model)
    assert "reward.4" in kept and "reward.2" not in kept  # the scalar output, not a hidden layer
    for name, p in low.named_parameters():
        original = model.get_parameter(name)
        if name.startswith(tuple(f"{k}." for k in kept)):
            assert p.dtype == torch.float32 and torch.equal(p, original), name
        else:
            assert p.dtype == torch.bfloat16 and torch.equal(p, original.to(torch.bfloat16)), name
    assert low.cfg is model.cfg
