"""The MoDem-V2 world model: every network of the agent in one module (paper eq. 1).

h   encoder: one conv stack per camera + an MLP over proprioception, fused additively (official)
d   latent dynamics d(z, a) -> z'
R   reward R(z, a) -> r
pi  K actors; pi_0 is the BC actor (frozen after BC), pi_1..pi_{K-1} are learned
Q   K critics with two heads each (members 2i, 2i+1 belong to critic i)

The BC pair always works on the latent of the BC encoder (`encoder_bc`), the learned pairs on the
latent of the learned encoder (`encoder`), which starts as a copy of the BC encoder.
"""

from __future__ import annotations

import copy

import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor, nn

from lerobot_modem.policy import kernels
from lerobot_modem.policy.configuration_modem_v2 import ModemV2Config
from lerobot_modem.policy.layers import (
    EnsembleLayerNorm,
    EnsembleLinear,
    all_shifts,
    conv_forward,
    conv_stack,
    elu,
    mlp,
    mlp_forward,
    orthogonal_init,
    shift_all,
    truncated_noise_action,
)

# Seeds per ensemble layer (see WorldModel.__init__): more members than any ensemble has.
_MAX_MEMBERS = 1 << 16
# Rows per head up to which `q_terminal` evaluates all heads in one batched pass.
_SMALL_Q_ROWS = 256


class Encoder(nn.Module):
    """h(o, s): per-camera conv stacks over frame-stacked RGB(-D) + proprioception, fused by sum
    (state mode: no camera, the state MLP and the fusion MLP alone)."""

    def __init__(self, cfg: ModemV2Config) -> None:
        super().__init__()
        self.cameras = cfg.camera_names
        self.convs = nn.ModuleDict()
        self.heads = nn.ModuleDict()
        for cam in self.cameras:
            height, _ = cfg.image_size
            channels = sum(cfg.input_features[k].shape[0] for k in cfg.camera_keys(cam)) * cfg.frame_stack
            net, flat = conv_stack(channels, cfg.num_channels, height, cfg.max_conv_layers)
            self.convs[cam] = net
            self.heads[cam] = nn.Linear(flat, cfg.latent_dim)
        state_dim = sum(cfg.input_features[k].shape[0] for k in cfg.state_keys)
        self.state = nn.Sequential(
            nn.Linear(state_dim, cfg.encoder_dim), nn.ELU(), nn.Linear(cfg.encoder_dim, cfg.latent_dim)
        )
        self.fuse = nn.Sequential(
            nn.Linear(cfg.latent_dim, cfg.encoder_dim), nn.ELU(), nn.Linear(cfg.encoder_dim, cfg.latent_dim)
        )
        self.apply(orthogonal_init)

    def forward(self, images: dict[str, Tensor], state: Tensor) -> Tensor:
        """images[cam]: (N, F*C, H, W) in [0, 1]; state: (N, D) normalised -> z: (N, latent)."""
        x = self.state_feature(state)
        for cam in self.cameras:
            x = x + self.camera_feature(cam, images[cam])
        return self.fuse_features(x)

    # The fusion is a sum, so z = fuse(state part + sum of the cameras' parts): a frozen
    # encoder's camera parts can be computed once per stored frame (see WorldModel.bc_camera_features).
    def camera_feature(self, cam: str, images: Tensor) -> Tensor:
        return self.heads[cam](conv_forward(self.convs[cam], images))

    def state_feature(self, state: Tensor) -> Tensor:
        return mlp_forward(self.state, state)

    def fuse_features(self, x: Tensor) -> Tensor:
        return mlp_forward(self.fuse, x)


class WorldModel(nn.Module):
    def __init__(self, cfg: ModemV2Config) -> None:
        super().__init__()
        self.cfg = cfg
        latent, hidden = cfg.latent_dim, cfg.mlp_dim
        self.action_dim = cfg.output_features["action"].shape[0]
        k, a = cfg.ensemble_size, self.action_dim
        self.encoder_bc = Encoder(cfg)
        self.encoder = copy.deepcopy(self.encoder_bc)
        self.dynamics = mlp(latent + a, hidden, latent)
        self.reward = mlp(latent + a, hidden, 1, zero_last=True)
        # The ensembles draw their initialisation from per-member generators under one seed taken
        # from the global RNG: member i's weights, and everything drawn after (BC batches,
        # augmentation), are then the same whatever K is, so methods with different ensemble
        # sizes start from the same BC policy under one seed.
        base = int(torch.randint(0, 2**40, ()))
        members = 2 * k  # critic heads, two per critic
        # K actors (member 0 = BC actor).
        self.pi1 = EnsembleLinear(k, latent, hidden, seed=base)
        self.pi2 = EnsembleLinear(k, hidden, hidden, seed=base + 1 * _MAX_MEMBERS)
        self.pi3 = EnsembleLinear(k, hidden, a, seed=base + 2 * _MAX_MEMBERS)
        # 2K critic heads: Linear, LayerNorm, Tanh, Linear, ELU, Linear (zero-initialised output).
        self.q1 = EnsembleLinear(members, latent + a, hidden, seed=base + 3 * _MAX_MEMBERS)
        self.q1_norm = EnsembleLayerNorm(members, hidden)
        self.q2 = EnsembleLinear(members, hidden, hidden, seed=base + 4 * _MAX_MEMBERS)
        self.q3 = EnsembleLinear(members, hidden, 1, zero=True)

    # --- h -------------------------------------------------------------------------------------
    def encode(
        self, images: dict[str, Tensor], state: Tensor, which: str, dtype: torch.dtype | None = None
    ) -> Tensor:
        """z in `dtype`, by default that of the latent networks (a planning copy keeps its
        encoders float32)."""
        encoder = self.encoder_bc if which == "bc" else self.encoder
        return encoder(images, state).to(self.dtype if dtype is None else dtype)

    @torch.no_grad()
    def bc_camera_features(self, images: dict[str, Tensor], pad: int) -> Tensor:
        """The frozen BC encoder's camera parts of un-augmented frame stacks under every shift
        the random-shift augmentation can draw: images[cam] (N, F*C, H, W) -> (N, cams, S, latent),
        S = (2 pad + 1)^2 in `layers.shift_index` order. With the state part, one `fuse_features`
        gives exactly the latent `encode(random_shift(images), state, "bc")` computes."""
        dy, dx = all_shifts(max(pad, 0))
        per_cam = []
        for cam in self.encoder_bc.cameras:
            x = images[cam]
            shifted = (
                [x] if pad <= 0 else [shift_all(x, pad, int(a), int(b)) for a, b in zip(dy, dx, strict=True)]
            )
            per_cam.append(torch.stack([self.encoder_bc.camera_feature(cam, v) for v in shifted], 1))
        return torch.stack(per_cam, 1)

    @torch.no_grad()
    def bc_latents_from_features(self, features: Tensor, shifts: Tensor, state: Tensor) -> Tensor:
        """z_bc from cached camera parts: features (N, cams, S, latent), shifts (cams, N) shift
        indices, state (N, D) -> (N, latent)."""
        x = self.encoder_bc.state_feature(state)
        rows = torch.arange(len(x), device=x.device)
        for c in range(features.shape[1]):
            x = x + features[rows, c, shifts[c]]
        return self.encoder_bc.fuse_features(x)

    # --- d, R ----------------------------------------------------------------------------------
    def next(self, z: Tensor, a: Tensor) -> tuple[Tensor, Tensor]:
        x = torch.cat([z, a], dim=-1)
        return mlp_forward(self.dynamics, x), mlp_forward(self.reward, x).squeeze(-1)

    # --- pi ------------------------------------------------------------------------------------
    def pi(
        self,
        z: Tensor,
        members: slice = slice(None),
        std: float = 0.0,
        generator: torch.Generator | None = None,
        noise: Tensor | None = None,
    ) -> Tensor:
        """Actors `members` on z: (E, N, latent) -> (E, N, A) in [-1, 1] (truncated noise if std>0,
        drawn from `generator` or given as `noise` (E, N, A))."""
        x = self.pi2.forward_elu(self.pi1.forward_elu(z, members), members)
        mu = torch.tanh(self.pi3(x, members))
        return truncated_noise_action(mu, std, self.cfg.noise_clip, generator, noise)

    # --- Q -------------------------------------------------------------------------------------
    def q_heads(self, critics: slice) -> slice:
        """Head members of critics `critics` (a slice over critic indices, step 1)."""
        start = 0 if critics.start is None else critics.start
        stop = self.cfg.ensemble_size if critics.stop is None else critics.stop
        return slice(2 * start, 2 * stop)

    def q(self, z: Tensor, a: Tensor, heads: slice = slice(None), detach_params: bool = False) -> Tensor:
        """Critic heads on (z, a): (E, N, latent), (E, N, A) -> (E, N).

        With `detach_params` the critic weights are used as constants, so a loss through Q
        reaches only the inputs (the actor losses)."""
        return self._q_from_hidden(self._q1_input(z, a, heads, detach_params), heads, detach_params)

    @torch.no_grad()
    def q_terminal(self, z: Tensor, a: Tensor, heads: slice, chunk_rows: int = 1024) -> Tensor:
        """Planner form: every head scores several actions at the same latent.

        z: (N, latent); a: (E, J, N, A) -> (E, J, N). This is the planner's largest cost
        (2(K-1) heads x (K-2) actions x N samples through a 512-512 MLP), so it runs head by head
        in row blocks whose activations stay in the CPU cache, with in-place activations, and
        the first layer's latent part z @ W_z is computed once per head, not once per action."""
        latent = z.shape[-1]
        e_count, j_count, n, _ = a.shape
        if j_count * n <= _SMALL_Q_ROWS:
            return self._q_terminal_batched(z, a, heads)
        out = torch.empty(e_count, j_count, n, dtype=self.q3.weight.dtype, device=z.device)
        block = max(1, chunk_rows // max(n, 1))  # actions per block
        # Each layer runs in its weights' dtype: a bf16 planning copy keeps the first layer,
        # its LayerNorm and tanh in float32 (small matmuls; float32 tanh is ~4x faster than
        # bf16's on CPU and keeps the values more exact) and only the 512x512 layer in bf16.
        w_dtype = self.q1.weight.dtype
        z = z.to(w_dtype)
        if self._fused_q_terminal(z):
            return self._q_terminal_fused(z, a, heads, block)
        for e, m in enumerate(range(heads.start, heads.stop)):
            w1 = self.q1.weight[m]
            zw = torch.addmm(self.q1.bias[m, 0], z, w1[:latent])  # (N, H)
            for j0 in range(0, j_count, block):
                aj = a[e, j0 : j0 + block].to(w_dtype)  # (jb, N, A)
                h = torch.matmul(aj, w1[latent:]).add_(zw)  # (jb, N, H)
                h = F.layer_norm(
                    h, (h.shape[-1],), self.q1_norm.weight[m, 0], self.q1_norm.bias[m, 0]
                ).tanh_()
                h = h.reshape(-1, h.shape[-1]).to(self.q2.weight.dtype)
                h = torch.addmm(self.q2.bias[m, 0], h, self.q2.weight[m])
                # ELU after the cast: the float32 ELU is faster than bf16's and exact
                h = elu(h.to(self.q3.weight.dtype))
                q = torch.addmm(self.q3.bias[m, 0], h, self.q3.weight[m])
                out[e, j0 : j0 + block] = q.reshape(aj.shape[0], n)
        return out

    def _fused_q_terminal(self, z: Tensor) -> bool:
        """The fused CPU kernels apply: float32 first layer, LayerNorm and output layer (always
        so in float32 and in a bf16 planning copy, see planner.float32_parts)."""
        f32 = torch.float32
        return (
            self.q1.weight.dtype == f32
            and self.q1_norm.weight.dtype == f32
            and self.q3.weight.dtype == f32
            and self.q2.weight.dtype in (f32, torch.bfloat16)  # (the kernels' storage types)
            and kernels.usable(z)
        )

    def _q_terminal_fused(self, z: Tensor, a: Tensor, heads: slice, block: int) -> Tensor:
        """`q_terminal` with the fused kernels: per block, one pass for a @ W_a + zw, LayerNorm,
        tanh and the cast to the 512x512 layer's dtype, that layer's matmul, and one pass for
        its bias, ELU and the scalar output layer (float32 arithmetic in both passes)."""
        latent = z.shape[-1]
        e_count, j_count, n, a_dim = a.shape
        out = torch.empty(e_count, j_count, n, dtype=torch.float32, device=z.device)
        hidden = self.q1.weight.shape[-1]
        buf = torch.empty(min(block, j_count) * n, hidden, dtype=self.q2.weight.dtype, device=z.device)
        eps = 1e-5  # F.layer_norm's default, as EnsembleLayerNorm and _q_from_hidden use
        b3 = self.q3.bias[heads, 0, 0].tolist()
        # z @ W_z once per head (its bias is added in the kernel), all before the first head's
        # kernels (one (N, E*H) matmul was slower on CPU: MKL's small-K float32 path)
        zws = [torch.mm(z, self.q1.weight[m, :latent]) for m in range(heads.start, heads.stop)]
        for e, m in enumerate(range(heads.start, heads.stop)):
            zw = zws[e]
            w_a, b1 = self.q1.weight[m, latent:], self.q1.bias[m, 0]
            ln_w, ln_b = self.q1_norm.weight[m, 0], self.q1_norm.bias[m, 0]
            w3 = self.q3.weight[m, :, 0].contiguous()
            for j0 in range(0, j_count, block):
                aj = a[e, j0 : j0 + block].reshape(-1, a_dim).float().contiguous()  # (jb*N, A)
                h = kernels.critic_hidden(aj, zw, b1, w_a, ln_w, ln_b, eps, buf[: len(aj)])
                h = torch.mm(h, self.q2.weight[m])  # its bias is added in elu_dot
                out[e, j0 : j0 + block] = kernels.elu_dot(h, self.q2.bias[m, 0], w3, b3[e]).view(-1, n)
        return out

    def _q_terminal_batched(self, z: Tensor, a: Tensor, heads: slice) -> Tensor:
        """`q_terminal` for few rows per head (the float32 re-score): all heads in one batched
        pass, as op launches, not FLOPs, dominate there; same FLOPs (z @ W_z once per head)."""
        latent = z.shape[-1]
        e_count, j_count, n, a_dim = a.shape
        w1 = self.q1.weight[heads]
        zw = torch.baddbmm(self.q1.bias[heads], z.to(w1.dtype)[None].expand(e_count, -1, -1), w1[:, :latent])
        h = torch.bmm(a.reshape(e_count, j_count * n, a_dim).to(w1.dtype), w1[:, latent:])
        h = h.view(e_count, j_count, n, -1).add_(zw[:, None]).view(e_count, j_count * n, -1)
        return self._q_from_hidden(h, heads, detach=False).view(e_count, j_count, n)

    def _q1_input(self, z: Tensor, a: Tensor, heads: slice, detach: bool) -> Tensor:
        w, b = self.q1.weight[heads], self.q1.bias[heads]
        if detach:
            w, b = w.detach(), b.detach()
        return torch.baddbmm(b, torch.cat([z, a], dim=-1).to(w.dtype), w)

    def _q_from_hidden(self, x: Tensor, heads: slice, detach: bool) -> Tensor:
        def p(t: Tensor) -> Tensor:
            return t.detach() if detach else t

        x = F.layer_norm(x, (x.shape[-1],)) * p(self.q1_norm.weight[heads]) + p(self.q1_norm.bias[heads])
        # (.to: a planning copy runs these layers in different dtypes, the ELU after the float32
        # cast as in q_terminal; no-ops otherwise)
        x = torch.tanh(x).to(self.q2.weight.dtype)
        x = torch.baddbmm(p(self.q2.bias[heads]), x, p(self.q2.weight[heads])).to(self.q3.weight.dtype)
        x = elu(x)
        return torch.baddbmm(p(self.q3.bias[heads]), x, p(self.q3.weight[heads])).squeeze(-1)

    @property
    def dtype(self) -> torch.dtype:
        return self.dynamics[0].weight.dtype

    # --- parameter groups ---------------------------------------------------------------------
    def bc_parameters(self) -> list[nn.Parameter]:
        """Parameters trained by BC: the BC encoder and the BC actor (member 0 of pi)."""
        return list(self.encoder_bc.parameters()) + [
            p for p in (self.pi1, self.pi2, self.pi3) for p in p.parameters()
        ]

    @torch.no_grad()
    def copy_bc_to_learned(self) -> None:
        """After BC: the learned encoder and every learned actor start as copies of the BC ones.
        The critics are not copied (official): they keep their zero-output init."""
        self.encoder.load_state_dict(self.encoder_bc.state_dict())
        for layer in (self.pi1, self.pi2, self.pi3):
            layer.weight[1:] = layer.weight[:1]
            layer.bias[1:] = layer.bias[:1]
