"""Building blocks of the MoDem-V2 world model (TD-MPC style)."""

from __future__ import annotations

import math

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


def random_shift(images: Tensor, pad: int, generator: torch.Generator | None = None) -> Tensor:
    """DrQ-style random shift: replicate-pad by `pad` px and crop back at an integer offset drawn
    independently per image. (N, C, H, W) -> (N, C, H, W).

    One gather over channels-last pixels (measured faster on CPU than per-offset slice copies
    or two axis-wise gathers)."""
    if pad <= 0:
        return images
    n, _, h, w = images.shape
    padded = F.pad(images, (pad, pad, pad, pad), mode="replicate")
    dy = torch.randint(0, 2 * pad + 1, (n,), generator=generator).to(images.device)
    dx = torch.randint(0, 2 * pad + 1, (n,), generator=generator).to(images.device)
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
