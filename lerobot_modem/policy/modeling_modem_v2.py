"""MoDem-V2 as a LeRobot policy (`ModemV2Policy`).

Entry points, as every LeRobot policy: `forward(batch)` (the training objective selected by
`config.training_objective`: BC by default, which is what `lerobot-train` optimises),
`update()` (EMA targets, called by `lerobot-train` after each optimiser step) and
`select_action(batch)` (Algorithm 1 through the pure `planner.plan`).

The env step that drives the schedules (alpha, planning horizon) lives in the buffer `env_step`,
saved with the weights, so a checkpoint acts exactly as the run did when it was saved.
"""

from __future__ import annotations

import copy
import logging
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import torch
from lerobot.configs.types import FeatureType
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_IMAGE, REWARD
from torch import Tensor

from lerobot_modem.policy import kernels
from lerobot_modem.policy.configuration_modem_v2 import ModemV2Config
from lerobot_modem.policy.layers import default_shift_pad, frames_as_float
from lerobot_modem.policy.objectives import (
    Sequence,
    augment,
    augment_window,
    bc_loss,
    world_model_loss,
)
from lerobot_modem.policy.planner import PlanInfo, PlannerState, PlanSettings, plan
from lerobot_modem.policy.planning_model import planning_copy, weights_version
from lerobot_modem.policy.schedules import (
    AgencyGate,
    actor_pull_weight,
    agency_alpha,
    bc_branch_ess_floor,
    branch_agency_cap,
    gate_tolerance,
    gated_agency_cap,
    planning_horizon,
)
from lerobot_modem.policy.world_model import WorldModel
from lerobot_modem.utils import cpu

logger = logging.getLogger(__name__)

_DTYPES = {"float32": torch.float32, "bfloat16": torch.bfloat16}
EPISODE_SUCCESS = "episode_success"
"""Batch key: (B,) bool, the window's episode succeeded (the online engine's replay sets it);
read by the actors' pull when `actor_pull_target='successes'`."""
RETURN_TO_GO = "return_to_go"
"""Batch key: (B, H), each window step's discounted return to its episode's end (the online
engine's replay sets it); read by the critics' `value_floor='return'`."""
_AUTO_LOGGED: set[str] = set()  # the "auto" choices already logged in this process


def resolve_dtype(field: str, value: str, device: torch.device | str) -> torch.dtype:
    """The dtype a dtype field (`planner_dtype`, `update_dtype`) gives on `device`: `value`
    itself, or for "auto" bfloat16 where the device computes it natively and float32 otherwise
    (logged once per process, field and choice, with the reason)."""
    if value != "auto":
        return _DTYPES[value]
    native, reason = cpu.bf16_support(device)
    dtype = torch.bfloat16 if native else torch.float32
    message = f"{field}=auto -> {str(dtype).removeprefix('torch.')}: {reason}"
    if message not in _AUTO_LOGGED:
        _AUTO_LOGGED.add(message)
        logger.info(message)
    return dtype


def _autocast_dtype(device: torch.device) -> torch.dtype | None:
    """The dtype autocast computes in on `device`'s type now, or None where it is off."""
    if not torch.is_autocast_enabled(device.type):
        return None
    return torch.get_autocast_dtype(device.type)


@dataclass
class LossOutput:
    """What one training objective evaluation gives (`ModemV2Policy.losses`)."""

    loss: Tensor
    """Scalar to backpropagate: the model loss (+ the actor losses when the actors train)."""
    info: dict[str, float]
    """Loss terms for logging."""
    priorities: Tensor | None = None
    """(B,) PER priorities of the batch's windows (world-model objective; None for BC)."""


class ModemV2Policy(PreTrainedPolicy):
    config_class = ModemV2Config
    name = "modem_v2"

    def __init__(self, config: ModemV2Config, dataset_stats=None, dataset_meta=None, **kwargs) -> None:
        if not isinstance(config, ModemV2Config):
            found = getattr(config, "type", type(config).__name__)
            raise TypeError(
                f"ModemV2Policy needs a 'modem_v2' config, got a {found!r} config: this checkpoint or "
                "config belongs to another policy type. Load it with that policy's class."
            )
        super().__init__(config)
        config.validate_features()
        self.config = config
        _check_dataset(config, dataset_stats, dataset_meta)
        self.model = WorldModel(config)
        self.model_target = copy.deepcopy(self.model)
        self.model_target.requires_grad_(False)
        self.register_buffer("env_step", torch.zeros((), dtype=torch.long))
        self.register_buffer("update_count", torch.zeros((), dtype=torch.long))
        self.register_buffer("nan_fallbacks", torch.zeros((), dtype=torch.long))
        # The success-gated alpha cap (`agency_gate_step`): (cap, best success, best alpha), kept
        # in the checkpoint so a resumed run continues with the agency it had earned.
        # float64: a success rate such as 24/30 must compare equal to itself after a round trip
        self.register_buffer("agency_gate", torch.zeros(3, dtype=torch.float64))
        self._store_gate(AgencyGate())
        # Acting at a fixed alpha instead of `alpha()` (None: `alpha()`): the gate evaluation
        # (`gate_evaluation()`) and the checkpoint scripts set it; training never does.
        self.acting_alpha: float | None = None
        # The objective forward() optimises: the config's, until the online engine changes phase.
        self.objective = config.training_objective
        self.train_encoder = True
        self.train_actors = True
        self.last_plan_info: PlanInfo | None = None
        self._generator: torch.Generator | None = None
        self._eval_episode = -1  # episodes begun (reset()) since the last eval(), from 0
        # (version, planner-dtype copy of self.model): a tuple, so nn.Module neither registers
        # the copy as a submodule nor writes it into checkpoints (see `_planning_model`).
        self._planning_cache: tuple[tuple, WorldModel] | None = None
        self._register_load_state_dict_pre_hook(_drop_planning_cache_keys, with_module=True)
        self.reset()
        if torch.device(config.device or "cpu").type == "cpu":
            # Build (~15 s, once per machine) or load the planner's fused CPU kernels now, while
            # no robot is connected: the first select_action must not wait on a compiler.
            kernels.available()

    # ------------------------------------------------------------------ LeRobot entry points
    def get_optim_params(self) -> list[torch.nn.Parameter]:
        return [p for p in self.model.parameters() if p.requires_grad]

    def reset(self) -> None:
        """Clear the frame stacks and the planner's warm start (call at every episode start)."""
        self._frames: dict[str, deque[Tensor]] = {}
        self._planner_state = PlannerState()
        self._generator = None  # re-seeded on the next deterministic call
        self._eval_episode += 1

    def train(self, mode: bool = True):
        """As nn.Module's; `eval()` also restarts the count of evaluation episodes that seeds an
        episode's agency draw in deterministic mode (see `_plan_generator`)."""
        if not mode:
            self._eval_episode = -1
        return super().train(mode)

    def set_env_step(self, step: int) -> None:
        """The online engine tells the policy the env step that drives alpha and the horizon."""
        self.env_step.fill_(int(step))

    @property
    def agency_gated(self) -> bool:
        """Whether alpha is success-gated (`ModemV2Config.agency_gated`)."""
        return self.config.agency_gated

    def _gate(self) -> AgencyGate:
        cap, best_success, best_alpha = self.agency_gate.tolist()
        return AgencyGate(cap, best_success, best_alpha)

    def _store_gate(self, gate: AgencyGate) -> None:
        self.agency_gate.copy_(
            torch.tensor([gate.cap, gate.best_success, gate.best_alpha], dtype=torch.float64)
        )

    def restart_agency_gate(self) -> None:
        """Forget the gate's evaluations (cap 0, no best yet): pi_0 changed (the online engine's
        BC draws), so the bar the next gate evaluation sets must be the new pi_0's."""
        self._store_gate(AgencyGate())

    def alpha(self) -> float:
        """Algorithm 1's alpha at the stored env step: the agency schedule, under the gate's cap."""
        cfg = self.config
        alpha = agency_alpha(int(self.env_step), cfg.seed_steps, cfg.agency_ramp_steps, cfg.agency_transfer)
        return min(alpha, self._gate().cap) if self.agency_gated else alpha

    def _probing(self) -> bool:
        cfg = self.config
        return cfg.agency_gate_probe and cfg.use_planner and int(self.env_step) >= cfg.seed_steps

    def gate_alpha(self) -> float:
        """The alpha the gate evaluation at the stored env step acts at: `alpha()`, or with
        `agency_gate_probe` (once the policy plans) the one the cap would move to."""
        alpha = self.alpha()
        return min(1.0, alpha + self.config.agency_gate_step) if self._probing() else alpha

    def gate_alphas(self) -> tuple[float, ...]:
        """The alphas the gate evaluation at the stored env step runs episodes at: `gate_alpha()`
        (agency_gate_rule 'best'), or the BC and the model branch, (0, 1), once the policy plans
        ('branches'; none while seeding, where there is no model branch to compare)."""
        if self.config.agency_gate_rule == "best":
            return (self.gate_alpha(),)
        planning = self.config.use_planner and int(self.env_step) >= self.config.seed_steps
        return (0.0, 1.0) if planning else ()

    @contextmanager
    def gate_evaluation(self, alpha: float | None = None) -> Iterator[float]:
        """Act at `alpha` (default `gate_alpha()`) inside (the engine's gate evaluation); yields
        that alpha."""
        self.acting_alpha = self.gate_alpha() if alpha is None else float(alpha)
        try:
            yield self.acting_alpha
        finally:
            self.acting_alpha = None

    def record_gate_evaluation(self, success: float, episodes: int) -> AgencyGate:
        """The online engine's gate evaluation (deterministic, at `gate_alpha()`, over `episodes`
        episodes) scored `success`: move the alpha cap (`schedules.gated_agency_cap`, within
        `agency_gate_tolerance` standard errors of the best; a probe's cap moves to the alpha it
        tried, not a step beyond). Returns the new gate state."""
        self._check_gate_rule("record_gate_evaluation", "best")
        cfg = self.config
        gate = self._gate()
        tolerance = gate_tolerance(gate.best_success, episodes, cfg.agency_gate_tolerance)
        # without the probe the cap moves one step beyond the evaluated alpha; with it the step
        # is already in the evaluated alpha (and while seeding it only sets the bar: cap 0)
        step = 0.0 if cfg.agency_gate_probe else cfg.agency_gate_step
        gate = gated_agency_cap(gate, float(success), self.gate_alpha(), step, tolerance)
        self._store_gate(gate)
        return gate

    def record_branch_evaluation(self, bc_success: float, model_success: float, episodes: int) -> AgencyGate:
        """agency_gate_rule 'branches': the gate's episodes scored `bc_success` with the BC branch
        and `model_success` with the model branch; move the cap (`schedules.branch_agency_cap`,
        within `agency_gate_tolerance` standard errors at the BC branch's rate). Returns the new
        gate state (its best_success: that BC branch's success)."""
        self._check_gate_rule("record_branch_evaluation", "branches")
        tolerance = gate_tolerance(float(bc_success), episodes, self.config.agency_gate_tolerance)
        cap = branch_agency_cap(
            self._gate().cap, float(bc_success), float(model_success), self.config.agency_gate_step, tolerance
        )
        gate = AgencyGate(cap, float(bc_success), 0.0)
        self._store_gate(gate)
        return gate

    def _check_gate_rule(self, caller: str, rule: str) -> None:
        if not self.agency_gated:
            raise RuntimeError(f"{caller}: the policy's alpha is not gated (agency_gate_step = 0)")
        if self.config.agency_gate_rule != rule:
            raise RuntimeError(
                f"{caller}: records a gate of agency_gate_rule={rule!r}; this policy's is "
                f"{self.config.agency_gate_rule!r}"
            )

    def plan_settings(self, explore: bool) -> PlanSettings:
        """Schedules at the stored env step -> the planner's settings."""
        cfg, step = self.config, int(self.env_step)
        alpha = self.alpha() if self.acting_alpha is None else self.acting_alpha
        mode = "actor" if (not cfg.use_planner or step < cfg.seed_steps) else "plan"
        if not explore and cfg.eval_agency_alpha is not None and cfg.use_planner:
            alpha, mode = cfg.eval_agency_alpha, "plan"
        scheduled = agency_alpha(step, cfg.seed_steps, cfg.agency_ramp_steps, cfg.agency_transfer)
        return PlanSettings(
            mode=mode,
            alpha=alpha,
            horizon=planning_horizon(step, cfg.horizon_start, cfg.horizon, cfg.horizon_ramp_steps),
            deterministic=not explore,
            bc_min_ess=bc_branch_ess_floor(scheduled, cfg.bc_branch_min_ess, cfg.bc_branch_trust_ramp),
        )

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], explore: bool | None = None, **kwargs) -> Tensor:
        """Observation batch (preprocessed: images (B, C, H, W) in [0, 1], normalised state) ->
        action (B, A) in the policy's normalised action space.

        `explore` defaults to `self.training`: training adds exploration noise and samples an
        elite; evaluation (`policy.eval()`, what lerobot-eval does) is the deterministic mode."""
        explore = self.training if explore is None else explore
        self._check_observation(batch, time_dim=False)
        images = self._stack_online(batch)
        state = self._state(batch, None)
        settings = self.plan_settings(explore)
        generator = self._plan_generator(state.device, deterministic=settings.deterministic)
        action, self._planner_state, info = plan(
            self._planning_model(),
            images,
            state,
            settings,
            self._planner_state,
            generator,
            reference=self.model,
        )
        self.last_plan_info = info
        if info.nan_fallbacks:
            self.nan_fallbacks += info.nan_fallbacks
            logging.warning(
                "MoDem-V2: %d non-finite planned action(s) replaced by the BC action", info.nan_fallbacks
            )
        return action

    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        return self.select_action(batch, **kwargs)[:, None]

    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        """LeRobot's training entry point: the objective's loss and its logged terms."""
        out = self.losses(batch)
        return out.loss, out.info

    def losses(
        self, batch: dict[str, Tensor], per_weights: Tensor | None = None, bc_features: Tensor | None = None
    ) -> LossOutput:
        """The current objective on a preprocessed batch. `per_weights` (B,): PER importance
        weights of the batch's windows (world-model objective; the online engine's replay).
        `bc_features` (B, H+1, cams, S, latent): the frozen BC encoder's camera parts of the
        window's observations under every shift (`bc_camera_features`, cached by the replay);
        the BC critic's latents are then read for the very crops this update draws instead of
        running the BC encoder on them (the same values, without its H+1 conv passes)."""
        cfg = self.config
        self._check_observation(batch, time_dim=True)
        action = batch[ACTION]
        if action.ndim != 3 or action.shape[-1] != self.model.action_dim:
            raise ValueError(
                f"batch['{ACTION}']: expected (B, T, {self.model.action_dim}) action windows, got {tuple(action.shape)}"
            )
        pad = self.shift_pad
        if self.objective == "bc":
            images = augment(self._stack_window(batch, 0), pad, self.training)
            valid = ~batch.get(f"{ACTION}_is_pad", torch.zeros_like(action[..., 0], dtype=torch.bool))[:, 0]
            loss = bc_loss(self.model, images, self._state(batch, 0), action[:, 0], valid.float())
            return LossOutput(loss, {"bc_loss": loss.item()})

        reward = batch.get(REWARD)
        if not isinstance(reward, Tensor) or reward.ndim != 2:
            raise ValueError(
                f"batch['{REWARD}']: the world-model objective needs reward windows (B, {cfg.horizon}); "
                f"got {type(reward).__name__}. Does the dataset have a '{REWARD}' feature?"
            )
        horizon = cfg.horizon
        # Under bf16 autocast the convolutions read bf16 frames: converting the window's frames
        # once, before the crops, gives them the very values autocast would cast each crop to
        # (frames in [0, 1] go straight into the first convolution), with half the crops' traffic.
        frames_dtype = torch.bfloat16 if _autocast_dtype(action.device) == torch.bfloat16 else None
        frames = {cam: self._camera_frames(batch, cam, keep_uint8=True) for cam in cfg.camera_names}
        images, shifts = augment_window(
            frames, horizon + 1, cfg.frame_stack, pad, self.training, frames_dtype
        )
        state = torch.stack([self._state(batch, t) for t in range(horizon + 1)], 0)
        bc_latents = None
        if bc_features is not None:
            cams = [shifts[cam] for cam in cfg.camera_names]  # each (T, B)
            bc_latents = torch.stack(
                [
                    self.model.bc_latents_from_features(
                        bc_features[:, t], torch.stack([c[t] for c in cams]), state[t]
                    )
                    for t in range(horizon + 1)
                ]
            )
        valid = ~batch.get(f"{ACTION}_is_pad", torch.zeros_like(action[..., 0], dtype=torch.bool))
        for key in self.config.used_image_keys + self.config.state_keys:
            obs_pad = batch.get(f"{key}_is_pad")
            if obs_pad is not None:
                # Window index cfg.frame_stack - 1 + t + 1 is the observation after action t.
                valid = valid & ~obs_pad[:, cfg.frame_stack : cfg.frame_stack + horizon]
        success = batch.get(EPISODE_SUCCESS)
        if cfg.actor_pull_target == "successes" and self.train_actors and not isinstance(success, Tensor):
            raise ValueError(
                f"batch['{EPISODE_SUCCESS}']: actor_pull_target='successes' needs each window's episode "
                "success (B,) bool, which the online engine's replay provides; a dataset batch has none "
                "(use actor_pull_target='bc_actor' or 'replay' there)"
            )
        returns = batch.get(RETURN_TO_GO)
        if cfg.value_floor == "return" and not (
            isinstance(returns, Tensor) and returns.shape == reward.shape
        ):
            raise ValueError(
                f"batch['{RETURN_TO_GO}']: value_floor='return' needs each window step's discounted return "
                f"(B, {horizon}), which the online engine's replay provides; got "
                f"{tuple(returns.shape) if isinstance(returns, Tensor) else type(returns).__name__} "
                "(use value_floor='none' on a dataset batch)"
            )
        seq = Sequence(
            images, state, action.transpose(0, 1), reward.transpose(0, 1), valid.transpose(0, 1),
            success=None if success is None else success.reshape(-1).bool(),
            returns=returns.transpose(0, 1).to(reward.dtype) if cfg.value_floor == "return" else None,
        )  # fmt: skip
        # The BC critic's latents come from the same random-shifted frames as the learned ones
        # (official): cached un-augmented latents would let Q_0 memorise a thousand fixed inputs.
        alpha = self.alpha()
        loss, info = world_model_loss(
            self.model,
            self.model_target,
            seq,
            per_weights,
            self.train_encoder,
            self.train_actors,
            bc_latents=bc_latents,
            actor_bc_weight=actor_pull_weight(
                cfg.actor_bc_weight, alpha, cfg.actor_bc_floor, cfg.agency_transfer
            ),
        )
        priorities = info.pop("priority")
        return LossOutput(loss, {k: v.item() for k, v in info.items()}, priorities)

    @property
    def shift_pad(self) -> int:
        """Random-shift pad of the augmentation (0 in state mode)."""
        cfg = self.config
        if cfg.random_shift_pad is not None:
            return cfg.random_shift_pad
        return default_shift_pad(cfg.image_size[0]) if cfg.uses_images else 0

    @torch.no_grad()
    def bc_camera_features(self, batch: dict[str, Tensor]) -> Tensor:
        """The frozen BC encoder's camera parts of the last frame stack of each preprocessed
        window (B, T >= frame_stack, ...) under every random shift: (B, cams, S, latent), what
        `losses(bc_features=...)` reads (the engine caches them per replay row)."""
        key = self.config.used_image_keys[0]
        t = batch[key].shape[1] - self.config.frame_stack
        return self.model.bc_camera_features(self._stack_window(batch, t), self.shift_pad)

    def bc_feature_shape(self) -> tuple[int, int, int]:
        """(cams, S, latent) of `bc_camera_features` per observation."""
        cfg = self.config
        return len(cfg.camera_names), (2 * self.shift_pad + 1) ** 2, cfg.latent_dim

    @torch.no_grad()
    def update(self) -> None:
        """EMA of the target networks every `target_update_every` optimiser steps (tau 0.01)."""
        self.update_count += 1
        if int(self.update_count) % self.config.target_update_every:
            return
        # One multi-tensor lerp over all parameters (the same values as a per-tensor loop).
        torch._foreach_lerp_(
            list(self.model_target.parameters()), list(self.model.parameters()), self.config.target_tau
        )

    # ------------------------------------------------------------------ phases
    @torch.no_grad()
    def initialize_learned_from_bc(self) -> None:
        """End of BC: the learned encoder and actors start as copies of the BC ones; the EMA
        targets start equal to the online networks."""
        self.model.copy_bc_to_learned()
        self.model_target.load_state_dict(self.model.state_dict())

    def set_phase(self, phase: str) -> None:
        """'bc' (phase 1), 'initial_fit' (model fit on frozen BC features) or 'online'."""
        if phase not in ("bc", "initial_fit", "online"):
            raise ValueError(f"phase: expected 'bc', 'initial_fit' or 'online', got {phase!r}")
        self.objective = "bc" if phase == "bc" else "world_model"
        self.train_encoder = self.train_actors = phase != "initial_fit"
        # The BC encoder stays frozen after BC; member 0 of the actor ensemble gets no gradient
        # from the world-model objective (see objectives.py), so it stays fixed too.
        self.model.encoder_bc.requires_grad_(phase == "bc")
        self.model.encoder.requires_grad_(phase != "initial_fit")

    # ------------------------------------------------------------------ observation handling
    def _check_observation(self, batch: dict[str, Tensor], time_dim: bool) -> None:
        cfg = self.config
        known = set(cfg.input_features)
        unknown = [
            k for k in batch if k.startswith(OBS_IMAGE) and not k.endswith("_is_pad") and k not in known
        ]
        if unknown:
            raise ValueError(
                f"observation: image key(s) {unknown} are not in the config's input_features "
                f"{sorted(k for k in known if k.startswith(OBS_IMAGE))}; rename them (rename_map) or retrain."
            )
        needed = cfg.used_image_keys + cfg.state_keys
        missing = [k for k in needed if k not in batch]
        if missing:
            raise ValueError(
                f"observation: missing {missing}; the policy needs {needed}, got {sorted(batch)}"
            )
        for key in cfg.used_image_keys:
            h, w = cfg.image_size
            x = batch[key]
            expected_ndim = 5 if time_dim else 4
            channels = cfg.input_features[key].shape[0]
            if x.ndim != expected_ndim or tuple(x.shape[-3:]) != (channels, h, w):
                raise ValueError(
                    f"observation['{key}']: expected shape {'(B, T, ' if time_dim else '(B, '}{channels}, {h}, {w}) "
                    f"(the config's image size), got {tuple(x.shape)}"
                )

    def _camera_frames(self, batch: dict[str, Tensor], cam: str, keep_uint8: bool = False) -> Tensor:
        """Channels of one camera (RGB then depth): (B, [T,] C, H, W), float in [0, 1]; uint8
        frames (the online replay's) are read as x / 255, or, with `keep_uint8`, handed on as
        they are to a caller that reads them so (the training crops)."""
        keys = self.config.camera_keys(cam)
        if len(keys) == 1:
            x = batch[keys[0]]  # no copy: a training window of frames is large
            return x if keep_uint8 else frames_as_float(x)
        rgb = frames_as_float(batch[keys[0]])
        return torch.cat([rgb, self._normalized_depth(keys[1], batch[keys[1]])], dim=-3)

    def _normalized_depth(self, key: str, depth: Tensor) -> Tensor:
        """Depth in the encoding the conv stacks see: depth / depth_range_m in [0, 1]."""
        cfg = self.config
        if cfg.depth_unit == "normalized":
            peak = float(depth.max()) if depth.numel() else 0.0
            if peak > 1.0 + 1e-3:
                raise ValueError(
                    f"observation['{key}']: depth values up to {peak:.4g} exceed the normalized [0, 1] "
                    "encoding: this is metric depth. Set --policy.depth_unit=mm (what lerobot-train "
                    "decodes LeRobot depth maps to by default) or --policy.depth_unit=m."
                )
            return depth
        scale = cfg.depth_range_m * (1000.0 if cfg.depth_unit == "mm" else 1.0)
        return (depth / scale).clamp_(0.0, 1.0)

    def _stack_window(self, batch: dict[str, Tensor], t: int) -> dict[str, Tensor]:
        """Frame stack at step t of a training window: frames t .. t+F-1 -> (B, F*C, H, W)."""
        f = self.config.frame_stack
        out = {}
        for cam in self.config.camera_names:
            x = self._camera_frames(batch, cam)[:, t : t + f]
            out[cam] = x.reshape(x.shape[0], -1, *x.shape[-2:])
        return out

    def _stack_online(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        """Frame stack from the per-camera queues (the first frame is repeated after reset)."""
        f = self.config.frame_stack
        out = {}
        for cam in self.config.camera_names:
            x = self._camera_frames(batch, cam)
            q = self._frames.get(cam)
            if q is None or q[0].shape != x.shape:
                q = self._frames[cam] = deque([x] * f, maxlen=f)
            else:
                q.append(x)
            out[cam] = torch.cat(list(q), dim=1)
        return out

    def _state(self, batch: dict[str, Tensor], t: int | None) -> Tensor:
        parts = []
        for key in self.config.state_keys:
            x = batch[key]
            parts.append(x if t is None else x[:, t + self.config.frame_stack - 1])
        return torch.cat(parts, dim=-1)

    def _planning_model(self) -> WorldModel:
        """self.model, or its cached copy in the planner dtype (re-cast after any weight change)."""
        dtype = resolve_dtype(
            "planner_dtype", self.config.planner_dtype, next(self.model.parameters()).device
        )
        if dtype == self.model.dtype:
            return self.model
        version = (dtype, self.model.dtype, weights_version(self.model), id(self.model))
        if self._planning_cache is None or self._planning_cache[0] != version:
            self._planning_cache = (version, planning_copy(self.model, dtype))
        return self._planning_cache[1]

    def _plan_generator(self, device: torch.device, deterministic: bool) -> torch.Generator | None:
        if not deterministic:
            return None  # the global RNG (seeded by the run) drives exploration
        if self._generator is None or self._generator.device != device:
            self._generator = torch.Generator(device=device)
            seed = self.config.eval_seed
            if self.config.agency_draw == "episode":
                # The episode's branch is the stream's first draw: re-seeded the same at every
                # reset, every evaluation episode would take the same branch. Each evaluation
                # (counted from eval()) still repeats itself episode by episode.
                seed += max(self._eval_episode, 0)
            self._generator.manual_seed(seed)
        return self._generator

    # ------------------------------------------------------------------ loading
    @classmethod
    def from_pretrained(cls, pretrained_name_or_path: str | Path, *, strict: bool = True, **kwargs):
        """As LeRobot's, but strict by default: a checkpoint whose weights do not fit this
        architecture is an error, not a silently half-loaded policy."""
        try:
            return super().from_pretrained(pretrained_name_or_path, strict=strict, **kwargs)
        except Exception as error:
            if type(error).__name__ != "SafetensorError":
                raise
            raise ValueError(
                f"policy.path: the weights in {pretrained_name_or_path} cannot be read ({error}): the "
                "checkpoint is truncated or corrupt (a run killed while saving?); load another one, "
                "e.g. checkpoints/<an earlier step>/pretrained_model"
            ) from error


def _check_dataset(config: ModemV2Config, dataset_stats, dataset_meta) -> None:
    """Errors a user must see before training starts, not as a shape error deep in a loss."""
    needs_reward = config.training_objective == "world_model"
    if dataset_meta is not None and needs_reward and REWARD not in dataset_meta.features:
        raise ValueError(
            f"dataset: training_objective='world_model' needs a '{REWARD}' feature; the dataset has "
            f"{sorted(dataset_meta.features)}. Record rewards or train with training_objective='bc'."
        )
    mode = config.normalization_mapping.get(FeatureType.ACTION.value)
    if dataset_stats and ACTION in dataset_stats and mode is not None and mode.value == "IDENTITY":
        lo, hi = dataset_stats[ACTION].get("min"), dataset_stats[ACTION].get("max")
        if lo is not None and hi is not None:
            lo, hi = torch.as_tensor(lo).min().item(), torch.as_tensor(hi).max().item()
            if lo < -1.0 - 1e-3 or hi > 1.0 + 1e-3:
                raise ValueError(
                    f"dataset: actions span [{lo:.3g}, {hi:.3g}] but normalization_mapping ACTION=IDENTITY "
                    "expects a normalised [-1, 1] action space; set --policy.normalization_mapping "
                    '\'{"ACTION": "MIN_MAX", ...}\' or record normalised actions.'
                )


def _drop_planning_cache_keys(module, state_dict, prefix, *args) -> None:
    """Checkpoints saved by versions that registered the bf16 planning copy as a submodule hold
    its weights under `_planning_cache.`; they are a derived cache, rebuilt on the first plan."""
    for key in [k for k in state_dict if k.startswith(prefix + "_planning_cache.")]:
        del state_dict[key]
