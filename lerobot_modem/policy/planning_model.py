"""The planner's fast forms of the world model, apart from the reference `WorldModel`.

`WorldModel` (world_model.py) is the readable model: one plain forward per network, one Q path
(`WorldModel.q`), what training uses. Planning asks for much more of one network than training
does -- every learned critic head scores the terminal actions of the other actors for every
trajectory, the planner's largest cost -- and on a CPU it may run in bfloat16. What makes that
fast lives here, and only here:

* `terminal_q`: the critics' terminal scoring, with the same values as `WorldModel.q` (tested):
  row blocks whose activations stay in the CPU cache, z @ W_z once per head instead of once per
  action, in-place activations, and the fused CPU kernels (`kernels.py`) where they apply;
* `planning_copy`: the model to plan with in a lower precision, with the layers where rounding
  would decide the plan (`float32_parts`) kept in float32.

The planner (planner.py) calls these; the float32 re-score of the elite boundary that a bf16
plan needs (`planner._rescore_boundary`) reads the float32 reference through the same
`terminal_q`.
"""

from __future__ import annotations

import copy

import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor
from torch.optim.optimizer import register_optimizer_step_post_hook

from lerobot_modem.policy import kernels
from lerobot_modem.policy.layers import elu
from lerobot_modem.policy.world_model import WorldModel

# Rows per head up to which `terminal_q` evaluates all heads in one batched pass (op launches, not
# FLOPs, dominate there: the float32 re-score of a few boundary trajectories).
_SMALL_Q_ROWS = 256


def float32_parts(model: WorldModel) -> tuple[str, ...]:
    """Names of the submodules a lower-precision planning copy keeps in float32 (see
    `planning_copy`): the critics' first layer, its LayerNorm and their scalar output layer, the
    reward's output layer and both encoders."""
    kept = (model.q1, model.q1_norm, model.q3, model.reward[-1], model.encoder, model.encoder_bc)
    return tuple(name for name, module in model.named_modules() if any(module is k for k in kept))


# Optimiser steps taken in this process, by any optimiser: part of the planning copy's cache key.
# A fused Adam step (one kernel over all parameters, what the online Learner uses) writes the
# weights without bumping their tensors' `_version` counters, so versions alone missed every
# update and the planner kept acting with the weights of its first call.
_optimizer_steps = [0]


def _count_optimizer_step(optimizer, args, kwargs) -> None:
    _optimizer_steps[0] += 1


register_optimizer_step_post_hook(_count_optimizer_step)


def weights_version(model: WorldModel) -> tuple[int, int]:
    """Changes whenever `model`'s weights may have: an in-place write (the tensors' version
    counters) or any optimiser step in the process (which a fused step does not count)."""
    return sum(p._version for p in model.parameters()), _optimizer_steps[0]


def planning_copy(model: WorldModel, dtype: torch.dtype) -> WorldModel:
    """The model to plan with in `dtype`: the model itself for float32, else a frozen copy whose
    weights are cast once (cheaper than autocast, which casts every weight at every call).

    Some layers keep the original float32 weights (copied, not round-tripped through `dtype`):
    * the scalar outputs (critics' and reward's last layers): rounding a value to bf16 (8 bits)
      would reorder near-tied trajectories; a negligible share of the FLOPs;
    * the critics' first layer (latent + action inputs, ~2% of the FLOPs) and its LayerNorm, see
      `terminal_q`;
    * the encoders (one observation per call, ~5% of the FLOPs): a bf16 latent carries bf16's
      error into every trajectory at once; the float32 latent is also what the float32 re-score
      of the elite boundary starts from (see `planner.plan`)."""
    if dtype == model.dtype:
        return model
    low = copy.deepcopy(model).to(dtype).requires_grad_(False)
    low.cfg = model.cfg  # one config: a planner setting changed later applies to both
    for name in float32_parts(model):
        part = low.get_submodule(name).float()
        part.load_state_dict(model.get_submodule(name).state_dict())
    return low


@torch.no_grad()
def terminal_q(model: WorldModel, z: Tensor, a: Tensor, heads: slice, chunk_rows: int = 1024) -> Tensor:
    """Every head `heads` of `model`'s critics scores several actions at the same latent:
    z (N, latent), a (E, J, N, A) -> (E, J, N), the values of `WorldModel.q` at (z, a[e, j]).

    This is the planner's largest cost (2(K-1) heads x (K-2) actions x N samples through a
    512-512 MLP), so it runs head by head in row blocks whose activations stay in the CPU cache,
    with in-place activations, and the first layer's latent part z @ W_z is computed once per
    head, not once per action."""
    e_count, j_count, n, _ = a.shape
    if j_count * n <= _SMALL_Q_ROWS:
        return _terminal_q_batched(model, z, a, heads)
    block = max(1, chunk_rows // max(n, 1))  # actions per block
    # Each layer runs in its weights' dtype: a bf16 planning copy keeps the first layer, its
    # LayerNorm and tanh in float32 (small matmuls; float32 tanh is ~4x faster than bf16's on
    # CPU and keeps the values more exact) and only the 512x512 layer in bf16.
    z = z.to(model.q1.weight.dtype)
    if _fused_applies(model, z):
        return _terminal_q_fused(model, z, a, heads, block)
    return _terminal_q_blocks(model, z, a, heads, block)


def _terminal_q_batched(model: WorldModel, z: Tensor, a: Tensor, heads: slice) -> Tensor:
    """`terminal_q` for few rows per head: all heads in one batched pass (op launches, not
    FLOPs, dominate there), z @ W_z still once per head."""
    latent = z.shape[-1]
    e_count, j_count, n, a_dim = a.shape
    w1 = model.q1.weight[heads]
    zw = torch.baddbmm(model.q1.bias[heads], z.to(w1.dtype)[None].expand(e_count, -1, -1), w1[:, :latent])
    h = torch.bmm(a.reshape(e_count, j_count * n, a_dim).to(w1.dtype), w1[:, latent:])
    h = h.view(e_count, j_count, n, -1).add_(zw[:, None]).view(e_count, j_count * n, -1)
    return model.q_tail(h, heads).view(e_count, j_count, n)


def _terminal_q_blocks(model: WorldModel, z: Tensor, a: Tensor, heads: slice, block: int) -> Tensor:
    """`terminal_q` in plain PyTorch ops, head by head and block by block."""
    latent = z.shape[-1]
    e_count, j_count, n, _ = a.shape
    w_dtype = model.q1.weight.dtype
    out = torch.empty(e_count, j_count, n, dtype=model.q3.weight.dtype, device=z.device)
    for e, m in enumerate(range(heads.start, heads.stop)):
        w1 = model.q1.weight[m]
        zw = torch.addmm(model.q1.bias[m, 0], z, w1[:latent])  # (N, H)
        for j0 in range(0, j_count, block):
            aj = a[e, j0 : j0 + block].to(w_dtype)  # (jb, N, A)
            h = torch.matmul(aj, w1[latent:]).add_(zw)  # (jb, N, H)
            h = F.layer_norm(h, (h.shape[-1],), model.q1_norm.weight[m, 0], model.q1_norm.bias[m, 0]).tanh_()
            h = h.reshape(-1, h.shape[-1]).to(model.q2.weight.dtype)
            h = torch.addmm(model.q2.bias[m, 0], h, model.q2.weight[m])
            # ELU after the cast: the float32 ELU is faster than bf16's and exact
            h = elu(h.to(model.q3.weight.dtype))
            q = torch.addmm(model.q3.bias[m, 0], h, model.q3.weight[m])
            out[e, j0 : j0 + block] = q.reshape(aj.shape[0], n)
    return out


def _fused_applies(model: WorldModel, z: Tensor) -> bool:
    """The fused CPU kernels apply: float32 first layer, LayerNorm and output layer (always so
    in float32 and in a bf16 planning copy, see `float32_parts`)."""
    f32 = torch.float32
    return (
        model.q1.weight.dtype == f32
        and model.q1_norm.weight.dtype == f32
        and model.q3.weight.dtype == f32
        and model.q2.weight.dtype in (f32, torch.bfloat16)  # (the kernels' storage types)
        and kernels.usable(z)
    )


def _terminal_q_fused(model: WorldModel, z: Tensor, a: Tensor, heads: slice, block: int) -> Tensor:
    """`terminal_q` with the fused kernels: per block, one pass for a @ W_a + zw, LayerNorm, tanh
    and the cast to the 512x512 layer's dtype, that layer's matmul, and one pass for its bias,
    ELU and the scalar output layer (float32 arithmetic in both passes)."""
    latent = z.shape[-1]
    e_count, j_count, n, a_dim = a.shape
    out = torch.empty(e_count, j_count, n, dtype=torch.float32, device=z.device)
    hidden = model.q1.weight.shape[-1]
    buf = torch.empty(min(block, j_count) * n, hidden, dtype=model.q2.weight.dtype, device=z.device)
    eps = 1e-5  # F.layer_norm's default, as EnsembleLayerNorm and WorldModel.q use
    b3 = model.q3.bias[heads, 0, 0].tolist()
    # z @ W_z once per head (its bias is added in the kernel), all before the first head's
    # kernels (one (N, E*H) matmul was slower on CPU: MKL's small-K float32 path)
    zws = [torch.mm(z, model.q1.weight[m, :latent]) for m in range(heads.start, heads.stop)]
    for e, m in enumerate(range(heads.start, heads.stop)):
        w_a, b1 = model.q1.weight[m, latent:], model.q1.bias[m, 0]
        ln_w, ln_b = model.q1_norm.weight[m, 0], model.q1_norm.bias[m, 0]
        w3 = model.q3.weight[m, :, 0].contiguous()
        for j0 in range(0, j_count, block):
            aj = a[e, j0 : j0 + block].reshape(-1, a_dim).float().contiguous()  # (jb*N, A)
            h = kernels.critic_hidden(aj, zws[e], b1, w_a, ln_w, ln_b, eps, buf[: len(aj)])
            h = torch.mm(h, model.q2.weight[m])  # its bias is added in elu_dot
            out[e, j0 : j0 + block] = kernels.elu_dot(h, model.q2.bias[m, 0], w3, b3[e]).view(-1, n)
    return out
