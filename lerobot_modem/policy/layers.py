"""Building blocks of the MoDem-V2 world model (TD-MPC style)."""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator

import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor, nn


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


def mlp_forward(net: nn.Sequential, x: Tensor) -> Tensor:
    """Run an `mlp` with in-place activations when no graph is recorded (planning): the
    planner is bound by memory traffic of its activations on CPU, not by its matmuls."""
    inplace = not torch.is_grad_enabled()
    layers = [m for m in net if isinstance(m, nn.Linear)]
    for i, layer in enumerate(layers):
        x = F.linear(x.to(layer.weight.dtype), layer.weight, layer.bias)
        if i < len(layers) - 1:
            x = F.elu(x, inplace=inplace)
    return x


class EnsembleLinear(nn.Module):
    """E independent linear layers evaluated with one batched matmul: (E, N, in) -> (E, N, out).

    Members never mix: the output of member e depends only on member e's input and weights,
    which is what lets actor i be trained against critic i alone inside one backward pass.
    """

    def __init__(self, members: int, in_dim: int, out_dim: int, zero: bool = False) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.empty(members, in_dim, out_dim))
        self.bias = nn.Parameter(torch.zeros(members, 1, out_dim))
        for e in range(members):
            if zero:
                nn.init.zeros_(self.weight.data[e])
            else:
                # Orthogonal on the (out, in) view, as nn.Linear would be initialised.
                nn.init.orthogonal_(self.weight.data[e].T)

    def forward(self, x: Tensor, members: slice = slice(None)) -> Tensor:
        return torch.baddbmm(self.bias[members], x, self.weight[members])


class EnsembleLayerNorm(nn.Module):
    """LayerNorm with one affine transform per ensemble member."""

    def __init__(self, members: int, dim: int) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.ones(members, 1, dim))
        self.bias = nn.Parameter(torch.zeros(members, 1, dim))
        self.dim = dim

    def forward(self, x: Tensor, members: slice = slice(None)) -> Tensor:
        return F.layer_norm(x, (self.dim,)) * self.weight[members] + self.bias[members]


def conv_stack(
    in_channels: int, channels: int, image_size: int, max_layers: int
) -> tuple[nn.Sequential, int]:
    """Per-camera conv stack of the official encoder: k7 s2, k5 s2, then k3 s2 while the feature
    map stays >= 2 px (109-53-26-12-5-2 at 224 px). Returns the stack and its flat output size."""
    specs = [(7, 2), (5, 2)] + [(3, 2)] * (max_layers - 2)
    layers: list[nn.Module] = []
    size, c_in = image_size, in_channels
    for i, (k, s) in enumerate(specs):
        out = (size - k) // s + 1
        if out < 2 and i >= 2:
            break
        if out < 1:
            raise ValueError(f"image_size {image_size} is too small for the conv stack (layer {i})")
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
    return _random_shift(images, pad, generator, split=False)


def random_shift_steps(images: Tensor, pad: int, generator: torch.Generator | None = None) -> list[Tensor]:
    """`random_shift` of (T, ..., C, H, W) as T tensors, `random_shift(images)[t]` each (same draws,
    same values), each in its own buffer: a window's T smaller allocations are served from pages
    the allocator already holds, where one buffer for the whole window (over glibc's 32 MiB mmap
    threshold at 64 px, batch 256) is faulted in afresh at every update."""
    if pad <= 0:
        return list(images.unbind(0))
    return _random_shift(images, pad, generator, split=True)


def _random_shift(images: Tensor, pad: int, generator: torch.Generator | None, split: bool):
    if pad <= 0:
        return images
    *lead, _, h, w = images.shape
    n = math.prod(lead)
    dy = torch.randint(0, 2 * pad + 1, (n,), generator=generator)
    dx = torch.randint(0, 2 * pad + 1, (n,), generator=generator)
    if images.device.type != "cpu" or pad >= min(h, w):
        out = _shift_gather(images.reshape(n, *images.shape[-3:]), pad, dy, dx).view(images.shape)
        return list(out.unbind(0)) if split else out
    offsets = zip((dy - pad).tolist(), (dx - pad).tolist(), strict=True)
    parts = [_shift_copy(part, offsets) for part in (images.unbind(0) if split else [images])]
    return parts if split else parts[0]


def _shift_copy(images: Tensor, offsets: Iterator[tuple[int, int]]) -> Tensor:
    """CPU: output pixel (y, x) of image i is source pixel (clamp(y + sy_i), clamp(x + sx_i)),
    (sy_i, sx_i) taken from `offsets` in row-major order of the leading dims.

    Per image, one copy of the in-range block straight from the (unpadded, possibly strided)
    source into channels-last rows, then the replicated border rows and columns copied from the
    output's own edge. This reads and writes each pixel once and never materialises the padded
    batch; measured ~3x faster on CPU than padding the batch and gathering every pixel."""
    *lead, c, h, w = images.shape
    n = math.prod(lead)
    out = images.new_empty(n, h, w, c)
    sources = [images]
    for _ in lead:
        sources = [img for x in sources for img in x.unbind(0)]
    for o, img, (a, b) in zip(out.unbind(0), sources, itertools.islice(offsets, n), strict=True):
        y0, y1, x0, x1 = max(0, -a), h - max(0, a), max(0, -b), w - max(0, b)
        o[y0:y1, x0:x1].copy_(img[:, y0 + a : y1 + a, x0 + b : x1 + b].permute(1, 2, 0))
        if y0:
            o[:y0, x0:x1] = o[y0 : y0 + 1, x0:x1]
        if y1 < h:
            o[y1:, x0:x1] = o[y1 - 1 : y1, x0:x1]
        if x0:
            o[:, :x0] = o[:, x0 : x0 + 1]
        if x1 < w:
            o[:, x1:] = o[:, x1 - 1 : x1]
    return out.view(*lead, h, w, c).movedim(-1, -3)


def _shift_gather(images: Tensor, pad: int, dy: Tensor, dx: Tensor) -> Tensor:
    """Any device: one gather over channels-last pixels of the replicate-padded batch (N, C, H, W)."""
    n, _, h, w = images.shape
    dy, dx = dy.to(images.device), dx.to(images.device)
    padded = F.pad(images, (pad, pad, pad, pad), mode="replicate")
    rows = (torch.arange(h, device=images.device)[None] + dy[:, None])[:, None, :, None]
    cols = (torch.arange(w, device=images.device)[None] + dx[:, None])[:, None, None, :]
    batch = torch.arange(n, device=images.device)[:, None, None, None]
    return padded.permute(0, 2, 3, 1)[batch, rows, cols].squeeze(1).permute(0, 3, 1, 2)


def truncated_noise_action(
    mu: Tensor, std: float, clip: float, generator: torch.Generator | None = None
) -> Tensor:
    """Actor sample: mu + clip(std * eps, +-clip), clamped to the action box with a
    straight-through gradient (so the actor loss still reaches mu at the box edge)."""
    if std <= 0:
        return mu
    # Drawn in float32 whatever the planner dtype, so a bf16 plan sees the same samples as fp32.
    eps = torch.randn(mu.shape, device=mu.device, generator=generator).to(mu.dtype)
    a = mu + (std * eps).clamp(-clip, clip)
    bound = 1.0 - 1e-6
    return a + (a.clamp(-bound, bound) - a).detach()


def default_shift_pad(image_size: int) -> int:
    """Official pad = int(S / 21): 10 px at 224, 3 px at 64."""
    return int(math.floor(image_size / 21))
