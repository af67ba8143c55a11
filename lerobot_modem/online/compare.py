"""`lerobot-modem-compare`: the paper's comparison (methods x seeds on one task), reproducibly.

    lerobot-modem-compare --scale cpu_pixels64 --methods modem_v2,modem_v1,bc --seeds 1,2,3 \
        --output-dir outputs/compare/cpu_pixels64

Every run is one call of the online engine (`lerobot_modem.online.engine.train`), so the numbers
come from exactly the loop `lerobot-modem-train` runs; this module only configures runs and reads
what they wrote (`eval_log.json`, `train_log.csv`), never the engine's return value or internals.
Runs execute one after another in this process and each one is resumable, so a comparison that
takes hours on a CPU box can be stopped and started again with the same command:

    <output_dir>/runs/<method>/seed<seed>/   one engine run (its output_dir) + done.json
    <output_dir>/results.csv                 one row per run: final success and violations
    <output_dir>/curves.csv                  every evaluation of every run
    <output_dir>/results.md                  mean and 95% CI per method, and the command
    <output_dir>/comparison.png              success and cumulative training violations vs env steps

A scale (`SCALES`) names every number of a comparison (task, observation, budget, evaluation,
network overrides), so a result table always says which scale produced it. A finished run is
reused only under the same numbers and the same simulated task models (done.json keeps a digest
of the MJCF files); otherwise the command asks for a new --output-dir.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import datetime as dt
import hashlib
import json
import logging
import math
import shlex
import shutil
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
from lerobot.envs.configs import EnvConfig

import lerobot_modem  # noqa: F401  (registers the modem_v2 policy and the modem_<task> env types)
from lerobot_modem.online import engine
from lerobot_modem.online.config import DemoConfig, EvalConfig, OnlineConfig, ReplayConfig
from lerobot_modem.policy import ModemV2Config
from lerobot_modem.policy.configuration_modem_v2 import METHOD_PRESETS, PRESET_FLAGS
from lerobot_modem.policy.presets import (
    CPU_REALTIME,
    SMALL_DATA,
    SMALL_DATA_BEFORE,
    SMALL_DATA_CONTACT,
    SMALL_DATA_RETURNS,
    SMALL_DATA_RETURNS_LCB,
)
from lerobot_modem.utils.console import quiet_library_noise

log = logging.getLogger(__name__)

PROGRAM = "lerobot-modem-compare"
OBS_TYPES = ("pixels", "state", "pixels_state")
DONE_FILE = "done.json"
ATTEMPTS_FILE = "compare_attempts.json"
# Keys under which an evaluation reports the official success criterion (solved for the last >= 5
# steps) next to ours (solved at the last step); the column stays empty for logs without one.
OFFICIAL_SUCCESS_KEYS = ("success_rate_official", "success_official")
# Fields of ModemV2Config a scale may not set: the method preset and the run's plumbing decide them.
_RESERVED_POLICY_FIELDS = frozenset(PRESET_FLAGS) | {"method", "device", "push_to_hub"}
# Scale fields that do not change a run (or, total_steps, only extend it).
_NOT_IN_FINGERPRINT = frozenset({"name", "description", "default_methods", "total_steps"})


def _fingerprint(scale_fields: dict) -> dict:
    """A scale's fields that change a run's result (less total_steps: a run may be extended).
    Fields at their default are left out: a field added later (method_overrides, utd_ratio,
    gate_episodes) defaults to what the runs before it had, so those runs, whose stored scale
    lacks it, match."""
    defaults = {
        f.name: f.default if f.default_factory is dataclasses.MISSING else f.default_factory()
        for f in dataclasses.fields(Scale)
        if f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
    }
    defaults = json.loads(json.dumps(defaults))  # compared as stored (tuples become lists)
    return {
        k: v
        for k, v in scale_fields.items()
        if k not in _NOT_IN_FINGERPRINT and not (k in defaults and v == defaults[k])
    }


RESULT_COLUMNS = (
    "scale", "task", "obs", "method", "seed", "env_steps", "success", "success_official", "success_after_bc",
    "violations_train", "violations_eval", "eval_episodes", "train_episodes", "minutes",
)  # fmt: skip
CURVE_COLUMNS = (
    "method", "seed", "env_step", "phase", "success", "violations_eval", "violations_train_cumulative",
    "alpha", "planner", "gate_alpha", "gate_success", "gate_success_bc", "gate_success_model", "agency_cap",
)  # fmt: skip

# The paper's names of the methods (the presets' keys stay in the CSVs).
METHOD_LABELS = {
    "modem_v2": "MoDem-V2",
    "modem_v1": "MoDem",
    "centering": "MoDem + policy centering",
    "schedule": "MoDem + centering + agency transfer",
    "ensemble": "MoDem + centering + ensemble",
    "bc": "BC",
    "modem_v1_torque_penalty": "MoDem + torque penalty",
}
# One colour per method in every figure, so figures of different scales read alike.
METHOD_COLOURS = {
    "modem_v2": "tab:blue",
    "modem_v1": "tab:orange",
    "centering": "tab:green",
    "schedule": "tab:purple",
    "ensemble": "tab:brown",
    "bc": "tab:gray",
    "modem_v1_torque_penalty": "tab:red",
}


class UsageError(Exception):
    """A bad flag value: reported as one line naming the flag and the valid values, exit code 2."""


class CompareError(Exception):
    """A state of the output folder that the comparison refuses to mix into its results (exit 1)."""


# ---------------------------------------------------------------------------------------------
# scales
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Scale:
    """Every number of one comparison: which task, what the agent sees, how long, how evaluated.

    The values of the named scales are starting points the team tunes; a results table names its
    scale, and a finished run refuses to be reported under a scale whose numbers changed (see
    `run_status`), so a table never mixes runs of two configurations.

    Attributes:
        name: key in `SCALES` and the `--scale` value.
        description: one line for `--list-scales`.
        task: env type of the simulated task, e.g. "modem_planar_push" (an `EnvConfig` choice).
        obs_type: "pixels" (the paper), "state" (proprioception + object state, no rendering) or
            "pixels_state"; passed to the env config.
        image_size: square camera image side in pixels (ignored by the env when obs_type="state").
        total_steps: env steps of each run, seeding included; its last evaluation is the result.
        bc_steps: BC gradient steps of phase 1.
        initial_fit_updates: model updates on frozen BC features after seeding (official: seed_steps).
        batch_size: batch of every gradient step (BC, initial fit, online).
        utd_ratio: online gradient updates per env step (official: 1); more re-uses the same data
            for the critics at the cost of update time.
        eval_freq: evaluate every this many env steps (the engine also evaluates at 0 and the end);
            checkpoints are written at the same steps, so a stopped run loses at most one interval.
        eval_episodes: deterministic evaluation episodes per evaluation (the same seeds every time).
        gate_episodes: episodes of the success gate's evaluation after each reported one, where
            the policy gates its alpha (None: eval_episodes). More episodes make the gate's
            success rates less noisy (standard error ~0.08 at 30 on a 0.7 task) at their cost.
        demo_fraction_steps: env steps over which the demo share of a batch goes 0.75 -> 0.25.
        num_demos: scripted-expert demonstrations recorded for (and used by) each run.
        policy_overrides: ModemV2Config fields set for every method, e.g. seed_steps,
            agency_ramp_steps, horizon_ramp_steps, the planner's population and the network widths.
            The method presets' flags (sampling, ensemble_size, value weights, use_planner, ...) are
            refused here: they are what the comparison compares.
        ensemble_size: actor-critic pairs K (BC pair included) of the methods whose preset uses an
            ensemble (modem_v2, ensemble), e.g. CPU_REALTIME's 4 instead of the paper's 6 to keep
            the 80 ms control period on 2 cores. Methods with one learned pair (modem_v1, bc, ...)
            keep K=2: an ensemble there would change the method, not its size. None = the presets'.
        method_overrides: ModemV2Config fields of one method, over `policy_overrides`, e.g. MoDem
            keeping its official exploration where MoDem-V2 explores with its BC policy's noise:
            the baseline of a safety comparison is the method as published, not softened by a
            setting tuned for the other one. The preset flags are refused here too.
        default_methods: methods run when --methods is not given.
        bc_draws: BC policies each run trains from its demos under other seeds, pi_0 chosen among
            them by the seeding episodes (`OnlineConfig.bc_draws`); every method of the scale gets
            them, so the methods differ in what they do online only. 1: the paper's one BC policy.
    """

    name: str
    description: str
    task: str
    obs_type: str
    image_size: int
    total_steps: int
    bc_steps: int
    initial_fit_updates: int
    batch_size: int
    eval_freq: int
    eval_episodes: int
    demo_fraction_steps: int
    num_demos: int
    policy_overrides: dict[str, object] = field(default_factory=dict)
    ensemble_size: int | None = None
    default_methods: tuple[str, ...] = ("modem_v2", "modem_v1", "bc")
    method_overrides: dict[str, dict[str, object]] = field(default_factory=dict)
    utd_ratio: int = 1
    gate_episodes: int | None = None
    bc_draws: int = 1

    def __post_init__(self) -> None:
        try:
            EnvConfig.get_choice_class(self.task)
        except KeyError:
            raise ValueError(
                f"scale {self.name}: task {self.task!r} is not an env type; known: {sorted(EnvConfig.get_known_choices())}"
            ) from None
        if self.obs_type not in OBS_TYPES:
            raise ValueError(f"scale {self.name}: obs_type must be one of {OBS_TYPES}, got {self.obs_type!r}")
        for name in (
            "image_size", "total_steps", "batch_size", "eval_freq", "eval_episodes", "demo_fraction_steps",
            "num_demos",
        ):  # fmt: skip
            if getattr(self, name) <= 0:
                raise ValueError(f"scale {self.name}: {name} must be > 0, got {getattr(self, name)}")
        if isinstance(self.utd_ratio, bool) or not isinstance(self.utd_ratio, int) or self.utd_ratio < 1:
            raise ValueError(f"scale {self.name}: utd_ratio must be an int >= 1, got {self.utd_ratio!r}")
        gate = self.gate_episodes
        if gate is not None and (isinstance(gate, bool) or not isinstance(gate, int) or gate < 1):
            raise ValueError(f"scale {self.name}: gate_episodes must be None or an int >= 1, got {gate!r}")
        draws = self.bc_draws
        if isinstance(draws, bool) or not isinstance(draws, int) or draws < 1:
            raise ValueError(f"scale {self.name}: bc_draws must be an int >= 1, got {draws!r}")
        for name in ("bc_steps", "initial_fit_updates"):
            if getattr(self, name) < 0:
                raise ValueError(f"scale {self.name}: {name} must be >= 0, got {getattr(self, name)}")
        self._check_overrides("policy_overrides", self.policy_overrides)
        for method, overrides in self.method_overrides.items():
            if method not in METHOD_PRESETS:
                raise ValueError(
                    f"scale {self.name}: method_overrides key {method!r} is not a method preset; "
                    f"valid: {', '.join(METHOD_PRESETS)}"
                )
            self._check_overrides(f"method_overrides[{method!r}]", overrides)
        if self.ensemble_size is not None and self.ensemble_size < 3:
            raise ValueError(
                f"scale {self.name}: ensemble_size is the size of the ensemble methods, expected >= 3, "
                f"got {self.ensemble_size}"
            )
        unknown_methods = sorted(set(self.default_methods) - set(METHOD_PRESETS))
        if unknown_methods:
            raise ValueError(f"scale {self.name}: default_methods {unknown_methods} are not method presets")

    def _check_overrides(self, name: str, overrides: dict[str, object]) -> None:
        policy_fields = {f.name for f in dataclasses.fields(ModemV2Config)}
        unknown = sorted(set(overrides) - policy_fields)
        reserved = sorted(set(overrides) & _RESERVED_POLICY_FIELDS)
        if unknown:
            raise ValueError(f"scale {self.name}: {name} {unknown} are not ModemV2Config fields")
        if reserved:
            raise ValueError(
                f"scale {self.name}: {name} may not set {reserved} (the method presets and the "
                "run decide them; use Scale.ensemble_size for the ensembles' size)"
            )

    def as_dict(self) -> dict:
        """JSON-ready fields (stored with every finished run)."""
        return json.loads(json.dumps(dataclasses.asdict(self)))

    def fingerprint(self) -> dict:
        """The fields that change a run's result, less total_steps (a run may be extended)."""
        return _fingerprint(self.as_dict())

    def policy_config(self, method: str) -> ModemV2Config:
        """The policy of one method at this scale: the preset, with the scale's shared overrides."""
        kwargs: dict[str, object] = dict(self.policy_overrides) | self.method_overrides.get(method, {})
        if self.ensemble_size is not None and int(METHOD_PRESETS[method]["ensemble_size"]) > 2:
            kwargs["ensemble_size"] = self.ensemble_size
        return ModemV2Config(device="cpu", push_to_hub=False, method=method, **kwargs)

    def env_config(self) -> EnvConfig:
        """The task's env config. Its reward stays the task's sparse one for every method: the
        modem_v1_torque_penalty preset's -c ||tau|| term is set on the policy config, and the
        engine subtracts it from the training rewards (setting it on the env too is refused)."""
        env_class = EnvConfig.get_choice_class(self.task)
        return env_class(obs_type=self.obs_type, image_size=self.image_size)


_CPU_PLANNER = {k: v for k, v in CPU_REALTIME.items() if k != "ensemble_size"}
_SAFETY_INCLINE_STATE = Scale(
    name="safety_incline_state",
    description="incline push from proprioception + object state: the safety comparison where the BC policy "
    "succeeds (at 64 px it did not at CPU scale, with the first, 6 cm bin walls), 3k steps",
    task="modem_incline_push", obs_type="state", image_size=64,
    total_steps=3000, bc_steps=4000, initial_fit_updates=250, batch_size=128,
    eval_freq=1000, eval_episodes=20, demo_fraction_steps=3000, num_demos=10,
    policy_overrides=dict(
        seed_steps=500, agency_ramp_steps=2500, horizon_ramp_steps=3000, mlp_dim=256,
        encoder_dim=128, **SMALL_DATA_CONTACT, **_CPU_PLANNER,
    ),
    ensemble_size=int(CPU_REALTIME["ensemble_size"]),
    default_methods=("modem_v2", "modem_v1", "modem_v1_torque_penalty"),
    # MoDem explores as published (a drawn elite plus the elites' std, >= 0.1) and seeds with
    # the BC noise its earlier runs had: the baseline is not softened by MoDem-V2's settings
    method_overrides={m: dict(SMALL_DATA_BEFORE) for m in ("modem_v1", "modem_v1_torque_penalty")},
)  # fmt: skip
_CPU_STATE = Scale(
    name="cpu_state",
    description="planar push from proprioception + object state, CPU_REALTIME planner, 4k steps",
    task="modem_planar_push", obs_type="state", image_size=64,
    total_steps=4000, bc_steps=4000, initial_fit_updates=250, batch_size=128,
    eval_freq=1000, eval_episodes=30, demo_fraction_steps=4000, num_demos=10,
    policy_overrides=dict(
        seed_steps=1000, agency_ramp_steps=3000, horizon_ramp_steps=4000, mlp_dim=256,
        encoder_dim=128, agency_gate_step=1000 / 3000, **SMALL_DATA, **_CPU_PLANNER,  # gate: one eval interval
    ),
    ensemble_size=int(CPU_REALTIME["ensemble_size"]),
)  # fmt: skip
_CPU_PIXELS64 = Scale(
    name="cpu_pixels64",
    description="planar push from one 64 px camera (the paper's input), CPU_REALTIME planner, 8k steps",
    task="modem_planar_push", obs_type="pixels", image_size=64,
    total_steps=8000, bc_steps=4000, initial_fit_updates=250, batch_size=64,
    eval_freq=2000, eval_episodes=30, demo_fraction_steps=8000, num_demos=10,
    policy_overrides=dict(
        seed_steps=1000, agency_ramp_steps=7000, horizon_ramp_steps=8000, agency_gate_step=2000 / 7000,
        # the current SMALL_DATA (first action around pi_0) was no better here: seeds 2 / 3
        # ended at 0.13 / 0.17 against BC's 0.07 / 0.30 (docs/results/cpu_pixels64_bc_first_action.*)
        **SMALL_DATA_BEFORE, **_CPU_PLANNER,
    ),
    ensemble_size=int(CPU_REALTIME["ensemble_size"]),
)  # fmt: skip
_CPU_STATE_BRANCH_GATE = dataclasses.replace(
    _CPU_STATE,
    name="cpu_state_bf16_returns_branch_gate",
    description="cpu_state_bf16_value_floor_ramp with a gate that compares the BC and the model branch on "
    "the same episodes and hands alpha over only while the model branch does no worse (every method)",
    policy_overrides={
        **_CPU_STATE.policy_overrides,
        **SMALL_DATA_RETURNS,
        "update_dtype": "bfloat16",
        "agency_gate_rule": "branches",
    },
)
SCALES: dict[str, Scale] = {
    s.name: s
    for s in (
        Scale(
            name="tiny",
            description="tests and smoke checks: planar push at 32 px, toy widths, 150 env steps (seconds per run)",
            task="modem_planar_push", obs_type="pixels", image_size=32,
            total_steps=150, bc_steps=5, initial_fit_updates=4, batch_size=8,
            eval_freq=150, eval_episodes=2, demo_fraction_steps=150, num_demos=2,
            policy_overrides=dict(
                latent_dim=16, mlp_dim=32, encoder_dim=32, num_channels=8, num_samples=30, num_elites=6,
                horizon=3, seed_steps=100, agency_ramp_steps=50, horizon_ramp_steps=150,
            ),
            ensemble_size=3,
            default_methods=("modem_v2", "bc"),
        ),
        _CPU_STATE,
        dataclasses.replace(
            _CPU_STATE,
            name="cpu_state_bc_draws",
            description="cpu_state with four BC draws per run, pi_0 chosen by the seeding episodes (every method)",
            bc_draws=4,
        ),
        dataclasses.replace(
            _CPU_STATE,
            name="cpu_state_bf16",
            description="cpu_state with the updates in bfloat16 (autocast; native-bf16 CPUs and GPUs only)",
            policy_overrides={**_CPU_STATE.policy_overrides, "update_dtype": "bfloat16"},
        ),
        dataclasses.replace(
            _CPU_STATE,
            name="cpu_state_bf16_value_floor",
            description="cpu_state_bf16 with every critic's TD target floored by the episode's discounted "
            "return from that step (value_floor='return', every method)",
            policy_overrides={**_CPU_STATE.policy_overrides, "update_dtype": "bfloat16", "value_floor": "return"},
        ),
        dataclasses.replace(
            _CPU_STATE,
            name="cpu_state_bf16_value_floor_ramp",
            description="cpu_state_bf16_value_floor with a BC branch that sharpens as alpha ramps: Q_0's softmax "
            "at inverse temperature 1e4 under a trust region whose effective sample size falls 1 -> 0.5 with the "
            "agency schedule (every method)",
            policy_overrides={**_CPU_STATE.policy_overrides, **SMALL_DATA_RETURNS, "update_dtype": "bfloat16"},
        ),
        _CPU_STATE_BRANCH_GATE,
        dataclasses.replace(
            _CPU_STATE_BRANCH_GATE,
            name="cpu_state_bf16_returns_branch_gate_8k",
            description="cpu_state_bf16_returns_branch_gate run on to 8k steps (extends its runs in the same "
            "--output-dir: the schedules end at 4k)",
            total_steps=8000,
        ),
        dataclasses.replace(
            _CPU_STATE_BRANCH_GATE,
            name="cpu_state_bf16_returns_branch_gate_lcb",
            description="cpu_state_bf16_returns_branch_gate with the BC branch ranking pi_0's samples by mean - 3 std "
            "of Q_0's two heads (presets.SMALL_DATA_RETURNS_LCB), 8k steps (every method)",
            total_steps=8000,
            policy_overrides={**_CPU_STATE_BRANCH_GATE.policy_overrides, **SMALL_DATA_RETURNS_LCB},
        ),
        _CPU_PIXELS64,
        dataclasses.replace(
            _CPU_PIXELS64,
            name="cpu_pixels64_next_reward",
            description="cpu_pixels64 with the learned reward on the predicted next latent, R(d(z, a)) (every method)",
            policy_overrides={**_CPU_PIXELS64.policy_overrides, "reward_input": "next_latent"},
        ),
        dataclasses.replace(
            _CPU_PIXELS64,
            name="cpu_pixels64_bf16",
            description="cpu_pixels64 with the updates in bfloat16 (autocast; native-bf16 CPUs and GPUs only)",
            policy_overrides={**_CPU_PIXELS64.policy_overrides, "update_dtype": "bfloat16"},
        ),
        dataclasses.replace(
            _CPU_PIXELS64,
            name="cpu_pixels64_bf16_returns",
            description="cpu_pixels64 with presets.SMALL_DATA_RETURNS (TD targets floored by the episode's return, "
            "a BC branch that sharpens as alpha ramps) and bf16 updates (every method)",
            policy_overrides={
                **_CPU_PIXELS64.policy_overrides, **SMALL_DATA_RETURNS, "update_dtype": "bfloat16",
            },
        ),
        dataclasses.replace(
            _CPU_PIXELS64,
            name="cpu_pixels64_bf16_returns_branch_gate",
            description="cpu_pixels64_bf16_returns with the gate that compares the BC and the model branch on the "
            "same episodes (agency_gate_rule='branches', every method)",
            policy_overrides={
                **_CPU_PIXELS64.policy_overrides, **SMALL_DATA_RETURNS, "update_dtype": "bfloat16",
                "agency_gate_rule": "branches",
            },
        ),
        dataclasses.replace(
            _CPU_PIXELS64,
            name="cpu_pixels64_bc_draws",
            description="cpu_pixels64 with four BC draws per run, pi_0 chosen by the seeding episodes (every method)",
            bc_draws=4,
        ),
        Scale(
            name="safety_incline",
            description="incline push at 64 px, the paper's safety figure: MoDem vs MoDem-V2, 3k steps",
            task="modem_incline_push", obs_type="pixels", image_size=64,
            total_steps=3000, bc_steps=4000, initial_fit_updates=125, batch_size=64,
            eval_freq=1000, eval_episodes=10, demo_fraction_steps=3000, num_demos=10,
            policy_overrides=dict(
                seed_steps=500, agency_ramp_steps=2500, horizon_ramp_steps=3000,
                **SMALL_DATA_BEFORE, **_CPU_PLANNER,
            ),
            ensemble_size=int(CPU_REALTIME["ensemble_size"]),
            default_methods=("modem_v2", "modem_v1", "modem_v1_torque_penalty"),
        ),
        _SAFETY_INCLINE_STATE,
        dataclasses.replace(
            _SAFETY_INCLINE_STATE,
            name="safety_incline_state_cost",
            description="safety_incline_state with a reward cost of 1 per violating step for every method (what a "
            "solved step earns): the task reward alone is indifferent to pressing the fingers into the bin",
            # measured with the incline scale of before SMALL_DATA_CONTACT, which it keeps
            policy_overrides={
                **_SAFETY_INCLINE_STATE.policy_overrides, **SMALL_DATA_BEFORE, "violation_penalty": 1.0,
            },
            method_overrides={},
            default_methods=("modem_v2", "modem_v1"),
        ),
        Scale(
            name="cpu_state_bin_pick",
            description="bin pick from proprioception + object state, CPU_REALTIME planner, 6k steps: "
            "a grasp task where the BC policy of ten demos fails more often than on the planar push",
            task="modem_bin_pick", obs_type="state", image_size=64,
            total_steps=6000, bc_steps=4000, initial_fit_updates=250, batch_size=128,
            eval_freq=1500, eval_episodes=30, demo_fraction_steps=6000, num_demos=10,
            policy_overrides=dict(
                seed_steps=1000, agency_ramp_steps=4500, horizon_ramp_steps=6000, mlp_dim=256,
                encoder_dim=128, agency_gate_step=1500 / 4500, **SMALL_DATA, **_CPU_PLANNER,
            ),
            ensemble_size=int(CPU_REALTIME["ensemble_size"]),
        ),
    )
}  # fmt: skip


def online_config(scale: Scale, method: str, seed: int, run_dir: Path, resume: bool) -> OnlineConfig:
    """The engine's config of one run. Demos are recorded per run (seed-dependent, identical for
    every method of a seed) and evaluation seeds are the engine's default, the same for every run,
    so methods are compared on the same evaluation episodes."""
    policy = scale.policy_config(method)
    return OnlineConfig(
        env=scale.env_config(),
        policy=policy,
        demos=DemoConfig(num_episodes=scale.num_demos, fraction_steps=scale.demo_fraction_steps),
        eval=EvalConfig(
            freq=scale.eval_freq, episodes=scale.eval_episodes, gate_episodes=scale.gate_episodes
        ),
        replay=ReplayConfig(on_disk=True),  # resume needs the on-disk replay
        output_dir=run_dir,
        seed=seed,
        total_steps=scale.total_steps,
        bc_steps=scale.bc_steps,
        bc_draws=scale.bc_draws,
        initial_fit_updates=scale.initial_fit_updates,
        batch_size=scale.batch_size,
        utd_ratio=scale.utd_ratio,
        save_freq=scale.eval_freq,
        resume=resume,
    )


# ---------------------------------------------------------------------------------------------
# statistics (pure)
# ---------------------------------------------------------------------------------------------


def _continued_fraction_beta(a: float, b: float, x: float) -> float:
    """Lentz's continued fraction of the incomplete beta function (Numerical Recipes' betacf)."""
    tiny, eps = 1e-300, 1e-15
    c, d = 1.0, 1.0 - (a + b) * x / (a + 1.0)
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 500):
        for numerator in (
            m * (b - m) * x / ((a + 2 * m - 1) * (a + 2 * m)),
            -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1)),
        ):
            d = 1.0 + numerator * d
            d = 1.0 / (d if abs(d) > tiny else tiny)
            c = 1.0 + numerator / c
            c = c if abs(c) > tiny else tiny
            h *= c * d
        if abs(c * d - 1.0) < eps:
            break
    return h


def regularized_beta(a: float, b: float, x: float) -> float:
    """I_x(a, b). (scipy is not a dependency; the t quantile below needs only this.)"""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    log_front = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(log_front) * _continued_fraction_beta(a, b, x) / a
    return 1.0 - math.exp(log_front) * _continued_fraction_beta(b, a, 1.0 - x) / b


def student_t_cdf(t: float, df: int) -> float:
    tail = 0.5 * regularized_beta(df / 2.0, 0.5, df / (df + t * t))
    return 1.0 - tail if t >= 0 else tail


def student_t_quantile(p: float, df: int) -> float:
    """Inverse of `student_t_cdf` by bisection (60 halvings: exact to double precision)."""
    if not 0.0 < p < 1.0 or df < 1:
        raise ValueError(f"student_t_quantile: expected 0 < p < 1 and df >= 1, got p={p}, df={df}")
    if p < 0.5:
        return -student_t_quantile(1.0 - p, df)
    low, high = 0.0, 1.0
    while student_t_cdf(high, df) < p:
        low, high = high, 2.0 * high
    for _ in range(60):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if student_t_cdf(mid, df) < p else (low, mid)
    return 0.5 * (low + high)


@dataclass(frozen=True)
class MeanCI:
    """Mean over seeds and the half-width of its t-distribution confidence interval (NaN for n=1:
    one seed says nothing about the spread)."""

    mean: float
    half_width: float
    n: int

    @property
    def low(self) -> float:
        return self.mean - self.half_width

    @property
    def high(self) -> float:
        return self.mean + self.half_width


def mean_ci_over_seeds(values: np.ndarray, confidence: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """Mean and t-interval half-width along axis 0 (seeds) of a (seeds, ...) array."""
    values = np.asarray(values, dtype=np.float64)
    n = values.shape[0]
    if n == 0:
        raise ValueError("mean_ci_over_seeds: no values")
    mean = values.mean(axis=0)
    if n == 1:
        return mean, np.full_like(mean, np.nan)
    t = student_t_quantile(0.5 + confidence / 2.0, n - 1)
    return mean, t * values.std(axis=0, ddof=1) / math.sqrt(n)


def mean_ci(values: Sequence[float], confidence: float = 0.95) -> MeanCI:
    mean, half = mean_ci_over_seeds(np.asarray(values, dtype=np.float64), confidence)
    return MeanCI(float(mean), float(half), len(values))


def format_mean_ci(stat: MeanCI, digits: int) -> str:
    if stat.n == 1:
        return f"{stat.mean:.{digits}f} (n=1)"
    return f"{stat.mean:.{digits}f} ± {stat.half_width:.{digits}f}"


# ---------------------------------------------------------------------------------------------
# reading runs (only the files the engine writes)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RunLogs:
    """What one finished run wrote: its evaluations and its training episodes' ends."""

    evals: list[dict]
    episode_end_steps: np.ndarray
    """env_step at the end of each training episode (train_log.csv)."""
    episode_violations: np.ndarray
    """safety violations of each training episode (seeding and online)."""
    minutes: float | None = None


def read_eval_log(run_dir: Path) -> list[dict]:
    path = run_dir / "eval_log.json"
    return json.loads(path.read_text()) if path.exists() else []


def read_run_logs(run_dir: Path) -> RunLogs:
    evals = read_eval_log(run_dir)
    if not evals:
        raise CompareError(f"{run_dir}: no evaluations in eval_log.json")
    steps, violations = [], []
    train_log = run_dir / "train_log.csv"
    if train_log.exists():
        with train_log.open(newline="") as f:
            for row in csv.DictReader(f):
                steps.append(int(row["env_step"]))
                violations.append(int(row["violations"]))
    done = run_dir / DONE_FILE
    minutes = json.loads(done.read_text()).get("minutes") if done.exists() else None
    return RunLogs(evals, np.asarray(steps, dtype=np.int64), np.asarray(violations, dtype=np.int64), minutes)


def cumulative_violations_at(logs: RunLogs, steps: Sequence[int]) -> np.ndarray:
    """Training violations of the episodes that ended at or before each step (0 before the first)."""
    cumulative = np.concatenate([[0], np.cumsum(logs.episode_violations)])
    return cumulative[np.searchsorted(logs.episode_end_steps, np.asarray(steps), side="right")]


def official_success(evaluation: dict) -> float | str:
    for key in OFFICIAL_SUCCESS_KEYS:
        if key in evaluation:
            return float(evaluation[key])
    return ""


def result_row(scale: Scale, method: str, seed: int, logs: RunLogs) -> dict:
    """One results.csv row: the run's final evaluation and its whole training's violations."""
    final, first = logs.evals[-1], logs.evals[0]
    return {
        "scale": scale.name,
        "task": scale.task,
        "obs": scale.obs_type,
        "method": method,
        "seed": seed,
        "env_steps": int(final["env_step"]),
        "success": float(final["success_rate"]),
        "success_official": official_success(final),
        "success_after_bc": float(first["success_rate"]) if int(first["env_step"]) == 0 else "",
        "violations_train": int(logs.episode_violations.sum()),
        "violations_eval": int(final["violations_total"]),
        "eval_episodes": len(final.get("violations_per_episode", [])),
        "train_episodes": len(logs.episode_violations),
        "minutes": "" if logs.minutes is None else round(float(logs.minutes), 2),
    }


def curve_rows(method: str, seed: int, logs: RunLogs) -> list[dict]:
    """One curves.csv row per evaluation, with the training violations accumulated until then."""
    steps = [int(e["env_step"]) for e in logs.evals]
    cumulative = cumulative_violations_at(logs, steps)
    return [
        {
            "method": method,
            "seed": seed,
            "env_step": step,
            "phase": e.get("phase", ""),
            "success": float(e["success_rate"]),
            "violations_eval": int(e["violations_total"]),
            "violations_train_cumulative": int(c),
            "alpha": e.get("alpha", ""),
            "planner": e.get("planner", ""),
            "gate_alpha": e.get("gate_alpha", ""),
            "gate_success": e.get("gate_success", ""),
            "gate_success_bc": e.get("gate_success_bc", ""),  # (agency_gate_rule 'branches')
            "gate_success_model": e.get("gate_success_model", ""),
            "agency_cap": e.get("agency_cap", ""),
        }
        for e, step, c in zip(logs.evals, steps, cumulative, strict=True)
    ]


# ---------------------------------------------------------------------------------------------
# aggregation (pure)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MethodSummary:
    method: str
    seeds: tuple[int, ...]
    success: MeanCI
    violations_train: MeanCI
    violations_eval: MeanCI
    minutes: MeanCI | None


def summarize(rows: Sequence[dict]) -> list[MethodSummary]:
    """Per method (in the order the rows first name them): mean and 95% CI over its seeds."""
    methods = list(dict.fromkeys(r["method"] for r in rows))
    summaries = []
    for method in methods:
        mine = [r for r in rows if r["method"] == method]
        minutes = [float(r["minutes"]) for r in mine if r["minutes"] != ""]
        summaries.append(
            MethodSummary(
                method=method,
                seeds=tuple(int(r["seed"]) for r in mine),
                success=mean_ci([float(r["success"]) for r in mine]),
                violations_train=mean_ci([float(r["violations_train"]) for r in mine]),
                violations_eval=mean_ci([float(r["violations_eval"]) for r in mine]),
                minutes=mean_ci(minutes) if len(minutes) == len(mine) else None,
            )
        )
    return summaries


@dataclass(frozen=True)
class BandCurve:
    """A method's curve over seeds on one step grid: the mean and its 95% CI band."""

    steps: np.ndarray
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray
    n: int


def aggregate_curves(curves: Sequence[tuple[np.ndarray, np.ndarray]], step_function: bool) -> BandCurve:
    """Mean and 95% CI over seeds of (steps, values) curves, on the union of their steps up to the
    shortest run's end (seeds of one task end episodes at the same steps unless episodes end early,
    e.g. on a fault). `step_function`: a value holds until the next step (cumulative counts);
    otherwise linear between points (evaluations)."""
    if not curves:
        raise ValueError("aggregate_curves: no curves")
    end = min(int(steps[-1]) for steps, _ in curves)
    grid = np.unique(np.concatenate([np.asarray(steps) for steps, _ in curves]))
    grid = grid[grid <= end]
    resampled = []
    for steps, values in curves:
        steps, values = np.asarray(steps), np.asarray(values, dtype=np.float64)
        if step_function:
            index = np.searchsorted(steps, grid, side="right") - 1
            resampled.append(np.where(index >= 0, values[np.clip(index, 0, None)], 0.0))
        else:
            resampled.append(np.interp(grid, steps, values))
    mean, half = mean_ci_over_seeds(np.stack(resampled))
    half = np.nan_to_num(half, nan=0.0)  # one seed: the line alone, no band
    return BandCurve(grid, mean, mean - half, mean + half, len(curves))


def success_curve(logs: RunLogs) -> tuple[np.ndarray, np.ndarray]:
    return (
        np.asarray([int(e["env_step"]) for e in logs.evals]),
        np.asarray([float(e["success_rate"]) for e in logs.evals]),
    )


def violations_curve(logs: RunLogs) -> tuple[np.ndarray, np.ndarray]:
    """Cumulative training violations at every episode end, starting from (0, 0)."""
    return (
        np.concatenate([[0], logs.episode_end_steps]),
        np.concatenate([[0], np.cumsum(logs.episode_violations)]),
    )


# ---------------------------------------------------------------------------------------------
# writers
# ---------------------------------------------------------------------------------------------


def write_csv(path: Path, columns: Sequence[str], rows: Sequence[dict]) -> Path:
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(columns))
        writer.writeheader()
        writer.writerows(rows)
    return path


def markdown_report(
    scale: Scale, summaries: Sequence[MethodSummary], rows: Sequence[dict], command: str
) -> str:
    """results.md: what was run, how the numbers are defined, and mean ± 95% CI per method."""
    env_steps = sorted({int(r["env_steps"]) for r in rows})
    obs = f"{scale.obs_type}, {scale.image_size} px" if scale.obs_type != "state" else "state"
    lines = [
        f"# {scale.task} ({obs}): scale `{scale.name}`",
        "",
        f"Command: `{command}`",
        "",
        f"Final deterministic evaluation at {', '.join(map(str, env_steps))} env steps, "
        f"{scale.eval_episodes} episodes (success: solved at the episode's last step). "
        "Training violations: safety violations summed over every training episode (seeding and online); "
        "eval violations: summed over the final evaluation's episodes. "
        "Mean ± half-width of the 95% t-interval over seeds.",
        "",
        "| method | seeds | success | training violations | eval violations | minutes per run |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for s in summaries:
        minutes = format_mean_ci(s.minutes, 1) if s.minutes is not None else "-"
        lines.append(
            f"| {METHOD_LABELS.get(s.method, s.method)} (`{s.method}`) | {','.join(map(str, s.seeds))} "
            f"| {format_mean_ci(s.success, 2)} | {format_mean_ci(s.violations_train, 1)} "
            f"| {format_mean_ci(s.violations_eval, 1)} | {minutes} |"
        )
    lines += ["", f"Scale `{scale.name}`:", "", "```json", json.dumps(scale.as_dict(), indent=1), "```", ""]
    return "\n".join(lines)


def plot_comparison(curves: dict[str, list[RunLogs]], title: str, out: Path) -> Path:
    """The paper's two panels: success (deterministic eval) and cumulative training safety
    violations vs env steps, mean line and shaded 95% CI per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_success, ax_safety) = plt.subplots(1, 2, figsize=(10, 3.8))
    for method, runs in curves.items():
        label = f"{METHOD_LABELS.get(method, method)} (n={len(runs)})"
        success = aggregate_curves([success_curve(r) for r in runs], step_function=False)
        (line,) = ax_success.plot(success.steps, success.mean, color=METHOD_COLOURS.get(method), label=label)
        colour = line.get_color()
        safety = aggregate_curves([violations_curve(r) for r in runs], step_function=True)
        ax_safety.plot(safety.steps, safety.mean, color=colour, label=label, drawstyle="steps-post")
        if len(runs) > 1:
            ax_success.fill_between(
                success.steps, np.clip(success.low, 0, 1), np.clip(success.high, 0, 1), color=colour,
                alpha=0.2, linewidth=0,
            )  # fmt: skip
            ax_safety.fill_between(
                safety.steps, np.clip(safety.low, 0, None), safety.high, color=colour, alpha=0.2,
                linewidth=0, step="post",
            )  # fmt: skip
    ax_success.set(
        xlabel="env steps", ylabel="success rate (deterministic eval)", ylim=(-0.05, 1.05), title="Success"
    )
    ax_safety.set(
        xlabel="env steps", ylabel="cumulative safety violations", title="Safety (training episodes)"
    )
    ax_safety.set_ylim(bottom=0)  # counts: a flat zero line must read as zero
    for ax in (ax_success, ax_safety):
        ax.set_xlim(left=0)
        ax.grid(alpha=0.3)
    ax_success.legend(fontsize=8, loc="best")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


# ---------------------------------------------------------------------------------------------
# running
# ---------------------------------------------------------------------------------------------


def run_dir_of(output_dir: Path, method: str, seed: int) -> Path:
    return output_dir / "runs" / method / f"seed{seed}"


def run_status(run_dir: Path, scale: Scale) -> str:
    """One of "finished" (skip), "resume" (continue from checkpoints/last) or "fresh" (start over).

    A run is finished when train() returned (done.json) and its last evaluation is at or past the
    scale's total_steps. A run finished under a smaller total_steps is extended (the engine allows
    that); one finished under a larger total_steps or other numbers is refused, so results.csv
    never mixes configurations. An unfinished run continues from its last checkpoint; without one
    there is nothing to continue and it starts over."""
    if not run_dir.exists():
        return "fresh"
    done = run_dir / DONE_FILE
    if done.exists():
        saved_done = json.loads(done.read_text())
        saved_scale = saved_done.get("scale_config", {})
        if int(saved_scale.get("total_steps", 0)) > scale.total_steps:
            raise CompareError(
                f"{run_dir} was run to {saved_scale['total_steps']} env steps, more than the "
                f"{scale.total_steps} of scale {scale.name!r}; use a new --output-dir"
            )
        saved_assets = saved_done.get("task_assets")
        if saved_assets is not None and saved_assets != task_assets_digest():
            raise CompareError(
                f"{run_dir} was run with other simulated task models (lerobot_modem/envs/assets changed "
                "since: another geometry is another experiment); use a new --output-dir"
            )
        saved = _fingerprint(saved_scale)
        current = scale.fingerprint()
        if saved != current:
            differs = sorted(k for k in set(saved) | set(current) if saved.get(k) != current.get(k))
            raise CompareError(
                f"{run_dir} was run with another configuration of scale {scale.name!r} (differs in {differs}); "
                "use a new --output-dir"
            )
        evals = read_eval_log(run_dir)
        if evals and int(evals[-1]["env_step"]) >= scale.total_steps:
            return "finished"
    if (run_dir / "checkpoints" / "last").exists():
        return "resume"
    return "fresh"


def task_assets_digest() -> str:
    """sha256 of the simulated tasks' model files (MJCF), stored with every finished run: the
    scale's numbers do not say which bin walls or hand a run pushed with, and a comparison must
    not mix runs of two geometries."""
    digest = hashlib.sha256()
    root = resources.files("lerobot_modem.envs") / "assets"
    for item in sorted(root.iterdir(), key=lambda entry: entry.name):
        if item.is_file():
            digest.update(item.name.encode() + b"\0" + item.read_bytes())
    return digest.hexdigest()


def _add_attempt_minutes(run_dir: Path, minutes: float) -> float:
    """Wall-clock minutes of every train() call of this run (a resumed run's total), summed."""
    path = run_dir / ATTEMPTS_FILE
    attempts = json.loads(path.read_text()) if path.exists() else []
    attempts.append(round(minutes, 3))
    path.write_text(json.dumps(attempts))
    return float(sum(attempts))


def execute_run(scale: Scale, method: str, seed: int, run_dir: Path) -> str:
    """Bring one run to the scale's total_steps (or leave it if it is there); returns its status."""
    status = run_status(run_dir, scale)
    if status == "finished":
        return status
    if status == "fresh" and run_dir.exists():
        log.info("%s: unfinished and without a checkpoint; starting it over", run_dir)
        shutil.rmtree(run_dir)
    cfg = online_config(scale, method, seed, run_dir, resume=status == "resume")
    start, minutes = time.perf_counter(), None
    try:
        engine.train(cfg)
    finally:
        if run_dir.exists():
            minutes = _add_attempt_minutes(run_dir, (time.perf_counter() - start) / 60.0)
    done = {
        "method": method,
        "seed": seed,
        "scale": scale.name,
        "scale_config": scale.as_dict(),
        "task_assets": task_assets_digest(),
        "final_env_step": int(read_eval_log(run_dir)[-1]["env_step"]),
        "minutes": None if minutes is None else round(minutes, 3),
        "finished_at": dt.datetime.now().isoformat(timespec="seconds"),
    }
    (run_dir / DONE_FILE).write_text(json.dumps(done, indent=1))
    return status


@dataclass(frozen=True)
class ComparisonOutputs:
    results_csv: Path
    curves_csv: Path
    markdown: Path
    plot: Path
    statuses: dict[tuple[str, int], str]
    """(method, seed) -> "finished" (skipped), "resume" or "fresh" (trained in this call)."""


def write_outputs(
    scale: Scale, runs: Sequence[tuple[str, int]], output_dir: Path, command: str
) -> tuple[Path, Path, Path, Path]:
    """results.csv, curves.csv, results.md and comparison.png of the (method, seed) `runs`,
    from the runs' own files."""
    rows, curves, logs_by_method = [], [], {}
    for method, seed in runs:
        logs = read_run_logs(run_dir_of(output_dir, method, seed))
        rows.append(result_row(scale, method, seed, logs))
        curves.extend(curve_rows(method, seed, logs))
        logs_by_method.setdefault(method, []).append(logs)
    results_csv = write_csv(output_dir / "results.csv", RESULT_COLUMNS, rows)
    curves_csv = write_csv(output_dir / "curves.csv", CURVE_COLUMNS, curves)
    markdown = output_dir / "results.md"
    markdown.write_text(markdown_report(scale, summarize(rows), rows, command))
    obs = f"{scale.obs_type} {scale.image_size} px" if scale.obs_type != "state" else "state"
    plot = plot_comparison(
        logs_by_method, f"{scale.task} ({obs}), scale {scale.name}", output_dir / "comparison.png"
    )
    return results_csv, curves_csv, markdown, plot


def run_comparison(
    scale: Scale, methods: Sequence[str], seeds: Sequence[int], output_dir: Path, command: str
) -> ComparisonOutputs:
    """Every (method, seed) run in turn (method-major, as the table reads), then the outputs."""
    output_dir.mkdir(parents=True, exist_ok=True)
    for method in methods:  # a bad method/scale combination fails here, before hours of training
        scale.policy_config(method)
    statuses = {}
    runs = [(m, s) for m in methods for s in seeds]
    for i, (method, seed) in enumerate(runs, start=1):
        run_dir = run_dir_of(output_dir, method, seed)
        print(f"[{i}/{len(runs)}] {method} seed {seed}: {run_status(run_dir, scale)} ({run_dir})", flush=True)
        statuses[(method, seed)] = execute_run(scale, method, seed, run_dir)
    return ComparisonOutputs(*write_outputs(scale, runs, output_dir, command), statuses)


def report_finished(
    scale: Scale, methods: Sequence[str], seeds: Sequence[int], output_dir: Path, command: str
) -> ComparisonOutputs:
    """The outputs of the (method, seed) runs that have finished, training nothing: a table of a
    comparison still in progress (or of one stopped for good), which says what it leaves out."""
    statuses = {(m, s): run_status(run_dir_of(output_dir, m, s), scale) for m in methods for s in seeds}
    runs = [run for run, status in statuses.items() if status == "finished"]
    left_out = [f"{m} seed {s} ({status})" for (m, s), status in statuses.items() if status != "finished"]
    if left_out:
        print(f"not finished, left out of the report: {', '.join(left_out)}", flush=True)
    if not runs:
        raise CompareError(
            f"no finished run under {output_dir} among methods {list(methods)} x seeds {list(seeds)}"
        )
    return ComparisonOutputs(*write_outputs(scale, runs, output_dir, command), statuses)


# ---------------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------------


def parse_methods(text: str) -> list[str]:
    methods = list(dict.fromkeys(m.strip() for m in text.split(",") if m.strip()))
    unknown = [m for m in methods if m not in METHOD_PRESETS]
    if unknown or not methods:
        raise UsageError(
            f"--methods: unknown method(s) {', '.join(unknown) or '(none given)'}; valid: {', '.join(METHOD_PRESETS)}"
        )
    return methods


def parse_seeds(text: str) -> list[int]:
    try:
        seeds = list(dict.fromkeys(int(s) for s in text.split(",") if s.strip()))
    except ValueError:
        raise UsageError(f"--seeds: expected comma-separated integers such as 1,2,3, got {text!r}") from None
    if not seeds or any(s < 0 for s in seeds):
        raise UsageError(f"--seeds: expected comma-separated integers >= 0 such as 1,2,3, got {text!r}")
    return seeds


def parse_scale(name: str | None) -> Scale:
    if name not in SCALES:
        given = "not given" if name is None else f"unknown scale {name!r}"
        raise UsageError(f"--scale: {given}; valid: {', '.join(SCALES)}")
    return SCALES[name]


def scales_listing() -> str:
    lines, width = [], max(len(name) for name in SCALES) + 2
    for s in SCALES.values():
        obs = f"{s.obs_type} {s.image_size}px" if s.obs_type != "state" else "state"
        lines.append(
            f"{s.name:<{width}}{s.task} ({obs}), {s.total_steps} steps, eval every {s.eval_freq} x "
            f"{s.eval_episodes} episodes, methods {','.join(s.default_methods)}\n{'':<{width}}{s.description}"
        )
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROGRAM,
        description="Run MoDem-V2 methods x seeds on one task at a named scale through the online engine, "
        "then write results.csv, curves.csv, results.md and comparison.png. Finished runs are skipped and "
        "unfinished ones resumed, so the same command continues a stopped comparison.",
    )
    parser.add_argument("--scale", help=f"one of: {', '.join(SCALES)} (see --list-scales)")
    parser.add_argument(
        "--methods", help=f"comma-separated presets from {', '.join(METHOD_PRESETS)}; default: the scale's"
    )
    parser.add_argument("--seeds", default="1,2,3", help="comma-separated seeds (default 1,2,3)")
    parser.add_argument("--output-dir", type=Path, help="default: outputs/compare/<scale>")
    parser.add_argument("--list-scales", action="store_true", help="print the named scales and exit")
    parser.add_argument(
        "--report-only",
        action="store_true",
        help="train nothing: write the outputs of the runs among methods x seeds that have finished",
    )
    return parser


def main(argv: Sequence[str] | None = None) -> None:
    args_list = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(args_list)
    if args.list_scales:
        print(scales_listing())
        return
    try:
        scale = parse_scale(args.scale)
        methods = parse_methods(args.methods) if args.methods is not None else list(scale.default_methods)
        seeds = parse_seeds(args.seeds)
    except UsageError as error:
        print(f"{PROGRAM}: error: {error}", file=sys.stderr)
        raise SystemExit(2) from None
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(asctime)s %(name)s: %(message)s")
    quiet_library_noise()
    output_dir = args.output_dir or Path("outputs/compare") / scale.name
    command = shlex.join([PROGRAM, *args_list])
    try:
        report = report_finished if args.report_only else run_comparison
        outputs = report(scale, methods, seeds, output_dir, command)
    except CompareError as error:
        print(f"{PROGRAM}: error: {error}", file=sys.stderr)
        raise SystemExit(1) from None
    print(outputs.markdown.read_text().split("\nScale `")[0].rstrip())
    print(f"\n{outputs.results_csv}\n{outputs.curves_csv}\n{outputs.markdown}\n{outputs.plot}")


if __name__ == "__main__":
    main()
