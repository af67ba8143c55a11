"""The MoDem-V2 world model: every network of the agent in one module (paper eq. 1).

h   encoder: one conv stack per camera + an MLP over proprioception, fused additively (official)
d   latent dynamics d(z, a) -> z'
R   reward R(z, a) -> r, or R(d(z, a)) (cfg.reward_input)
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

from lerobot_modem.policy.configuration_modem_v2 import ModemV2Config
from lerobot_modem.policy.layers import (
    EnsembleLayerNorm,
    EnsembleLinear,
    conv_all_shifts,
    conv_forward,
    conv_stack,
    elu,
    mlp,
    mlp_forward,
    orthogonal_init,
    tanh,
    truncated_noise_action,
)

# Member roles in the actor and critic ensembles: member 0 is the BC pair (pi_bc on the BC latent,
# frozen after BC, and Q_bc, the value of the BC policy), members 1.. the learned ensemble.
BC = slice(0, 1)
LEARNED = slice(1, None)

# Seeds per ensemble layer (see WorldModel.__init__): more members than any ensemble has.
_MAX_MEMBERS = 1 << 16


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

    def camera_feature_all_shifts(self, cam: str, images: Tensor, pad: int) -> Tensor:
        """`camera_feature` of every random-shift crop of `images`: (N, F*C, H, W) -> (N, S, latent),
        the conv stack under all shifts in one pass that shares the crops' common work."""
        return self.heads[cam](conv_all_shifts(self.convs[cam], images, pad))

    def state_feature(self, state: Tensor) -> Tensor:
        return mlp_forward(self.state, state)

    def fuse_features(self, x: Tensor) -> Tensor:
        return mlp_forward(self.fuse, x)


def _members(param: Tensor, members: slice) -> Tensor:
    """An ensemble parameter's members `members`: the parameter itself when they are all of
    them, so its gradient is the backward's own tensor (the backward of a slice, even a full
    one, first zero-fills a parameter-sized buffer and copies the slice's gradient into it)."""
    if members.indices(len(param)) == (0, len(param), 1):
        return param
    return param[members]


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
        # R(z') on the predicted next latent (cfg.reward_input): the first layer keeps the latent
        # columns of the same draw, so the random stream -- and with it a seed's BC policy and
        # everything drawn after -- is the one of R(z, a)
        self.reward_reads_next = cfg.reward_input == "next_latent"
        if self.reward_reads_next:
            first = self.reward[0]
            first.weight = nn.Parameter(first.weight.detach()[:, :latent].clone())
            first.in_features = latent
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
        return torch.stack(
            [
                self.encoder_bc.camera_feature_all_shifts(cam, images[cam], pad)
                for cam in self.encoder_bc.cameras
            ],
            1,
        )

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
        """(d(z, a), R(z, a)), or (z', R(z')) with z' = d(z, a) when the reward reads the next latent."""
        x = torch.cat([z, a], dim=-1)
        z_next = mlp_forward(self.dynamics, x)
        return z_next, mlp_forward(self.reward, z_next if self.reward_reads_next else x).squeeze(-1)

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
        mu = tanh(self.pi3(x, members))
        return truncated_noise_action(mu, std, self.cfg.noise_clip, generator, noise)

    def pi_bc(self, z_bc: Tensor, std: float = 0.0, generator: torch.Generator | None = None) -> Tensor:
        """The BC actor pi_0 on BC latents: (N, latent) -> (N, A)."""
        return self.pi(z_bc[None], BC, std, generator)[0]

    def pi_learned(
        self,
        z: Tensor,
        std: float = 0.0,
        generator: torch.Generator | None = None,
        noise: Tensor | None = None,
    ) -> Tensor:
        """The learned actors, actor i on z[i]: (K-1, N, latent) -> (K-1, N, A)."""
        return self.pi(z, LEARNED, std, generator, noise)

    # --- Q -------------------------------------------------------------------------------------
    def q_bc(self, z_bc: Tensor, a: Tensor) -> Tensor:
        """The BC critic's two heads on (z_bc, a): (N, latent), (N, A) -> (2, N)."""
        return self.q(z_bc[None].expand(2, -1, -1), a[None].expand(2, -1, -1), self.q_heads(BC))

    def q_learned(self, z: Tensor, a: Tensor, detach_params: bool = False) -> Tensor:
        """The learned critics' heads, head m on (z[m], a[m]): (2(K-1), N, ...) -> (2(K-1), N)."""
        return self.q(z, a, self.learned_heads, detach_params)

    @property
    def learned_heads(self) -> slice:
        """Head members of the learned critics (heads 2i, 2i+1 belong to critic i)."""
        return self.q_heads(LEARNED)

    def q_heads(self, critics: slice) -> slice:
        """Head members of critics `critics` (a slice over critic indices, step 1)."""
        start = 0 if critics.start is None else critics.start
        stop = self.cfg.ensemble_size if critics.stop is None else critics.stop
        return slice(2 * start, 2 * stop)

    def q(self, z: Tensor, a: Tensor, heads: slice = slice(None), detach_params: bool = False) -> Tensor:
        """Critic heads on (z, a): (E, N, latent), (E, N, A) -> (E, N).

        With `detach_params` the critic weights are used as constants, so a loss through Q
        reaches only the inputs (the actor losses)."""
        return self.q_tail(self._q1_input(z, a, heads, detach_params), heads, detach_params)

    def _q1_input(self, z: Tensor, a: Tensor, heads: slice, detach: bool) -> Tensor:
        w, b = _members(self.q1.weight, heads), _members(self.q1.bias, heads)
        if detach:
            w, b = w.detach(), b.detach()
        return torch.baddbmm(b, torch.cat([z, a], dim=-1).to(w.dtype), w)

    def q_tail(self, x: Tensor, heads: slice, detach_params: bool = False) -> Tensor:
        """Critic heads after their first Linear: x (E, N, hidden), the first layer's output ->
        (E, N). (`q` is the first layer then this; the planner's terminal scoring computes the
        first layer its own way, see planning_model.terminal_q.)"""

        def p(t: Tensor) -> Tensor:
            t = _members(t, heads)
            return t.detach() if detach_params else t

        x = F.layer_norm(x, (x.shape[-1],)) * p(self.q1_norm.weight) + p(self.q1_norm.bias)
        # (.to: a planning copy runs these layers in different dtypes, the ELU after the float32
        # cast as in planning_model.terminal_q; no-ops otherwise)
        x = tanh(x).to(self.q2.weight.dtype)
        x = torch.baddbmm(p(self.q2.bias), x, p(self.q2.weight)).to(self.q3.weight.dtype)
        x = elu(x)
        return torch.baddbmm(p(self.q3.bias), x, p(self.q3.weight)).squeeze(-1)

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
