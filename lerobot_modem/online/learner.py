"""The learner: the optimisers and the training phase of a `ModemV2Policy`, one `update` per step.

The engine hands it preprocessed batches (and PER weights) and gets back the logged terms and
the batch's new priorities; it never touches the policy's parameters or its objective itself.

Optimisers, as the official code keeps them:
* BC (phase 1): Adam over the BC encoder and the BC actor.
* The world model (initial fit and online): one Adam over the encoder, dynamics, reward and all
  critics, created at the initial fit and kept across the edge to online interaction, so the
  moments of dynamics, reward and critics carry over when online data starts (parameters frozen
  during the initial fit have no gradient, so Adam leaves them and their moments alone until
  they unfreeze).
* The actors: their own Adam. The actor losses reach only the actors and the model losses never
  do (objectives.py), so one backward pass serves both; each group is clipped on its own, so an
  actor-gradient spike does not shrink the model's step, nor the other way round.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from lerobot_modem.policy import ModemV2Policy
from lerobot_modem.policy.modeling_modem_v2 import resolve_dtype

PHASES = ("bc", "initial_fit", "online")


@dataclass
class UpdateResult:
    info: dict[str, float]
    """Loss terms and gradient norms of the step (logged per episode)."""
    priorities: np.ndarray | None
    """(B,) new PER priorities of the batch's windows (None in the BC phase)."""


class Learner:
    def __init__(self, policy: ModemV2Policy, phase: str = "bc") -> None:
        self.policy = policy
        cfg = policy.config
        self.lr, self.grad_clip_norm = cfg.optimizer_lr, cfg.grad_clip_norm
        model = policy.model
        self.actor_params = [p for layer in (model.pi1, model.pi2, model.pi3) for p in layer.parameters()]
        actor_ids = {id(p) for p in self.actor_params}
        self.model_params = [
            p
            for name, p in model.named_parameters()
            if id(p) not in actor_ids and not name.startswith("encoder_bc.")
        ]
        self.bc_optimizer: torch.optim.Adam | None = None
        self.model_optimizer: torch.optim.Adam | None = None
        self.actor_optimizer: torch.optim.Adam | None = None
        self.phase = ""
        self.set_phase(phase)

    def set_phase(self, phase: str) -> None:
        """'bc' -> 'initial_fit' -> 'online'. The world-model optimisers are created on the first
        world-model phase and kept from then on."""
        if phase not in PHASES:
            raise ValueError(f"phase: expected one of {PHASES}, got {phase!r}")
        self.policy.set_phase(phase)
        self.phase = phase
        if phase == "bc" and self.bc_optimizer is None:
            self.bc_optimizer = _adam(self.policy.model.bc_parameters(), self.lr)
        if phase != "bc" and self.model_optimizer is None:
            self.model_optimizer = _adam(self.model_params, self.lr)
            self.actor_optimizer = _adam(self.actor_params, self.lr)

    def update(
        self,
        batch: dict[str, Tensor],
        per_weights: np.ndarray | None = None,
        bc_features: np.ndarray | None = None,
    ) -> UpdateResult:
        """One gradient step of the phase's objective, then the EMA targets (`policy.update`).
        `bc_features`: the replay's cached BC camera parts of the batch's windows (see
        `ModemV2Policy.losses`)."""
        policy = self.policy
        policy.train()
        weights = None if per_weights is None else torch.as_tensor(per_weights, dtype=torch.float32)
        features = None if bc_features is None else torch.from_numpy(np.asarray(bc_features))
        device = next(policy.parameters()).device
        bf16 = resolve_dtype("update_dtype", policy.config.update_dtype, device) == torch.bfloat16
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=bf16):
            out = policy.losses(batch, per_weights=weights, bc_features=features)
        groups = self._groups()
        for optimizer, _ in groups:
            optimizer.zero_grad(set_to_none=True)
        out.loss.backward()
        info = dict(out.info, loss=out.loss.item())
        for optimizer, name in groups:
            params = [p for group in optimizer.param_groups for p in group["params"]]
            norm = torch.nn.utils.clip_grad_norm_(params, self.grad_clip_norm)
            info[name] = float(norm)
            optimizer.step()
        policy.update()
        priorities = None if out.priorities is None else out.priorities.detach().cpu().numpy()
        return UpdateResult(info, priorities)

    def _groups(self) -> list[tuple[torch.optim.Adam, str]]:
        if self.phase == "bc":
            return [(self.bc_optimizer, "grad_norm")]
        groups = [(self.model_optimizer, "grad_norm")]
        if self.phase == "online":
            groups.append((self.actor_optimizer, "pi_grad_norm"))
        return groups

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict:
        """The world-model phases' optimisers (checkpoints are written after BC only)."""
        if self.model_optimizer is None:
            raise RuntimeError("learner: no checkpoint state during BC")
        return {
            "phase": self.phase,
            "model": self.model_optimizer.state_dict(),
            "actor": self.actor_optimizer.state_dict(),
        }

    def load_state_dict(self, state: dict) -> None:
        if not isinstance(state, dict) or not {"phase", "model", "actor"} <= set(state):
            raise ValueError(
                "learner state: training_state/optimizer.pt is not a MoDem-V2 learner checkpoint "
                "(written by another version?); continue in a new output_dir"
            )
        self.set_phase(state["phase"])
        self.model_optimizer.load_state_dict(state["model"])
        self.actor_optimizer.load_state_dict(state["actor"])


def _adam(params, lr: float) -> torch.optim.Adam:
    """Adam with the fused (one kernel over all parameters) step where the parameters' device
    has it (CPU and CUDA): the same update rule as the per-tensor loop, without a few hundred
    small kernel calls per step."""
    params = list(params)
    try:
        return torch.optim.Adam(params, lr=lr, fused=True)
    except (RuntimeError, ValueError):  # a device without the fused kernel
        return torch.optim.Adam(params, lr=lr)
