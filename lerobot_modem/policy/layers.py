"""Building blocks of the MoDem-V2 world model (TD-MPC style)."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor, nn

from lerobot_modem.policy import kernels


def orthogonal_init(module: nn.Module) -> None:
    """Orthogonal weights and zero biases (official init); convs use the ReLU gain."""
    if isinstance(module, nn.Linear):
        nn.init.orthogonal_(module.weight)
        nn.init.zeros_(module.bias)
    elif isinstance(module, nn.Conv2d):
        nn.init.orthogonal_(module.weight, gain=nn.init.calculate_gain("relu"))
        nn.init.zeros_(module.bias)


def mlp(in_dim: int, hidden: int, out_dim: int, zero_last: bool = False) -> nn.Sequential:
    """Two hidden layers with ELU (dynamics and reward heads)."""
    net = nn.Sequential(
        nn.Linear(in_dim, hidden), nn.ELU(), nn.Linear(hidden, hidden), nn.ELU(), nn.Linear(hidden, out_dim)
    )
    net.apply(orthogonal_init)
    if zero_last:
        nn.init.zeros_(net[-1].weight)
    return net


_FAST_ELU_MIN_NUMEL = 1 << 15


def elu(x: Tensor) -> Tensor:
    """ELU; without autograd, in place: by the fused CPU kernel (`kernels.bias_elu_`) when it
    applies, else, for float32 on CPU, as max(x, exp(min(x, 0)) - 1). With autograd, on a
    CPU tensor that needs a gradient, also in place by the kernel (`_FusedELU`: x must be an
    intermediate no other backward reads, e.g. a matmul's output), else F.elu.

    PyTorch's CPU ELU goes through expm1, which is several times slower than its vectorised
    exp, and the planner is bound by its activations, not its matmuls. exp - 1 differs from
    expm1 by at most 6e-8 in absolute value (float32). Not for bf16 tensors: there exp(x) is
    rounded to 8 bits before the - 1, which would lose the small negative values."""
    if torch.is_grad_enabled():
        fusable = x.dtype in (torch.float32, torch.bfloat16) and x.device.type == "cpu"
        if fusable and x.requires_grad and x.is_contiguous() and kernels.available():
            return _FusedELU.apply(x)
        return F.elu(x)
    if x.is_contiguous() and _fused(x):
        return kernels.bias_elu_(x)  # one pass, float32 arithmetic (see lerobot_modem.policy.kernels)
    if x.dtype != torch.float32 or x.device.type != "cpu" or x.numel() < _FAST_ELU_MIN_NUMEL:
        return F.elu_(x)  # (small tensors: one kernel beats four launches)
    neg = torch.clamp(x, max=0.0).exp_().sub_(1.0)
    return torch.maximum(x, neg, out=x)


class _FusedELU(torch.autograd.Function):
    """ELU with autograd for the training path: the fused kernel in place on x (a matmul's fresh
    output, which no other backward reads) and ELU's backward from the output, g where y > 0
    and g (y + 1) elsewhere (PyTorch's own `elu_backward(is_result=True)`). PyTorch's CPU ELU
    goes through expm1, several times slower than the kernel on the critics' activations."""

    @staticmethod
    def forward(ctx, x: Tensor) -> Tensor:
        kernels.bias_elu_(x)
        ctx.mark_dirty(x)
        ctx.save_for_backward(x)
        return x

    @staticmethod
    def backward(ctx, grad: Tensor) -> Tensor:
        (y,) = ctx.saved_tensors
        return torch.ops.aten.elu_backward(grad, 1.0, 1.0, 1.0, True, y)


def _sigmoid_tanh(x: Tensor) -> Tensor:
    """tanh(x) as 2 sigmoid(2x) - 1, without autograd (the sigmoid's output is reused in place)."""
    return torch.sigmoid(x * 2.0).mul_(2.0).sub_(1.0)


def _kernel_tanh(x: Tensor) -> Tensor:
    return kernels.tanh(x.contiguous())


class _FastTanh(torch.autograd.Function):
    """tanh by `forward_fn` (a faster CPU form of it) with tanh's own backward, g (1 - y^2),
    from the output."""

    @staticmethod
    def forward(ctx, x: Tensor, forward_fn) -> Tensor:
        y = forward_fn(x)
        ctx.save_for_backward(y)
        return y

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Tensor, None]:
        (y,) = ctx.saved_tensors
        return torch.ops.aten.tanh_backward(grad, y), None


def tanh(x: Tensor) -> Tensor:
    """tanh (with autograd when x needs a gradient); on CPU float32 as 2 sigmoid(2x) - 1, bf16
    by the fused kernel (`kernels.tanh`, the values of PyTorch's bf16 tanh).

    PyTorch's CPU tanh is several times slower than its vectorised sigmoid (1.9 against 0.3 ms
    on an (8, 320, 512) float32 tensor, 2-core AVX-512 CPU; 0.84 ms in bf16 against the
    kernel's 0.23), and the critics' heads apply it to every hidden unit of every head at every
    update and planning step. In float32 the two agree to ~1e-7 in absolute value (float32
    rounding of the sigmoid near 0.5); the backward is tanh's own."""
    if x.device.type != "cpu":
        return torch.tanh(x)
    if x.dtype == torch.float32:
        fast = _sigmoid_tanh
    elif x.dtype == torch.bfloat16 and kernels.available():
        fast = _kernel_tanh
    else:
        return torch.tanh(x)
    return _FastTanh.apply(x, fast) if x.requires_grad and torch.is_grad_enabled() else fast(x)


def _fused(x: Tensor) -> bool:
    """The fused CPU kernels apply to x, or to a matmul's (contiguous) output of x: no graph
    recorded, CPU, float32 or bf16."""
    return x.dtype in (torch.float32, torch.bfloat16) and kernels.usable(x)


def linear_elu(x: Tensor, weight: Tensor, bias: Tensor, ensemble: bool = False) -> Tensor:
    """ELU(x W^T + b) (nn.Linear weight) or, with `ensemble`, ELU(x @ W + b) for
    EnsembleLinear's (E, in, out) weight and (E, 1, out) bias. Without autograd on CPU the
    matmul runs without bias and one fused pass adds the bias and applies ELU (PyTorch's
    addmm would first copy the broadcast bias into its output: one more pass); training keeps
    the plain ops."""
    if _fused(x):
        return kernels.bias_elu_(torch.bmm(x, weight) if ensemble else F.linear(x, weight), bias)
    return elu(torch.baddbmm(bias, x, weight) if ensemble else F.linear(x, weight, bias))


def mlp_forward(net: nn.Sequential, x: Tensor) -> Tensor:
    """Run an `mlp` with in-place activations when no graph is recorded (planning): the
    planner is bound by memory traffic of its activations on CPU, not by its matmuls."""
    layers = [m for m in net if isinstance(m, nn.Linear)]
    for layer in layers[:-2]:
        x = linear_elu(x.to(layer.weight.dtype), layer.weight, layer.bias)
    hidden, last = layers[-2], layers[-1]
    x = x.to(hidden.weight.dtype)
    if last.out_features == 1 and last.weight.dtype == torch.float32 and _fused(x):
        # a scalar head (reward) kept float32 by a planning copy: the last hidden layer's bias,
        # ELU and the output layer in one float32 pass, no cast of the hidden activations
        y = F.linear(x, hidden.weight)
        out = kernels.elu_dot(y.reshape(-1, y.shape[-1]), hidden.bias, last.weight[0], last.bias.item())
        return out.view(*y.shape[:-1], 1)
    x = linear_elu(x, hidden.weight, hidden.bias)
    return F.linear(x.to(last.weight.dtype), last.weight, last.bias)


class EnsembleLinear(nn.Module):
    """E independent linear layers evaluated with one batched matmul: (E, N, in) -> (E, N, out).

    Members never mix: the output of member e depends only on member e's input and weights,
    which is what lets actor i be trained against critic i alone inside one backward pass.
    """

    def __init__(
        self, members: int, in_dim: int, out_dim: int, zero: bool = False, seed: int | None = None
    ) -> None:
        """seed: member e is initialised from its own generator seeded `seed + e`, so a member's
        weights do not depend on how many members there are (None: the global RNG, in turn)."""
        super().__init__()
        self.weight = nn.Parameter(torch.empty(members, in_dim, out_dim))
        self.bias = nn.Parameter(torch.zeros(members, 1, out_dim))
        for e in range(members):
            if zero:
                nn.init.zeros_(self.weight.data[e])
            else:
                generator = None if seed is None else torch.Generator().manual_seed(seed + e)
                # Orthogonal on the (out, in) view, as nn.Linear would be initialised.
                nn.init.orthogonal_(self.weight.data[e].T, generator=generator)

    def forward(self, x: Tensor, members: slice = slice(None)) -> Tensor:
        return torch.baddbmm(self.bias[members], x, self.weight[members])

    def forward_elu(self, x: Tensor, members: slice = slice(None)) -> Tensor:
        """ELU(forward(x)), fused without autograd on CPU (see `linear_elu`)."""
        return linear_elu(x, self.weight[members], self.bias[members], ensemble=True)


class EnsembleLayerNorm(nn.Module):
    """LayerNorm with one affine transform per ensemble member."""

    def __init__(self, members: int, dim: int) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.ones(members, 1, dim))
        self.bias = nn.Parameter(torch.zeros(members, 1, dim))
        self.dim = dim

    def forward(self, x: Tensor, members: slice = slice(None)) -> Tensor:
        return F.layer_norm(x, (self.dim,)) * self.weight[members] + self.bias[members]


def conv_geometry(image_size: int, max_layers: int) -> list[tuple[int, int, int]]:
    """(kernel, stride, output size) of each layer of the official encoder's conv stack: k7 s2,
    k5 s2, then k3 s2 while the feature map stays >= 2 px (109-53-26-12-5-2 at 224 px)."""
    specs = [(7, 2), (5, 2)] + [(3, 2)] * (max_layers - 2)
    layers, size = [], image_size
    for i, (k, s) in enumerate(specs):
        out = (size - k) // s + 1
        if out < 2 and i >= 2:
            break
        if out < 1:
            raise ValueError(f"image_size {image_size} is too small for the conv stack (layer {i})")
        layers.append((k, s, out))
        size = out
    return layers


def conv_stack(
    in_channels: int, channels: int, image_size: int, max_layers: int
) -> tuple[nn.Sequential, int]:
    """Per-camera conv stack (`conv_geometry`), ReLU after each conv. Returns the stack and its
    flat output size."""
    layers: list[nn.Module] = []
    size, c_in = image_size, in_channels
    for k, s, out in conv_geometry(image_size, max_layers):
        layers += [nn.Conv2d(c_in, channels, k, s), nn.ReLU()]
        size, c_in = out, channels
    net = nn.Sequential(*layers, nn.Flatten())
    net.apply(orthogonal_init)
    return net, channels * size * size


# Row chunks of a no-grad conv pass keep every activation below glibc's largest mmap threshold
# (32 MiB), so the allocator reuses heap pages instead of faulting fresh ones in on each call;
# the smaller working set also stays closer to the caches.
_CONV_CHUNK_BYTES = 28 << 20


def conv_forward(net: nn.Sequential, x: Tensor) -> Tensor:
    """Run a `conv_stack` with in-place ReLUs (a conv's backward needs its input, not its output,
    so this is safe under autograd too). Without autograd, a large batch runs in row chunks
    (outputs are per row, so chunking changes nothing but the memory traffic)."""
    first = next(m for m in net if isinstance(m, nn.Conv2d))
    size = [(d - k) // s + 1 for d, k, s in zip(x.shape[-2:], first.kernel_size, first.stride, strict=True)]
    row_bytes = first.out_channels * size[0] * size[1] * x.element_size()
    if torch.is_grad_enabled() or len(x) * row_bytes <= _CONV_CHUNK_BYTES:
        return _conv_rows(net, x)
    chunks = math.ceil(len(x) * row_bytes / _CONV_CHUNK_BYTES)
    return torch.cat([_conv_rows(net, part) for part in x.chunk(chunks)])


def _conv_rows(net: nn.Sequential, x: Tensor) -> Tensor:
    # oneDNN's CPU convolutions run on channels-last (NHWC) data; an NCHW input is reordered
    # inside every call. Handing it NHWC once is the same math (the Flatten at the end restores
    # the row-major order) and measured 1.65x faster on a no-grad pass of 320 stacks at 64 px,
    # 1.6x at 224 px, 1.15-1.2x with backward (2-core AVX2 CPU, 1 thread).
    if x.dim() == 4:
        x = x.contiguous(memory_format=torch.channels_last)
    for layer in net:
        x = F.relu_(x) if isinstance(layer, nn.ReLU) else layer(x)
    return x


def random_shift(images: Tensor, pad: int, generator: torch.Generator | None = None) -> Tensor:
    """DrQ-style random shift: replicate-pad by `pad` px and crop back at an integer offset drawn
    independently per image. (..., C, H, W) -> (..., C, H, W), channels-last in memory.

    `images` may be any strided view, e.g. the frame stacks of a training window (T, B, F*C, H, W)
    that share frames: no copy of the whole batch is made before the crop. Offsets are drawn as
    dy (all images, row-major over the leading dims), then dx; image i is then
    padded[i, :, dy_i : dy_i + H, dx_i : dx_i + W] of its replicate-padded version."""
    if pad <= 0:
        return images
    dy, dx = _shift_offsets(images, pad, generator)
    return _shift_rows(images, pad, dy, dx)


def random_shift_steps(images: Tensor, pad: int, generator: torch.Generator | None = None) -> list[Tensor]:
    """`random_shift` of (T, ..., C, H, W) as T tensors, `random_shift(images)[t]` each (same draws,
    same values), each in its own buffer: a window's T smaller allocations are served from pages
    the allocator already holds, where one buffer for the whole window (over glibc's 32 MiB mmap
    threshold at 64 px, batch 256) is faulted in afresh at every update."""
    return random_shift_steps_with_offsets(images, pad, generator)[0]


def random_shift_steps_with_offsets(
    images: Tensor, pad: int, generator: torch.Generator | None = None
) -> tuple[list[Tensor], Tensor]:
    """`random_shift_steps`, and the shift index `shift_index(dy, dx, pad)` of every image,
    (T, ...) in the images' lead layout (all zeros-shift centre when pad <= 0)."""
    lead = images.shape[:-3]
    if pad <= 0:
        return list(images.unbind(0)), torch.zeros(lead, dtype=torch.long, device=images.device)
    dy, dx = _shift_offsets(images, pad, generator)
    per_step = len(dy) // len(images)
    steps = [
        _shift_rows(x, pad, dy[t * per_step : (t + 1) * per_step], dx[t * per_step : (t + 1) * per_step])
        for t, x in enumerate(images.unbind(0))
    ]
    return steps, shift_index(dy, dx, pad).view(lead)


def frames_as_float(frames: Tensor) -> Tensor:
    """Camera frames as float: uint8 frames (0..255, as cameras and the online replay store them)
    -> float32 x / 255 in [0, 1], contiguous in their shape's order; float frames unchanged."""
    if frames.dtype != torch.uint8:
        return frames
    return frames.to(torch.float32, memory_format=torch.contiguous_format).div_(255)


def window_stacks(frames: Tensor, steps: int, stack: int, dtype: torch.dtype | None = None) -> Tensor:
    """Frame stacks 0 .. steps-1 of a window: frames (B, L, C, H, W) -> (steps, B, stack*C, H, W),
    stack t = frames t .. t+stack-1, as a view of the frames made contiguous in `dtype` (None:
    float32 for uint8 frames, else kept). Stack t is channels t*C .. (t+stack)*C of the window
    flattened to (B, L*C, H, W): a window of stack*C channels at stride C, which `unfold` takes
    without a copy (materialising the stacks copied 2x the window, 75 MB at 64 px, batch 64)."""
    x = frames_as_float(frames)
    # (`.to` would keep the frames' strides: new_empty + copy_ converts and packs in one pass)
    x = x.contiguous() if dtype in (None, x.dtype) else x.new_empty(x.shape, dtype=dtype).copy_(x)
    b, length, c, h, w = x.shape
    return x.view(b, length * c, h, w).unfold(1, stack * c, c)[:, :steps].permute(1, 0, 4, 2, 3)


def random_shift_stacks(
    frames: Tensor,
    steps: int,
    stack: int,
    pad: int,
    dtype: torch.dtype | None = None,
    generator: torch.Generator | None = None,
) -> tuple[list[Tensor], Tensor]:
    """`random_shift_steps_with_offsets` of `window_stacks(frames, steps, stack, dtype)`: the same
    draws and the same values, T crops (B, stack*C, H, W), channels-last, each in its own buffer,
    and the (T, B) shift indices. frames (B, L, C, H, W): uint8 (read as x / 255), float32 or
    bfloat16, any strides (e.g. the replay's channels-last uint8 frames as a permuted view).

    On CPU the fused kernel (`kernels.shift_crop`) crops every stack straight from the stored
    frames in one pass: no float32 copy of the window, no converted copy, no padded buffer
    (at 64 px, batch 64, 2 stacked frames, 6 steps: those three passes cost ~12 ms per update
    on a 2-core CPU, the kernel ~2 ms)."""
    out_dtype = dtype or (torch.float32 if frames.dtype == torch.uint8 else frames.dtype)
    b, _, c, h, w = frames.shape
    if pad <= 0:
        stacks = window_stacks(frames, steps, stack, out_dtype)
        return list(stacks.unbind(0)), torch.zeros((steps, b), dtype=torch.long, device=frames.device)
    dy, dx = _draw_offsets(steps * b, pad, generator, frames.device)
    fused = (
        frames.device.type == "cpu"
        and frames.dtype in (torch.uint8, torch.float32, torch.bfloat16)
        and out_dtype in (torch.float32, torch.bfloat16)
        and kernels.available()
    )
    if fused:
        crops = []
        for t in range(steps):
            out = torch.empty((b, h, w, stack * c), dtype=out_dtype)
            kernels.shift_crop(frames, t, dy[t * b : (t + 1) * b], dx[t * b : (t + 1) * b], pad, stack, out)
            crops.append(out.permute(0, 3, 1, 2))
    else:
        stacks = window_stacks(frames, steps, stack, out_dtype)
        crops = [
            _shift_rows(x, pad, dy[t * b : (t + 1) * b], dx[t * b : (t + 1) * b])
            for t, x in enumerate(stacks.unbind(0))
        ]
    return crops, shift_index(dy, dx, pad).view(steps, b)


def shift_index(dy: Tensor, dx: Tensor, pad: int) -> Tensor:
    """The index of the integer shift (dy, dx) in `all_shifts(pad)`: dy * (2 pad + 1) + dx."""
    return dy * (2 * pad + 1) + dx


def all_shifts(pad: int) -> tuple[Tensor, Tensor]:
    """Every integer shift (dy, dx) of `random_shift` with this pad, in `shift_index` order."""
    grid = torch.arange(2 * pad + 1)
    return grid.repeat_interleave(2 * pad + 1), grid.repeat(2 * pad + 1)


@torch.no_grad()
def conv_all_shifts(net: nn.Sequential, images: Tensor, pad: int) -> Tensor:
    """A `conv_stack`'s output on every crop `random_shift` can draw, in `all_shifts` order:
    (N, C, H, W) -> (N, S, flat), S = (2 pad + 1)^2; shift (dy, dx) gives the stack's output on
    padded[:, :, dy : dy + H, dx : dx + W] of the replicate-padded images (up to float rounding).

    Why not S passes: a crop at offset o of the replicate-padded image meets a stride-s
    convolution on the same sampling grid as every crop whose offset agrees with o mod s, and
    their outputs are crops of one convolution over the union of their windows, at offset o // s
    (relative to the group's first). So each layer runs once per group of crops that still share
    a grid: 4 passes over slightly larger maps at the first conv (stride 2) instead of 49 at 64 px,
    pad 3, where that conv is ~70 % of the stack's FLOPs; groups split by the next stride's
    residue as they go deeper, and the last, small layers run once per shift as before (at 64 px
    the 49 shifts cost the FLOPs of ~9 plain passes). Groups are followed depth first, so only one
    map per layer is alive at a time."""
    if pad <= 0:
        return conv_forward(net, images)[:, None]
    layers = list(net)
    kinds = [type(m) for m in layers]
    if kinds[-1] is not nn.Flatten or any(k not in (nn.Conv2d, nn.ReLU) for k in kinds[:-1]):
        raise TypeError(
            f"conv_all_shifts: expected a conv_stack (Conv2d / ReLU layers, then Flatten), got {kinds}"
        )
    n, _, h, w = images.shape
    dy, dx = all_shifts(pad)
    out: Tensor | None = None
    padded = F.pad(images, (pad,) * 4, mode="replicate").contiguous(memory_format=torch.channels_last)

    def descend(fmap: Tensor, crops: list[tuple[int, int, int]], depth: int, size: tuple[int, int]) -> None:
        # crops: (shift index, row offset, column offset) of each crop's window of size `size` in fmap
        nonlocal out
        layer = layers[depth]
        if isinstance(layer, nn.ReLU):
            descend(F.relu_(fmap), crops, depth + 1, size)
        elif isinstance(layer, nn.Flatten):
            if out is None:
                out = images.new_empty(n, len(dy), fmap.shape[1] * size[0] * size[1])
            for j, oy, ox in crops:
                out[:, j] = fmap[:, :, oy : oy + size[0], ox : ox + size[1]].flatten(1)
        else:
            (kh, kw), (sh, sw) = layer.kernel_size, layer.stride
            classes: dict[tuple[int, int], list[tuple[int, int, int]]] = {}
            for crop in crops:
                classes.setdefault((crop[1] % sh, crop[2] % sw), []).append(crop)
            for members in classes.values():
                y0, x0 = min(c[1] for c in members), min(c[2] for c in members)
                y1, x1 = max(c[1] for c in members) + size[0], max(c[2] for c in members) + size[1]
                part = layer(fmap[:, :, y0:y1, x0:x1])
                shifted = [(j, (oy - y0) // sh, (ox - x0) // sw) for j, oy, ox in members]
                descend(part, shifted, depth + 1, ((size[0] - kh) // sh + 1, (size[1] - kw) // sw + 1))

    descend(padded, [(j, int(a), int(b)) for j, (a, b) in enumerate(zip(dy, dx, strict=True))], 0, (h, w))
    assert out is not None
    return out


def _shift_offsets(images: Tensor, pad: int, generator: torch.Generator | None) -> tuple[Tensor, Tensor]:
    return _draw_offsets(math.prod(images.shape[:-3]), pad, generator, images.device)


def _draw_offsets(
    n: int, pad: int, generator: torch.Generator | None, device: torch.device
) -> tuple[Tensor, Tensor]:
    """n shifts: every dy, then every dx (the draw order of every random-shift function here)."""
    dy = torch.randint(0, 2 * pad + 1, (n,), generator=generator)
    dx = torch.randint(0, 2 * pad + 1, (n,), generator=generator)
    return dy.to(device), dx.to(device)


# Frames per block of `_shift_rows` on CPU: the padded block stays in the CPU cache between
# being written and being cropped.
_SHIFT_BLOCK_BYTES = 4 << 20


def _shift_rows(images: Tensor, pad: int, dy: Tensor, dx: Tensor) -> Tensor:
    """Integer-shift crops as whole pixel rows: no per-pixel gather, no per-image loop.

    Block by block, the frames are copied into channels-last rows padded by `pad` replicated
    columns; every output row (W pixels, W*C contiguous values) then starts at a multiple of C
    in that buffer, so the crops are one `index_select` of rows from an overlapping (rows, W*C)
    view of it, and the replicated rows above and below are a clamp of the source row index."""
    *lead, c, h, w = images.shape
    n, wp = len(dy), w + 2 * pad
    out = images.new_empty(n, h, w, c)
    batches = [images.reshape(1, c, h, w)] if images.dim() == 3 else [images]
    while batches[0].dim() > 4:  # a view that does not flatten (frame stacks): walk its lead dims
        batches = [x for batch in batches for x in batch.unbind(0)]
    m = len(batches[0])
    image_bytes = h * wp * c * images.element_size()
    block = max(1, _SHIFT_BLOCK_BYTES // image_bytes) if images.device.type == "cpu" else m
    buf = images.new_empty(min(block, m), h, wp, c)
    arange = torch.arange(max(n, h), device=images.device)
    src_rows = (arange[None, :h] + (dy[:, None] - pad)).clamp_(0, h - 1)  # (N, H)
    in_block = (arange[:n] % m) % block  # image index inside its block
    starts = ((in_block[:, None] * h + src_rows) * wp + dx[:, None]).view(-1)  # in units of C
    out_rows = out.view(n * h, w * c)
    i = 0
    for batch in batches:
        for part in batch.split(block):
            k = len(part)
            b = buf[:k]
            b[:, :, pad : pad + w].copy_(part.permute(0, 2, 3, 1))
            b[:, :, :pad] = b[:, :, pad : pad + 1]
            b[:, :, pad + w :] = b[:, :, pad + w - 1 : pad + w]
            rows = buf.view(-1).as_strided((k * h * wp - w + 1, w * c), (c, 1))
            torch.index_select(rows, 0, starts[i * h : (i + k) * h], out=out_rows[i * h : (i + k) * h])
            i += k
    return out.view(*lead, h, w, c).movedim(-1, -3)


def truncated_noise_action(
    mu: Tensor,
    std: float,
    clip: float,
    generator: torch.Generator | None = None,
    noise: Tensor | None = None,
) -> Tensor:
    """Actor sample: mu + clip(std * eps, +-clip), clamped to the action box with a
    straight-through gradient (so the actor loss still reaches mu at the box edge).

    eps ~ N(0, 1) is drawn from `generator` with mu's shape, or given as `noise` (the same
    draw replayed: the planner's float32 re-score of bf16 trajectories)."""
    if std <= 0:
        return mu
    # Drawn in float32 whatever the planner dtype, so a bf16 plan sees the same samples as fp32.
    eps = noise if noise is not None else torch.randn(mu.shape, device=mu.device, generator=generator)
    eps = eps.to(mu.dtype)
    a = mu + (std * eps).clamp(-clip, clip)
    bound = 1.0 - 1e-6
    if not torch.is_grad_enabled():
        # the same values: c - a is exact for the clamped c near a (Sterbenz), so a + (c - a) == c
        return a.clamp_(-bound, bound)
    return a + (a.clamp(-bound, bound) - a).detach()


def default_shift_pad(image_size: int) -> int:
    """Official pad = int(S / 21): 10 px at 224, 3 px at 64."""
    return int(math.floor(image_size / 21))
