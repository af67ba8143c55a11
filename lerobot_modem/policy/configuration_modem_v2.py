"""Configuration of the MoDem-V2 policy (`--policy.type=modem_v2`).

Every hyperparameter in docs/algorithm.md is a field here, with the paper's values (Table I and the
official scripts' real values) as defaults. Method presets (`method=`) choose the ablation flags of
the paper's comparison; every flag left at `None` is filled from the preset, so a single field can
still be overridden on the command line, e.g.
`--policy.method=modem_v1 --policy.ensemble_size=3`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.configs.types import FeatureType
from lerobot.optim import AdamConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGE, OBS_IMAGES, OBS_STATE

from lerobot_modem.utils.config_errors import shows_config_errors

# ----------------------------------------------------------------------------------------------
# Method presets: the paper's comparison table. One code path; presets differ only in these flags.
# ----------------------------------------------------------------------------------------------

PRESET_FLAGS = (
    "sampling",
    "agency_transfer",
    "ensemble_size",
    "value_min_weight",
    "value_mean_weight",
    "value_std_weight",
    "use_planner",
    "torque_penalty",
)

_MIN = (1.0, 0.0, 0.0)  # rank by the min of the estimates (TD-MPC / MoDem)
_MEAN_STD = (0.0, 1.0, -10.0)  # mean - 10 std: pessimism under ensemble disagreement (MoDem-V2)


def _preset(
    sampling: str,
    agency_transfer: bool,
    ensemble_size: int,
    ranking: tuple[float, float, float],
    use_planner: bool = True,
    torque_penalty: float = 0.0,
) -> dict[str, object]:
    w_min, w_mean, w_std = ranking
    return dict(
        sampling=sampling, agency_transfer=agency_transfer, ensemble_size=ensemble_size,
        value_min_weight=w_min, value_mean_weight=w_mean, value_std_weight=w_std,
        use_planner=use_planner, torque_penalty=torque_penalty,
    )  # fmt: skip


# One row per line of docs/algorithm.md's method table.
METHOD_PRESETS: dict[str, dict[str, object]] = {
    # Original MoDem: 95% N(0, 2^2) prior + 5% policy samples, MPPI with warm start, planner from
    # the first online step, one learned pair ranked by the min of its two heads.
    "modem_v1": _preset("gaussian", False, 2, _MIN),
    "centering": _preset("policy", False, 2, _MIN),  # policy-centred sampling alone
    "schedule": _preset("policy", True, 2, _MIN),  # + agency transfer
    "ensemble": _preset("policy", False, 6, _MEAN_STD),  # + actor-critic ensemble, mean - 10 std
    "modem_v2": _preset("policy", True, 6, _MEAN_STD),  # all three safety ingredients
    "bc": _preset("policy", False, 2, _MIN, use_planner=False),  # the BC actor acts, no planner
    # The paper's appendix baseline: MoDem with a torque penalty in the reward (sweep c).
    "modem_v1_torque_penalty": _preset("gaussian", False, 2, _MIN, torque_penalty=0.01),
}

SAMPLING_MODES = ("policy", "gaussian")
EXPLORATION_MODES = ("sampled_elite", "planned_mean")
AGENCY_DRAWS = ("step", "episode")
ACTOR_PULL_TARGETS = ("replay", "bc_actor", "successes")
VALUE_FLOORS = ("none", "return")
AGENCY_GATE_RULES = ("best", "branches")
REWARD_INPUTS = ("latent_action", "next_latent")
MODEL_FIRST_ACTIONS = ("learned_actors", "bc_actor")
TRAINING_OBJECTIVES = ("bc", "world_model")
PLANNER_DTYPES = ("auto", "float32", "bfloat16")
UPDATE_DTYPES = ("auto", "float32", "bfloat16")
DEPTH_UNITS = ("normalized", "m", "mm")


# LeRobot's single-camera datasets and envs name their image `observation.image` (OBS_IMAGE);
# here that camera is called `image`, next to the `observation.images.<cam>` cameras.
SINGLE_CAMERA = "image"


def camera_name(key: str) -> str:
    """Camera name of an image feature key (`observation.images.left` -> `left`,
    `observation.image` -> `image`, `observation.image_depth` -> `image_depth`); a name stays."""
    if key.startswith(f"{OBS_IMAGES}."):
        return key[len(OBS_IMAGES) + 1 :]
    if key.startswith(OBS_IMAGE):
        return SINGLE_CAMERA + key[len(OBS_IMAGE) :]
    return key


@PreTrainedConfig.register_subclass("modem_v2")
@shows_config_errors
@dataclass
class ModemV2Config(PreTrainedConfig):
    """MoDem-V2 (Lancaster et al.) policy configuration.

    Inputs come from the dataset/env features that LeRobot fills in `input_features`: zero or more
    cameras `observation.images.<cam>` (RGB, optionally with a 1-channel depth image
    `observation.images.<cam><depth_suffix>` of the same size, fused into an RGB-D stack) and the
    proprioception `observation.state` (+ `observation.environment_state` when present). Without a
    camera the encoder is the state MLP alone (state mode: privileged object state from the sims'
    `obs_type=state`, or a robot's own state estimate); every other part is the same.
    """

    # --- method -----------------------------------------------------------------------------
    method: str = "modem_v2"
    """Preset of the paper's comparison: modem_v2, modem_v1, centering, schedule, ensemble, bc,
    modem_v1_torque_penalty. Fills every preset flag below that is left at None."""
    sampling: str | None = None
    """Model-branch action sampling: 'policy' (policy-centred rollouts of the learned actors,
    MoDem-V2) or 'gaussian' (MoDem v1: N(0, prior_std^2) samples + a policy fraction, MPPI)."""
    agency_transfer: bool | None = None
    """Ramp the probability alpha of using the planner from 0 to 1 after seeding (MoDem-V2).
    False: the planner acts from the first online step (alpha = 1 after seeding)."""
    ensemble_size: int | None = None
    """K actor-critic pairs including the BC pair (paper: 5 learned + 1 BC = 6)."""
    value_min_weight: float | None = None
    """w on the min over the 2(K-1) terminal value estimates when ranking trajectories."""
    value_mean_weight: float | None = None
    """w1 on their mean (paper: 1)."""
    value_std_weight: float | None = None
    """w2 on their (unbiased) std (paper: -10, i.e. pessimism under model uncertainty)."""
    use_planner: bool | None = None
    """False: act with the BC actor only (the `bc` method)."""
    torque_penalty: float | None = None
    """Reward penalty coefficient c on the joint-torque norm (read by the online engine)."""
    violation_penalty: float = 0.0
    """Reward cost per control step with a safety violation (torque limit or contact > 100 N),
    subtracted from the rewards the update sees (read by the online engine). 0 = the paper's
    sparse task reward. The sim counterpart of a hardware fault's cost: a reward that never sees
    a violation is indifferent to one, and a learned policy that pushes its object harder to hold
    it at the goal presses the fingers into the world (docs/results, incline push)."""

    # --- inputs -------------------------------------------------------------------------------
    cameras: list[str] | None = None
    """Camera names to use (suffix after `observation.images.`; LeRobot's single-camera key
    `observation.image` is the camera `image`); None = every image feature."""
    depth_suffix: str = "_depth"
    """An image feature `<cam><depth_suffix>` is fused with `<cam>` into one RGB-D conv stack."""
    frame_stack: int = 2
    """Number of consecutive frames stacked along channels per camera."""
    depth_unit: str = "normalized"
    """What depth images hold: 'normalized' (the envs' and robots' uint8 encoding read as [0, 1],
    i.e. depth / depth_range_m), or metric depth maps in 'm' or 'mm' (LeRobot's depth-map
    datasets; `lerobot-train` decodes them in mm by default). Metric depth is scaled to the
    normalized form; normalized input outside [0, 1] is refused as a sign of a unit mismatch."""
    depth_range_m: float = 2.5
    """Depth that maps to 1.0 in the normalized encoding (lerobot_modem.control.depth)."""
    state_std_floor: float = 0.05
    """Smallest std the MEAN_STD normalisation of `observation.state` / `environment_state`
    divides by (in the state's own units: rad, m, rad/s). Ten demos barely move some
    dimensions (std 1e-3 or 0), which would turn an unseen small change into a huge input;
    0 = the datasets' std as is."""

    # --- architecture (paper Table I) -------------------------------------------------------
    latent_dim: int = 50
    mlp_dim: int = 512
    encoder_dim: int = 256
    """Hidden width of the proprioception and fusion MLPs."""
    num_channels: int = 32
    """Conv channels of each camera's encoder."""
    max_conv_layers: int = 6
    """Conv layers per camera (k7 s2, k5 s2, then k3 s2); fewer are used when the image is small."""

    # --- world-model learning (paper appendix; official coefficients) ------------------------
    training_objective: str = "bc"
    """What `forward()` optimises: 'bc' (phase 1; what `lerobot-train` runs by default) or
    'world_model' (consistency + reward + TD with per-actor bootstrapping + actor losses)."""
    horizon: int = 5
    """H: model rollout / TD horizon in training and the maximal planning horizon."""
    discount: float = 0.95
    rho: float = 0.5
    """lambda: temporal weight rho^t of the H-step losses."""
    consistency_coef: float = 2.0
    reward_coef: float = 0.5
    value_coef: float = 0.1
    actor_bc_weight: float = 2.5
    """Weight of the learned actors' pull towards the replay's actions, times (1 - alpha): with
    agency transfer the actors leave the data's actions only as fast as the planner takes over
    (alpha = 1 after seeding without agency transfer, so the v1 baselines train the paper's
    loss). The Q term is scaled by its batch mean |Q|, so 2.5 keeps an actor within about 0.1
    of the data where the critic's action slope is half its value (objectives.actor_loss).
    0 = the paper's actor loss."""
    actor_bc_floor: float = 0.0
    """With agency transfer, the pull's (1 - alpha) factor never falls below this, so the actors
    stay anchored to the replay's actions (more and more the planner's own) after the transfer
    ends; 0 = the pull ends with it. Without agency transfer (the v1 presets) it has no effect:
    they train the paper's loss. See `schedules.actor_pull_weight`."""
    actor_pull_target: str = "replay"
    """What the actors' pull (`actor_bc_weight`) pulls towards: 'replay' (the batch's actions,
    TD3+BC), 'bc_actor' (the frozen BC actor's action at the same states) or 'successes' (the
    batch's actions in windows of episodes that succeeded -- the demos and the agent's own
    successes -- and the BC actor's action elsewhere). As alpha grows the replay's actions are
    more and more the planner's own, so the 'replay' pull anchors the actors to where they
    already drifted; 'bc_actor' keeps them near the BC policy, which is what agency transfer
    hands over from; 'successes' anchors them to what worked, so the anchor itself improves
    with the agent's successful episodes (filtered BC; needs the online engine's replay, which
    marks each window's episode). Tried on the planar push (state, weight 25, floor 1, tuning
    seeds 1 / 5): 0.67 / 0.90 against BC 0.77 / 0.90, its actors alone 0.30-0.47 against the BC
    actor's 0.57 after 4000 steps; not adopted (README, Results)."""
    critic_target: str = "own"
    """TD target of the learned critics: 'own' (min of critic i's two target heads at pi_i's
    action, the official code) or 'ensemble_min' (min over every learned critic's target heads
    at pi_i's action; pessimistic where the critics disagree, see objectives.td_targets)."""
    value_floor: str = "none"
    """A floor under every critic's TD target: 'none' (r + gamma Qbar', the official code) or
    'return' (max(r + gamma Qbar', G_t), G_t the discounted return the episode actually
    collected from step t, which the online engine's replay stores per row). One-step TD moves a
    sparse reward back one step per target-network lag: on the planar push (state, 50-step
    episodes, tuning seed 1) Q_0 still read -0.29 and -0.11 at the first step of successful BC
    episodes after 2000 and 4000 env steps, against a return of 1.40 there, and ~0 up to step
    20 of 50 (return 3.92), so neither branch could tell a good approach from a missed push.
    G_t is what the executed actions earned; with a deterministic simulator and rewards >= 0
    the optimal value is at least that (with penalties or noise it is an estimate, not a bound).
    Needs the engine's replay (a dataset batch carries no returns). Alone it barely moved the
    runs (tuning seeds 0.70 / 0.97 against 0.77 / 0.90 without): the default BC branch's weights
    are near uniform whatever Q_0 says; `presets.SMALL_DATA_RETURNS` pairs it with a sharp BC
    branch (README, Results)."""
    actor_objective: str = "own_critic"
    """What learned actor i maximises: 'own_critic' (the min of critic i's two heads at its
    action, the official code) or 'ensemble_rank' (the planner's ranking value -- w_min * min +
    w_mean * mean + w_std * std, MoDem-V2: mean - 10 std -- over the heads of every learned
    critic at its action). With 'own_critic' each actor follows its own critic's errors: on the
    planar push (state) the learned actors alone fell from the BC actor's 0.67 to 0.00-0.13
    success within 1000 online updates, while their critics valued their actions 11% above
    pi_0's (docs/results/actor_collapse_checks.csv); where the critics disagree the ranking
    value is low, so an actor gains only where they agree that it gains."""
    reward_input: str = "latent_action"
    """What the learned reward R reads: 'latent_action' (R(z_t, a_t), the paper and TD-MPC) or
    'next_latent' (R(d(z_t, a_t)), the latent the dynamics predict after the action). The sparse
    reward r_t is a function of the state after a_t (the task solved then); R(z, a) must learn
    from few transitions where that differs from the state before it, and where the data hold
    none it predicts what the current state earns. Measured at 64 px (planar push, seed 3's final
    checkpoint): 1.08 on the pushes that took the block off the goal (true 0), 0.50 on those that
    brought it on (true 1), and the model branch pushed the block through the goal in 18 of 30
    episodes; the replay held no step off the goal at all. R(d(z, a)) scores where the dynamics
    take the block, which every push in the data trains. Tried (scale cpu_pixels64_next_reward,
    the same code otherwise): report seeds 2 / 3 / 4 ended at 0.37 / 0.60 / 0.10 against 0.07 /
    0.20 / 0.10 with R(z, a) (BC 0.07 / 0.30 / 0.03); tuning seeds 1 / 5 at 0.20 / 0.20 against
    0.13 / 0.37 (BC 0.17 / 0.33). Not the default: the choice rests on the tuning seeds, and they
    do not favour it (README, Results)."""
    loss_clamp: float = 1e4
    """Each per-sample loss term is clamped here before weighting (official)."""
    optimizer_lr: float = 3e-4
    grad_clip_norm: float = 10.0
    target_tau: float = 0.01
    """EMA rate of the target networks."""
    target_update_every: int = 2
    """Update the EMA targets every this many optimiser steps."""
    random_shift_pad: int | None = None
    """Random-shift augmentation pad in pixels; None = image_size // 21 (10 px at 224)."""

    # --- planning (Algorithm 1) --------------------------------------------------------------
    num_samples: int = 510
    """Population N (split evenly over the learned actors in policy-centred sampling)."""
    num_elites: int = 64
    """Elites of the model branch (top trajectories by the ranking value)."""
    bc_branch_elites: int | None = None
    """Samples the BC branch's softmax weights: None = all of them (the paper's Algorithm 1). The
    official code's top num_elites moved every action along an untrained Q_0's gradient and made
    the agent at alpha = 0 worse than its BC actor (see planner._bc_branch)."""
    model_branch_min_ess: float = 0.0
    """0 = the paper's model branch (top num_elites trajectories, softmax, sampled elite). > 0:
    a soft selection over every trajectory within the same trust region as the BC branch,
    around the learned actors' mean action, so the planner refines the actors' proposal instead
    of moving ~1.6 sigma along the critics' gradient at every step. Measured on the planar push
    (state, checkpoint after 3000 env steps, 50 seeded episodes): model branch alone 0.06
    success at 0, 0.56 at 0.9 (BC actor 0.52); the CPU comparison scales use 0.9."""
    model_branch_first_action: str = "learned_actors"
    """Where the model branch draws each trajectory's first action (the one the robot executes):
    'learned_actors' (policy-centred sampling, the paper) or 'bc_actor' (around the frozen BC
    actor's action with the BC policy's noise; the later steps still follow the learned actors,
    the values are the same model rollouts and learned critics, the soft selection is centred
    at pi_0). Why: on the planar push (state) learned actors pulled to within 0.02 of pi_0
    still lost up to half its success alone (0.30-0.47 vs 0.57, 30 held-out episodes), a task
    whose success turns on action differences that small; 'bc_actor' makes the model branch
    refine pi_0's own action, as the BC branch does with Q_0. Measured there (30 held-out
    episodes, 3000-step checkpoints): model branch alone 0.70 / 0.93 against the BC actor's
    0.57 / 0.97 (tuning seeds 1 / 5; 0.27-0.40 / 0.60 with 'learned_actors'). A sharper
    selection among those first actions did not beat pi_0 either (temperature 50, min_ess 0.9 /
    0.5 / 0.2: 0.67 / 0.63 / 0.60 and 0.93 / 1.00 / 1.00). presets.SMALL_DATA uses 'bc_actor'."""
    bc_branch_min_ess: float = 0.9
    """Trust region of the BC branch: the softmax temperature is lowered, per observation, until
    the weights' effective sample size is at least this fraction of the samples, so an early,
    overconfident Q_0 cannot move the action far from pi_0 (0 = the plain temperature)."""
    temperature: float = 0.5
    """Inverse softmax temperature over elite values: weights = exp(t * (v - v_max))."""
    bc_branch_temperature: float | None = None
    """Inverse temperature of the BC branch's softmax (None: `temperature`). Q_0's values of
    pi_0's samples differ by hundredths at `bc_noise_std` 0.03, so at 0.5 the weights are
    nearly uniform and the branch is pi_0 whatever Q_0 has learned; a large value (1e4) leaves
    the sharpness to the trust region, which then holds the weights' effective sample size at
    `bc_branch_min_ess` in every state whatever the scale of Q_0's values."""
    bc_branch_value_std_weight: float | None = None
    """How the BC branch scores pi_0's samples with Q_0's two heads: None, by their min (the
    official code); a float w <= 0, by their mean + w * std (the two heads' unbiased std,
    |Q_0^1 - Q_0^2| / sqrt(2)), the lower confidence bound the model branch ranks its
    trajectories by (w = -10 there). The min is this bound at w = -1/sqrt(2). Why a stronger
    one: a sharp branch that follows Q_0 where its heads disagree pushed the planar push's block
    on through the goal once its trust region was at ESS 0.5 (state, report seed 4 after 8000
    env steps: 22 of 100 held-out episodes solved and then lost, pi_0 none). Set on that
    checkpoint at evaluation, -3 scored 0.77 on those episodes against 0.70, -10 0.73 (by the
    official criterion 0.75 against 0.92: it gave up what Q_0 had gained over pi_0); on the
    tuning seeds' checkpoints -3 was within noise of the min (seeds 1 / 5, 4000 steps: 0.92 /
    0.96 against 0.95 / 0.96; 8000: 0.96 / 0.99 against 0.96 / 1.00). A training run with it:
    presets.SMALL_DATA_RETURNS_LCB (-3), README Results."""
    bc_branch_trust_ramp: bool = False
    """Widen the BC branch's trust region as the agency schedule ramps: the ESS floor is
    1 - (1 - bc_branch_min_ess) * alpha_schedule (the schedule's alpha, not the success gate's
    cap), so the branch is pi_0 at the end of seeding and follows Q_0 up to `bc_branch_min_ess`
    once alpha reaches 1 (`schedules.bc_branch_ess_floor`). Q_0 needs online data before its
    differences are worth following: on one planar-push run's checkpoints (state, 50 held-out
    episodes) the sharp branch (ESS 0.5) scored within noise of pi_0 after 1000-2000 steps and
    above it after 3000-4000, while a run sharp from the start lost 17 points right after the
    initial fit. Only does anything with a sharp `bc_branch_temperature`. Tried on the planar
    push (state, report seeds 2, 3, 4): 0.77 / 0.93 / 0.27 against 0.70 / 0.90 / 0.67 without
    it (BC 0.70 / 0.97 / 0.70), so it is off by default (README, the learning path; the model
    branch of those runs acted with stale weights, the BC branch did not)."""
    iterations: int = 1
    """MPPI/CEM iterations (only the gaussian sampler iterates)."""
    momentum: float = 0.1
    """Mean momentum of the gaussian sampler (applied to the warm start as well)."""
    prior_std: float = 2.0
    """Std of the N(0, prior_std^2) prior samples of MoDem v1 (also the max exploration std)."""
    policy_fraction: float = 0.05
    """Fraction of policy-guided trajectories of MoDem v1."""
    actor_std: float = 0.1
    """Std of the actors' truncated-normal action noise (rollouts, TD targets, seeding)."""
    noise_clip: float = 0.3
    bc_noise_std: float | None = None
    """Std of the BC policy's exploration around pi_0: the noise of the BC actor acting alone
    while exploring (seeding, the `bc` method in training) and of the BC branch's N samples
    (so its exploring action, one weighted sample, explores like seeding, and its deterministic
    shift from pi_0 scales with it). None = actor_std (the official code). Contact-sensitive
    tasks want less: on the planar push (state, 50 seeded episodes) the BC actor's success is
    0.46 deterministic, 0.26 with noise std 0.03 and 0.00 with 0.1, so seeding at 0.1 collects no
    reward; on the incline push std 0.1 raises ~14 safety violations per episode."""
    exploration_std: float = 0.1
    """Lower clamp of the final exploration noise added to the planned action while training
    (exploration 'planned_mean': the std of the model branches' noise on the planned action)."""
    exploration: str = "sampled_elite"
    """How a planning branch explores while training. 'sampled_elite' (the official code): one
    elite drawn by its softmax weight, plus noise with the elites' std (>= exploration_std) in the
    model branches; the BC branch's drawn sample is pi_0 + its BC noise. 'planned_mean': the
    deterministic action (the weighted mean) plus truncated noise of a fixed std, bc_noise_std
    in the BC branch and exploration_std in the model branches. Under the trust regions the
    weights are nearly uniform, so a sampled elite is one learned actor's noisy proposal and the
    actors' disagreement becomes exploration; on the incline push (state, tuning seeds 1 and 5)
    'planned_mean' did not reduce the training violations (-4% / -11%, within the runs' spread)
    and ended with lower success, so the official rule stays the default (README)."""
    planner_dtype: str = "auto"
    """Dtype of the planner's network evaluations: 'float32', 'bfloat16' (a bf16 copy of the
    weights, refreshed when they change; values are accumulated in float32) or 'auto':
    bfloat16 where the planning device computes it natively (CUDA with compute capability >= 8;
    a CPU with avx512_bf16 or amx_bf16, not capped by ONEDNN_MAX_CPU_ISA/ATEN_CPU_CAPABILITY),
    float32 elsewhere: emulated bf16 is ~100x slower than float32 on an AVX2-only CPU. The
    policy logs once which dtype 'auto' chose and why (`lerobot_modem.utils.cpu`)."""
    planner_rescore: int = 8
    """When planning in bfloat16 (planner_dtype='bfloat16', or 'auto' on native-bf16 hardware):
    trajectories ranked around the elite boundary (centred on rank num_elites) that are
    evaluated again in float32 with the same noise, so bf16 rounding does not decide the elite
    set (policy-centred sampling; 0 = off)."""
    planner_chunk_rows: int = 1024
    """Rows per block of the terminal critic scoring (keeps activations in the CPU cache)."""
    update_dtype: str = "auto"
    """Precision of the online engine's updates (BC, initial fit, online; `lerobot-train` keeps
    float32): 'float32' (the official code), 'bfloat16' (autocast: bf16 matmuls and
    convolutions with float32 weights, gradients, optimiser state and losses; only where the
    device computes bf16 natively, a CUDA GPU or an AMX / AVX512-BF16 CPU: emulated it is ~100x
    slower) or 'auto', the default (bfloat16 where native, as `planner_dtype`, float32
    elsewhere; logged once). bf16 changes the training numerics: on the 64 px planar push's
    tuning seeds its agents scored as the float32 ones on 100 held-out episodes (README)."""

    # --- schedules (pure functions of the env step, see schedules.py) ------------------------
    seed_steps: int = 5000
    """Seeding steps with the noisy BC policy (7500 for in-hand reorientation)."""
    agency_ramp_steps: int = 100_000
    """alpha ramps 0 -> 1 linearly over this many steps after seeding (25k for sim incline push)."""
    agency_gate_step: float = 0.0
    """Success-gated agency transfer (the official code's `limit_mix_sched`, its setting for the
    real robot; 0 = off, the paper's simulated runs). With agency transfer, alpha is also capped:
    the cap starts at 0, and after each gate evaluation (the online engine runs one beside every
    periodic evaluation, on its own episode seeds) it becomes that evaluation's alpha + this step
    when its success is at least the best gate success so far, else the alpha of that best
    evaluation. So the planner gets more agency only while it does no worse than the agent did
    before, and gives back what it lost (official: +0.05 per such evaluation, never back).
    `schedules.gated_agency_cap`."""
    agency_gate_tolerance: float = 0.0
    """How many standard errors of a gate evaluation's success (`schedules.gate_tolerance`, at
    the best success and the gate's episode count) an evaluation may fall short of the best and
    still count as no worse. 0: strictly at least the best. With 30 gate episodes one standard
    error is about 0.08 at a 0.7 success, as much as two evaluations of the same policy differ;
    the strict gate kept alpha at 0 for a whole run when the BC actor's first evaluation was a
    lucky draw (planar push, state, 2 of 3 report seeds: 0.83 then 0.77-0.80). Tried at 1 on
    the planar push (state) and not adopted: both tuning seeds then reached alpha 1 by 4000 steps,
    where the learned actors lose (0.13 / 0.63 against BC 0.77 / 0.90; README, Results)."""
    agency_gate_probe: bool = False
    """Where the gate evaluation runs. False (the official order): at the current alpha, and an
    evaluation no worse than the best moves the cap one `agency_gate_step` beyond it, so the
    agent then trains and is evaluated at an alpha no evaluation has tried. True: once the
    policy plans (env step >= seed_steps), at that next alpha, min(1, alpha + step), and the cap
    moves there only if it did no worse (else back to the last alpha that did): every alpha the
    agent acts at was first shown to do no worse on the gate's own episodes. The probe's
    episodes run the riskier alpha the official order would train at anyway, for fewer steps.
    Tried on the planar push (state, with `agency_gate_tolerance` 1) and not adopted: it never
    re-tests the alpha the agent is at, which degraded between gates (README, Results)."""
    agency_gate_rule: str = "best"
    """What a gate evaluation compares. 'best' (the official rule, above): the agent at its
    current alpha against the best gate success so far. 'branches': once the policy plans, the
    BC branch (alpha 0) and the model branch (alpha 1) on the same gate episodes; the cap moves
    one `agency_gate_step` up when the model branch does no worse than the BC branch (within
    `agency_gate_tolerance` standard errors at the BC branch's rate) and back to 0 when it does
    worse (`schedules.branch_agency_cap`); no gate evaluation runs while seeding. The bar is the
    BC branch as it is now, improved by the online critic, not an older evaluation of another
    alpha. Costs a second gate evaluation per evaluation. Measured on the planar push (state,
    presets.SMALL_DATA_RETURNS): the BC branch passed the model branch by 3000 env steps on every
    seed and the gate then held alpha at 0; report seeds 0.90 / 0.97 / 0.53 at 8000 steps against
    BC 0.53 / 0.87 / 0.63 (README, Results)."""
    agency_draw: str = "step"
    """How often the branch that acts is drawn with probability alpha. 'step' (the official
    code): at every control step, so the BC branch and the planner alternate within an episode.
    'episode': once per episode (at the first planned step after `reset()`), so each episode is
    acted by one branch from start to end, and at any alpha each branch only meets states its
    own actions lead to. Tried on the incline push (state, tuning seeds 1 and 5), where one
    checkpoint exploring at alpha 0.6 had violated more (75 of 300 steps) than at alpha 0 or 1
    (17, 36): 365 and 332 training violations against 291 and 313 per step, so the official rule
    stays the default (README, the learning path; runs made while a bf16 planner missed the
    fused optimiser's updates, so their model branch acted with stale weights)."""
    horizon_start: int = 1
    horizon_ramp_steps: int = 25_000
    """Planning horizon ramps horizon_start -> horizon over this many env steps."""

    # --- evaluation ---------------------------------------------------------------------------
    eval_agency_alpha: float | None = None
    """Fixed alpha in deterministic (eval) mode; None = the schedule's alpha at the policy's step."""
    eval_seed: int = 0
    """Seed of the planner's generator in deterministic mode (re-seeded at every reset())."""

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            # Images arrive as [0, 1] floats from LeRobot's loaders and env wrappers; the conv
            # stacks are trained on exactly that range, so no image statistics are needed.
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.MEAN_STD,
            "ENV": NormalizationMode.MEAN_STD,
            # Our tasks and robots define a normalised [-1, 1] action space already; MIN_MAX over
            # ten demos would shrink the planner's box to the demos' range.
            "ACTION": NormalizationMode.IDENTITY,
        }
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.method not in METHOD_PRESETS:
            raise ValueError(
                f"method: unknown preset {self.method!r}; expected one of {sorted(METHOD_PRESETS)}"
            )
        for name, value in METHOD_PRESETS[self.method].items():
            if getattr(self, name) is None:
                setattr(self, name, value)
        self._check_values()

    def _check_values(self) -> None:
        def need(cond: bool, name: str, expectation: str) -> None:
            if not cond:
                raise ValueError(f"{name}: expected {expectation}, got {getattr(self, name)!r}")

        need(self.sampling in SAMPLING_MODES, "sampling", f"one of {SAMPLING_MODES}")
        need(
            self.training_objective in TRAINING_OBJECTIVES,
            "training_objective",
            f"one of {TRAINING_OBJECTIVES}",
        )
        need(self.planner_dtype in PLANNER_DTYPES, "planner_dtype", f"one of {PLANNER_DTYPES}")
        need(self.update_dtype in UPDATE_DTYPES, "update_dtype", f"one of {UPDATE_DTYPES}")
        need(
            self.ensemble_size >= 2, "ensemble_size", "an int >= 2 (the BC pair + at least one learned pair)"
        )
        need(self.frame_stack >= 1, "frame_stack", "an int >= 1")
        need(self.horizon >= 1, "horizon", "an int >= 1")
        need(
            1 <= self.horizon_start <= self.horizon, "horizon_start", f"an int in [1, horizon={self.horizon}]"
        )
        need(0.0 < self.discount <= 1.0, "discount", "a float in (0, 1]")
        need(self.num_samples >= 1, "num_samples", "an int >= 1")
        need(
            1 <= self.num_elites <= self.num_samples,
            "num_elites",
            f"an int in [1, num_samples={self.num_samples}]",
        )
        need(
            self.bc_branch_elites is None or 1 <= self.bc_branch_elites <= self.num_samples,
            "bc_branch_elites",
            f"None (all samples) or an int in [1, num_samples={self.num_samples}]",
        )
        need(0.0 <= self.bc_branch_min_ess <= 1.0, "bc_branch_min_ess", "a float in [0, 1]")
        need(
            self.bc_branch_temperature is None
            or (math.isfinite(self.bc_branch_temperature) and self.bc_branch_temperature > 0),
            "bc_branch_temperature",
            "None (the shared `temperature`) or a finite float > 0",
        )
        need(
            self.bc_branch_value_std_weight is None
            or (math.isfinite(self.bc_branch_value_std_weight) and self.bc_branch_value_std_weight <= 0),
            "bc_branch_value_std_weight",
            "None (the min of Q_0's two heads) or a finite float <= 0 (mean + w * std: pessimism)",
        )
        need(0.0 <= self.model_branch_min_ess <= 1.0, "model_branch_min_ess", "a float in [0, 1]")
        need(
            self.model_branch_first_action in MODEL_FIRST_ACTIONS,
            "model_branch_first_action",
            f"one of {MODEL_FIRST_ACTIONS}",
        )
        need(self.iterations >= 1, "iterations", "an int >= 1")
        need(self.planner_chunk_rows >= 1, "planner_chunk_rows", "an int >= 1")
        need(self.planner_rescore >= 0, "planner_rescore", "an int >= 0")
        need(
            math.isfinite(self.violation_penalty) and self.violation_penalty >= 0,
            "violation_penalty",
            "a finite float >= 0",
        )
        need(self.depth_unit in DEPTH_UNITS, "depth_unit", f"one of {DEPTH_UNITS}")
        need(self.depth_range_m > 0, "depth_range_m", "a float > 0")
        need(self.state_std_floor >= 0, "state_std_floor", "a float >= 0")
        need(self.actor_bc_weight >= 0, "actor_bc_weight", "a float >= 0")
        need(0.0 <= self.actor_bc_floor <= 1.0, "actor_bc_floor", "a float in [0, 1]")
        need(
            self.actor_pull_target in ACTOR_PULL_TARGETS, "actor_pull_target", f"one of {ACTOR_PULL_TARGETS}"
        )
        need(self.critic_target in ("own", "ensemble_min"), "critic_target", "'own' or 'ensemble_min'")
        need(self.value_floor in VALUE_FLOORS, "value_floor", f"one of {VALUE_FLOORS}")
        need(self.reward_input in REWARD_INPUTS, "reward_input", f"one of {REWARD_INPUTS}")
        need(
            self.actor_objective in ("own_critic", "ensemble_rank"),
            "actor_objective",
            "'own_critic' or 'ensemble_rank'",
        )
        need(0.0 <= self.momentum < 1.0, "momentum", "a float in [0, 1)")
        need(0.0 < self.policy_fraction < 1.0, "policy_fraction", "a float in (0, 1)")
        need(self.actor_std >= 0.0, "actor_std", "a float >= 0")
        need(self.bc_noise_std is None or self.bc_noise_std >= 0.0, "bc_noise_std", "None or a float >= 0")
        need(self.exploration_std >= 0.0, "exploration_std", "a float >= 0")
        need(self.exploration in EXPLORATION_MODES, "exploration", f"one of {EXPLORATION_MODES}")
        need(self.agency_draw in AGENCY_DRAWS, "agency_draw", f"one of {AGENCY_DRAWS}")
        need(self.target_update_every >= 1, "target_update_every", "an int >= 1")
        need(0.0 < self.target_tau <= 1.0, "target_tau", "a float in (0, 1]")
        need(self.seed_steps >= 0, "seed_steps", "an int >= 0")
        need(self.agency_ramp_steps >= 1, "agency_ramp_steps", "an int >= 1")
        need(0.0 <= self.agency_gate_step <= 1.0, "agency_gate_step", "a float in [0, 1] (0 = no gate)")
        need(self.agency_gate_tolerance >= 0.0, "agency_gate_tolerance", "a float >= 0 (standard errors)")
        need(self.agency_gate_rule in AGENCY_GATE_RULES, "agency_gate_rule", f"one of {AGENCY_GATE_RULES}")
        need(
            self.agency_gate_rule == "best" or not self.agency_gate_probe,
            "agency_gate_probe",
            "False with agency_gate_rule='branches' (it evaluates alpha 0 and 1, not a probe alpha)",
        )
        need(
            not self.agency_gate_probe or self.agency_gate_step > 0,
            "agency_gate_probe",
            "False unless agency_gate_step > 0 (a probe needs a gate)",
        )
        need(
            self.agency_gate_step == 0.0 or self.eval_agency_alpha is None,
            "eval_agency_alpha",
            "None when agency_gate_step > 0 (the gate's evaluations must run at the gated alpha)",
        )
        need(self.horizon_ramp_steps >= 1, "horizon_ramp_steps", "an int >= 1")
        need(self.max_conv_layers >= 2, "max_conv_layers", "an int >= 2")
        need(
            self.eval_agency_alpha is None or 0.0 <= self.eval_agency_alpha <= 1.0,
            "eval_agency_alpha",
            "None or a float in [0, 1]",
        )
        need(
            self.random_shift_pad is None or self.random_shift_pad >= 0,
            "random_shift_pad",
            "None or an int >= 0",
        )
        if self.sampling == "policy":
            need(
                self.num_samples % self.num_learned == 0,
                "num_samples",
                f"a multiple of the number of learned actors (ensemble_size - 1 = {self.num_learned}) "
                "so that policy-centred samples split evenly",
            )
        else:
            need(
                self.num_prior_samples >= 1 and self.num_policy_samples >= 1,
                "policy_fraction",
                "a fraction leaving at least one prior and one policy sample",
            )

    # --- derived sizes -------------------------------------------------------------------------
    @property
    def num_learned(self) -> int:
        return self.ensemble_size - 1

    @property
    def num_policy_samples(self) -> int:
        """Policy-guided trajectories of the gaussian (v1) sampler."""
        return self.num_samples - self.num_prior_samples

    @property
    def num_prior_samples(self) -> int:
        return int(round((1.0 - self.policy_fraction) * self.num_samples))

    # --- features ------------------------------------------------------------------------------
    @property
    def camera_names(self) -> list[str]:
        """RGB cameras used by the encoder (depth images are attached to their camera)."""
        all_images = [camera_name(k) for k in self.image_features]
        rgb = [c for c in all_images if not (self.depth_suffix and c.endswith(self.depth_suffix))]
        return [camera_name(c) for c in self.cameras] if self.cameras is not None else rgb

    def camera_feature_key(self, camera: str) -> str:
        """The feature key of a camera: `observation.images.<camera>`, or LeRobot's single-camera
        `observation.image` (and `observation.image_depth`) for the camera `image`."""
        key = f"{OBS_IMAGES}.{camera}"
        features = self.input_features or {}
        single = OBS_IMAGE + camera.removeprefix(SINGLE_CAMERA)
        if key not in features and camera.startswith(SINGLE_CAMERA) and single in features:
            return single
        return key

    def camera_keys(self, camera: str) -> list[str]:
        """Feature keys fused into one camera's stack: the RGB image, then its depth if present."""
        keys = [self.camera_feature_key(camera)]
        depth = self.camera_feature_key(f"{camera}{self.depth_suffix}")
        if self.depth_suffix and depth in self.input_features:
            keys.append(depth)
        return keys

    @property
    def used_image_keys(self) -> list[str]:
        return [k for cam in self.camera_names for k in self.camera_keys(cam)]

    @property
    def state_keys(self) -> list[str]:
        return [k for k in (OBS_STATE, OBS_ENV_STATE) if k in self.input_features]

    def validate_features(self) -> None:
        """Check that the dataset/env features give everything the model needs (clear errors)."""
        features = self.input_features or {}
        if not self.state_keys:
            # The encoder fuses a state vector into every latent: proprioception, or at least
            # LeRobot's privileged `observation.environment_state` (the state mode).
            raise ValueError(
                f"input_features: MoDem-V2 needs a state vector, '{OBS_STATE}' (proprioception) and/or "
                f"'{OBS_ENV_STATE}'; the dataset/env provides {sorted(features)}. Rename the state "
                "feature to one of them (lerobot-train --rename_map)"
            )
        if not self.output_features or ACTION not in self.output_features:
            raise ValueError(
                f"output_features: MoDem-V2 needs an '{ACTION}' feature; got {sorted(self.output_features or {})}"
            )
        if len(self.output_features[ACTION].shape) != 1:
            raise ValueError(
                f"output_features['{ACTION}']: expected a 1-D action, got shape {self.output_features[ACTION].shape}"
            )
        images = {k: f for k, f in features.items() if f.type is FeatureType.VISUAL}
        if not images:
            if self.cameras:
                raise ValueError(
                    f"cameras: {list(self.cameras)} requested, but the dataset/env has no image feature "
                    f"({sorted(features)}); drop --policy.cameras to train on the state alone"
                )
            return  # state mode: the encoder is the state MLP alone
        available = [camera_name(k) for k in images]
        for cam in self.camera_names:
            if self.camera_feature_key(cam) not in images:
                raise ValueError(
                    f"cameras: {cam!r} is not an image feature of the dataset/env; available: {available}"
                )
        if not self.camera_names:
            raise ValueError(f"cameras: no camera selected; available: {available}")
        sizes = {}
        for cam in self.camera_names:
            for index, key in enumerate(self.camera_keys(cam)):
                shape = tuple(images[key].shape)
                if len(shape) != 3:
                    raise ValueError(
                        f"input_features['{key}']: expected a (C, H, W) image, got shape {shape}"
                    )
                sizes[key] = shape[1:]
                expected_c = 3 if index == 0 else 1  # the RGB image, then its depth
                if shape[0] != expected_c:
                    raise ValueError(
                        f"input_features['{key}']: expected {expected_c} channels, got shape {shape}"
                    )
        if len(set(sizes.values())) != 1:
            raise ValueError(
                "input_features: all camera images must have the same height and width (one conv geometry); "
                f"got {sizes}. Resize or crop the cameras to one size."
            )
        (h, w) = next(iter(sizes.values()))
        if h < 16 or w < 16:
            raise ValueError(f"input_features: images must be at least 16x16 pixels, got {h}x{w}")

    @property
    def agency_gated(self) -> bool:
        """Whether alpha is success-gated: `agency_gate_step` > 0 with agency transfer (without
        it alpha is 1 from the first online step, with nothing to gate)."""
        return self.agency_gate_step > 0 and bool(self.agency_transfer)

    @property
    def uses_images(self) -> bool:
        """False in state mode (no camera among the inputs)."""
        return bool(self.used_image_keys)

    @property
    def image_size(self) -> tuple[int, int]:
        if not self.uses_images:
            raise ValueError("image_size: this config has no camera input (state mode)")
        shape = self.input_features[self.used_image_keys[0]].shape
        return int(shape[1]), int(shape[2])

    # --- LeRobot hooks -------------------------------------------------------------------------
    def get_optimizer_preset(self) -> AdamConfig:
        return AdamConfig(lr=self.optimizer_lr, grad_clip_norm=self.grad_clip_norm)

    def get_scheduler_preset(self) -> None:
        return None

    @property
    def observation_delta_indices(self) -> list[int]:
        # Frames before t feed the frame stack; frames after t feed the H-step model losses.
        last = self.horizon if self.training_objective == "world_model" else 0
        return list(range(-(self.frame_stack - 1), last + 1))

    @property
    def action_delta_indices(self) -> list[int]:
        return list(range(self.horizon)) if self.training_objective == "world_model" else [0]

    @property
    def reward_delta_indices(self) -> list[int] | None:
        return list(range(self.horizon)) if self.training_objective == "world_model" else None

    def preset_flags(self) -> dict[str, object]:
        """The values of the preset-controlled flags (for logs and tests)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name in PRESET_FLAGS}
