"""The online MoDem-V2 loop: BC -> seeding -> initial model fit -> online interaction.

`train(cfg)` builds the run (`build_run`), trains BC (phase 1) and then loops over episodes:
collect one (`collect_episode`), store it, train on it (`train_after_episode`), log, evaluate and
checkpoint. Phases (paper):
1. BC pretraining of the BC encoder + actor on the demos (skipped with --policy.path=<BC ckpt>);
   with --bc_draws=M, M BC policies from other seeds (online/bc_draws.py).
2. Seeding: `seed_steps` env steps with the noisy BC policy (with M draws, each episode's draw by
   Thompson sampling on their successes; the best becomes pi_0 when seeding ends).
3. Initial fit: `initial_fit_updates` model updates on frozen BC features.
4. Online: the planner acts (alpha from the agency schedule); after every episode, `utd_ratio`
   updates per env step of that episode (official: 1) -- never inside the control loop, as on a
   real robot.
Batches mix demos and online data (demo fraction 0.75 -> 0.25), each buffer with its own PER.
The optimisers and the phases' objectives live in the `Learner` (online/learner.py).
"""

from __future__ import annotations

import csv
import json
import logging
import math
import random
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import draccus
import gymnasium as gym
import numpy as np
import torch
from lerobot.configs.types import FeatureType, NormalizationMode
from lerobot.envs.utils import preprocess_observation
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE, REWARD, SUCCESS
from tqdm import tqdm

from lerobot_modem.datasets import (
    BRANCH,
    BRANCH_CODES,
    SAFETY,
    dataset_features,
    observation_images,
    record,
    step_frame,
)
from lerobot_modem.online.bc_draws import BCDraws, bc_state, draw_seed, fresh_bc_state, load_bc_state
from lerobot_modem.online.config import OnlineConfig
from lerobot_modem.online.dataset_sync import EpisodeDatasetWriter, HubSync, lerobot_push
from lerobot_modem.online.demos import load_demo_episodes, open_episode_dataset, read_episodes
from lerobot_modem.online.learner import Learner
from lerobot_modem.online.model_hub import hub_model_push, snapshot_checkpoint
from lerobot_modem.online.replay import Episode, EpisodeReplay
from lerobot_modem.online.sources import EpisodeSource, open_source
from lerobot_modem.online.wandb_logging import finish, log_checkpoint, scalars, wandb_logger
from lerobot_modem.policy import (
    EPISODE_SUCCESS,
    RETURN_TO_GO,
    ModemV2Config,
    ModemV2Policy,
    make_modem_v2_pre_post_processors,
)
from lerobot_modem.policy.schedules import demo_fraction
from lerobot_modem.utils.memory import keep_freed_memory

if TYPE_CHECKING:
    from lerobot.common.wandb_utils import WandBLogger

log = logging.getLogger(__name__)

# Steps an episode must stay solved, counted from its first solved step to its end, for the
# official code's success (its eval counts sum_t sticky_success >= 5); logged beside ours.
OFFICIAL_SUCCESS_STEPS = 5
# Episode seeds: far apart, so a run's training episodes never repeat another run's (seed + 1).
EPISODE_SEED_STRIDE = 7919
# Seeds of the scripted demos a run records itself: their own block, away from episode seeds.
DEMO_SEED_STRIDE = 1000


@dataclass
class RunState:
    """Everything of the run besides weights, optimiser and replay (saved at each checkpoint)."""

    env_step: int = 0
    episodes: int = 0
    updates: int = 0
    phase: str = "bc"  # bc -> seeding -> online (the initial fit happens at the seeding->online edge)
    train_violations: int = 0
    dataset_episodes: int = 0
    checkpoints: int = 0
    evals: list[dict] = field(default_factory=list)


# ---------------------------------------------------------------------------------------------
# data conversion
# ---------------------------------------------------------------------------------------------


def replay_batch(
    arrays: dict[str, np.ndarray], image_keys: list[str], keep_uint8: bool = False
) -> dict[str, torch.Tensor]:
    """Replay window arrays -> a LeRobot-style training batch (images (B, T, C, H, W)).

    Images as LeRobot's loaders give them, float32 in [0, 1], made contiguous in (B, T, C, H, W)
    order as they are converted (one pass: a frame stack is then a window of channels, which
    `layers.window_stacks` takes as a view). With `keep_uint8` (the policy reads the frames
    unnormalised, `uses_raw_frames`) the stored uint8 frames are handed on as a (B, T, C, H, W)
    view of the replay's channels-last arrays, no copy: the policy reads uint8 frames as x / 255,
    and its training crops cut them straight from there (`layers.random_shift_stacks`)."""
    batch = {}
    for k in image_keys:
        frames = torch.from_numpy(arrays[f"image:{k}"]).permute(0, 1, 4, 2, 3)
        if not keep_uint8 or frames.dtype != torch.uint8:
            frames = frames.to(torch.float32, memory_format=torch.contiguous_format).div_(255)
        batch[k] = frames
    batch[OBS_STATE] = torch.from_numpy(arrays["state"])
    if "env_state" in arrays:
        batch[OBS_ENV_STATE] = torch.from_numpy(arrays["env_state"])
    batch[ACTION] = torch.from_numpy(arrays["action"])
    batch[REWARD] = torch.from_numpy(arrays["reward"])
    return batch


def uses_raw_frames(policy: ModemV2Policy) -> bool:
    """The preprocessor passes the images through unnormalised (IDENTITY, the default), so the
    replay's uint8 frames can reach the policy as they are stored."""
    mode = policy.config.normalization_mapping.get(FeatureType.VISUAL.value)
    return mode is NormalizationMode.IDENTITY


def sample_mixed(
    demos: EpisodeReplay, online: EpisodeReplay, batch_size: int, fraction: float, rng: np.random.Generator
) -> tuple[dict[str, np.ndarray], list[tuple[EpisodeReplay, np.ndarray, slice]], np.ndarray, int]:
    """A batch with round(fraction * B) demo windows and the rest online (all demo while the
    online buffer holds no complete window). Each buffer normalises its own IS weights."""
    n_demo = batch_size if online.num_valid == 0 else int(round(fraction * batch_size))
    parts, arrays, weights, start = [], [], [], 0
    for buffer, n in ((demos, n_demo), (online, batch_size - n_demo)):
        if n == 0:
            continue
        a, starts, w = buffer.sample(n, rng)
        parts.append((buffer, starts, slice(start, start + n)))
        arrays.append(a)
        weights.append(w)
        start += n
    merged = {k: np.concatenate([a[k] for a in arrays]) for k in arrays[0]}
    return merged, parts, np.concatenate(weights), n_demo


def policy_observation(obs: dict, preprocessor) -> dict[str, torch.Tensor]:
    batch = preprocess_observation({k: v for k, v in obs.items() if k != "depth"})
    return preprocessor(batch)


def env_action(action: torch.Tensor, postprocessor) -> np.ndarray:
    """The policy's normalised (1, action_dim) action as the env's float32 action."""
    return postprocessor(action)[0].cpu().numpy().astype(np.float32)


def act(policy: ModemV2Policy, obs: dict, preprocessor, postprocessor, explore: bool) -> np.ndarray:
    with torch.no_grad():
        action = policy.select_action(policy_observation(obs, preprocessor), explore=explore)
        return env_action(action, postprocessor)


def official_success(solved: list[bool], min_steps: int = OFFICIAL_SUCCESS_STEPS) -> bool:
    """The official code's episode success: the task was first solved at least `min_steps`
    steps before the end (its eval sums a sticky success flag over the steps, >= 5)."""
    first = next((t for t, s in enumerate(solved) if s), None)
    return first is not None and len(solved) - first >= min_steps


def training_rewards(
    rewards: np.ndarray,
    torque_norms: np.ndarray | None,
    torque_penalty: float,
    violations: np.ndarray | None = None,
    violation_penalty: float = 0.0,
) -> np.ndarray:
    """The rewards the update sees: the task's sparse reward minus c * ||tau|| per step (the
    torque-penalty baseline of the paper's appendix; c = --policy.torque_penalty, 0 = off) and
    minus --policy.violation_penalty per step with a safety violation (0 = off)."""
    rewards = np.asarray(rewards, dtype=np.float32)
    terms = (
        ("torque_penalty", torque_penalty, torque_norms, "joint torques (info['joint_torque_norm']); the "
         "torque-penalty baseline runs on the simulated tasks"),
        ("violation_penalty", violation_penalty, violations, "per-step safety flag (info['safety_violation'])"),
    )  # fmt: skip
    for name, cost, per_step, what in terms:
        if cost == 0.0:
            continue
        if per_step is None:
            raise ValueError(f"policy.{name}: the episode source reports no {what}")
        rewards = rewards - cost * np.asarray(per_step, dtype=np.float32)
    return rewards.astype(np.float32)


# ---------------------------------------------------------------------------------------------
# evaluation
# ---------------------------------------------------------------------------------------------


def apply_episode_rewards(rewards: np.ndarray, rows: dict[str, list], frames: list[dict]) -> float:
    """Store a post-episode check's per-step rewards (robot drop or upright test) in place of
    the zeros the steps returned: in the replay rows and the dataset frames (reward and success
    flag of every step). Returns the episode's return."""
    rewards = np.asarray(rewards, dtype=np.float32)
    if rewards.shape != (len(frames),):
        raise ValueError(f"episode_rewards: expected one per step ({len(frames)}), got shape {rewards.shape}")
    rows["reward"] = [float(r) for r in rewards]
    for frame, r in zip(frames, rewards, strict=True):
        frame[REWARD] = np.array([r], dtype=np.float32)
        frame[SUCCESS] = np.array([bool(r > 0)])
    return float(rewards.sum())


def evaluate(
    env: gym.Env, policy: ModemV2Policy, pre, post, episodes: int, seed: int, explore: bool = False
) -> dict:
    """Deterministic-mode evaluation. Success criterion (ours, documented): the task is solved at
    the episode's last step; the official code's (solved for the last >= 5 steps, first solved
    that early) is logged beside it as `success_rate_official`, so numbers compare with the
    paper's. Safety: violations per episode from the env's monitor.

    `explore`: act as in training instead (exploration noise, a sampled elite; the global RNG),
    to measure what the data-collecting agent achieves (diagnostics: scripts/eval_branches.py)."""
    was_training = policy.training
    policy.eval()
    successes, official, violations, returns = [], [], [], []
    kinds = {"torque": 0, "contact": 0, "velocity": 0}  # steps flagged by each monitor (sim)
    for i in range(episodes):
        obs, info = env.reset(seed=seed + i)
        policy.reset()
        done, ret, solved = False, 0.0, []
        while not done:
            obs, reward, terminated, truncated, info = env.step(act(policy, obs, pre, post, explore=explore))
            ret += reward
            solved.append(bool(info["is_success"]))
            done = terminated or truncated
        if "episode_rewards" in info:  # a post-episode check decided the rewards (and success)
            ret = float(np.sum(info["episode_rewards"]))
            solved = [bool(r > 0) for r in info["episode_rewards"]]
        successes.append(bool(info["is_success"]))
        official.append(official_success(solved))
        violations.append(int(info["safety_episode_violations"]))
        for kind in kinds:
            kinds[kind] += int(info.get(f"safety_episode_{kind}_violations", 0))
        returns.append(ret)
    policy.train(was_training)
    settings = policy.plan_settings(explore=explore)
    return {
        "success_rate": float(np.mean(successes)),
        "success_rate_official": float(np.mean(official)),
        "violations_total": int(np.sum(violations)),
        "violations_per_episode": violations,
        "violations_by_kind": kinds,
        "return_mean": float(np.mean(returns)),
        "mode": "exploring" if explore else "deterministic",
        "alpha": settings.alpha if settings.mode == "plan" else 0.0,
        "planner": settings.mode,
    }


# ---------------------------------------------------------------------------------------------
# logs, plots, checkpoints
# ---------------------------------------------------------------------------------------------


TRAIN_COLUMNS = (
    "env_step", "episode", "phase", "return", "success", "success_official", "violations", "alpha", "horizon",
    "demo_fraction", "model_branch_fraction", "updates", "episode_seconds", "deadline_misses", "loss", "grad_norm",
    "pi_grad_norm", "demo_batch_fraction", "bc_loss", "consistency_loss", "reward_loss", "value_loss", "model_loss",
    "pi_loss", "bc_draw",
)  # fmt: skip


def append_csv(path: Path, row: dict) -> None:
    """One row per training episode; loss columns stay empty in phases without updates."""
    unknown = set(row) - set(TRAIN_COLUMNS)
    if unknown:
        raise KeyError(f"train log: unknown columns {sorted(unknown)}")
    new = not path.exists()
    with path.open("a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=TRAIN_COLUMNS)
        if new:
            writer.writeheader()
        writer.writerow(row)


def plot_run(state: RunState, train_log: Path, out: Path) -> Path:
    """Success rate and cumulative safety violations vs env steps (the paper's figure style)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.8))
    steps = [e["env_step"] for e in state.evals]
    ax1.plot(steps, [e["success_rate"] for e in state.evals], marker="o", color="tab:blue", label="MoDem-V2")
    ax1.set(
        xlabel="env steps", ylabel="success rate (deterministic eval)", ylim=(-0.05, 1.05), title="Success"
    )
    if train_log.exists():
        with train_log.open() as f:
            rows = list(csv.DictReader(f))
        ax2.plot(
            [int(r["env_step"]) for r in rows],
            np.cumsum([int(r["violations"]) for r in rows]),
            color="tab:red",
        )
    ax2.set(xlabel="env steps", ylabel="cumulative safety violations", title="Safety (training episodes)")
    ax2.set_ylim(bottom=0)  # counts: a flat zero line must read as zero, not float mid-axis
    ax2.set_xlim(left=0)
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def save_checkpoint(
    cfg: OnlineConfig,
    policy,
    pre,
    post,
    learner: Learner,
    state: RunState,
    demos: EpisodeReplay,
    online: EpisodeReplay,
    rng: np.random.Generator,
    draws: BCDraws | None = None,
) -> Path:
    """LeRobot layout: checkpoints/<step>/pretrained_model (loadable by lerobot-eval and
    from_pretrained) + training_state/. Written to a temporary folder, then renamed, so a crash
    mid-save never leaves a half checkpoint behind `last`."""
    root = cfg.output_dir / "checkpoints"
    final = root / f"{state.env_step:09d}"
    tmp = root / f".tmp-{state.env_step:09d}"
    shutil.rmtree(tmp, ignore_errors=True)
    model_dir, state_dir = tmp / "pretrained_model", tmp / "training_state"
    policy.save_pretrained(model_dir)
    pre.save_pretrained(model_dir)
    post.save_pretrained(model_dir)
    state_dir.mkdir(parents=True)
    torch.save(learner.state_dict(), state_dir / "optimizer.pt")
    (state_dir / "run_state.json").write_text(json.dumps(state.__dict__, indent=1))
    torch.save(
        {"torch": torch.get_rng_state(), "replay": rng.bit_generator.state, "python": random.getstate()},
        state_dir / "rng.pt",
    )
    np.savez(state_dir / "replay_online.npz", **online.state_dict())
    np.savez(state_dir / "replay_demos.npz", **demos.state_dict())
    if draws is not None:
        torch.save(draws.state_dict(), state_dir / "bc_draws.pt")
    shutil.rmtree(final, ignore_errors=True)
    tmp.rename(final)
    last = root / "last"
    if last.is_symlink() or last.exists():
        last.unlink()
    last.symlink_to(final.name)
    return final


def run_config_json(cfg: OnlineConfig) -> dict:
    encoded = draccus.encode(cfg)
    encoded.pop("resume", None)
    encoded.pop("total_steps", None)  # a resumed run may be extended
    for logging_only in ("wandb", "job_name"):  # logging may be turned on for a resumed run
        encoded.pop(logging_only, None)
    return json.loads(json.dumps(encoded, default=str))


# ---------------------------------------------------------------------------------------------
# the run
# ---------------------------------------------------------------------------------------------


@dataclass
class Run:
    """What a run holds while it trains (built once by `build_run`)."""

    cfg: OnlineConfig
    source: EpisodeSource
    policy: ModemV2Policy
    pre: object
    post: object
    learner: Learner
    demos: EpisodeReplay
    online: EpisodeReplay
    writer: EpisodeDatasetWriter
    sync: HubSync | None
    state: RunState
    rng: np.random.Generator
    image_keys: list[str]
    wandb: WandBLogger | None = None
    model_sync: HubSync | None = None
    """Pushes checkpoints to the model repo (--checkpoints.push_to_hub)."""
    draws: BCDraws | None = None
    """The BC draws of --bc_draws > 1 (trained in phase 1, chosen among while seeding)."""

    @property
    def train_log(self) -> Path:
        return self.cfg.output_dir / "train_log.csv"

    @property
    def eval_log(self) -> Path:
        return self.cfg.output_dir / "eval_log.json"

    @property
    def last_checkpoint(self) -> Path:
        return self.cfg.output_dir / "checkpoints" / "last"


@dataclass
class CollectedEpisode:
    """One training episode as it happened: replay rows, dataset rows and what gets logged."""

    episode: Episode
    """Replay rows; `reward` is what the update sees (with the torque penalty, if any)."""
    frames: list[dict]
    """Dataset rows (LeRobot's add_frame format), with the same rewards as the replay."""
    task_return: float
    """Sum of the task's sparse reward (no penalty term)."""
    success: bool
    success_official: bool
    violations: int
    deadline_misses: int
    model_branch_fraction: float
    seconds: float
    bc_draw: int | None = None
    """The BC draw that acted (--bc_draws > 1, seeding), else None."""


# A start that failed before its first episode (a bad path, a missing feature) leaves at most
# these in the output folder: a fresh start then removes them instead of refusing the folder, and
# keeps the scripted-expert demos it may have recorded (they are reused). Anything else (a
# train log, checkpoints, the online dataset) means the run started: --resume=true or a new folder.
FAILED_START_LEFTOVERS = ("run_config.json", "replay", ".hub_staging", ".hub_staging_model", "wandb")
REUSED_AFTER_A_FAILED_START = ("demos",)


def train(cfg: OnlineConfig) -> dict:
    cfg.validate()
    keep_freed_memory()  # every update's allocations reuse the last one's pages (utils.memory)
    out = cfg.output_dir
    last = out / "checkpoints" / "last"
    if out.exists() and not cfg.resume and any(out.iterdir()):
        known = FAILED_START_LEFTOVERS + REUSED_AFTER_A_FAILED_START
        if any(p.name not in known for p in out.iterdir()):
            raise FileExistsError(
                f"output_dir {out} exists; pass --resume=true to continue that run, or a new folder"
            )
        for name in FAILED_START_LEFTOVERS:  # a start that failed before its first episode
            path = out / name
            if path.is_dir():
                shutil.rmtree(path)
            elif path.exists():
                path.unlink()
    if cfg.resume and not cfg.replay.on_disk:
        raise ValueError(
            "resume: needs --replay.on_disk=true (an in-memory replay does not survive the stop)"
        )
    if cfg.resume and not last.exists():
        raise FileNotFoundError(f"resume: no checkpoint under {out / 'checkpoints'}")
    out.mkdir(parents=True, exist_ok=True)
    config_file, config_json = out / "run_config.json", run_config_json(cfg)
    if cfg.resume:
        saved = json.loads(config_file.read_text())
        if saved != config_json:
            diff = sorted(k for k in set(saved) | set(config_json) if saved.get(k) != config_json.get(k))
            raise ValueError(
                f"resume: {out} was run with another config (differs in {diff}); use a new output_dir"
            )
    else:
        config_file.write_text(json.dumps(config_json, indent=1))

    random.seed(cfg.seed)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)

    source = open_source(cfg)  # a robot is created here but connected only after every check below
    try:
        run = build_run(cfg, source, rng)
        run.wandb = wandb_logger(cfg, config_json)
        return run_training(run)
    except BaseException as error:
        if source.is_robot and source.robot.is_connected:
            log.error(
                "stopping the robot: %s: %s. Episodes finished so far are in the online dataset; "
                "continue with --resume=true once the cause is fixed",
                type(error).__name__,
                error,
            )
        raise
    finally:
        source.close()  # a robot always stops (disconnect stops its motion), also on an error
        if cfg.wandb.enable:
            finish()


def run_training(run: Run) -> dict:
    """Phase 1 (or the resume), then one iteration per episode until `total_steps`."""
    cfg, policy = run.cfg, run.policy
    if cfg.resume:
        resume(run)
    else:
        train_bc(run)
    state = run.state
    run.source.start()  # the robot connects only now, after every check and the (long) BC phase
    if not cfg.resume:
        record_eval(run)
    progress = tqdm(total=cfg.total_steps, initial=state.env_step, desc="env steps")
    next_save = (state.env_step // cfg.save_freq + 1) * cfg.save_freq
    next_eval = (state.env_step // cfg.eval.freq + 1) * cfg.eval.freq
    while state.env_step < cfg.total_steps:
        policy.set_env_step(state.env_step)  # alpha/horizon fixed within an episode (official)
        choosing = run.draws is not None and state.phase == "seeding"
        if choosing:
            run.draws.start_episode(policy.model, run.rng)
        collected = collect_episode(run)
        if choosing:
            collected.bc_draw = run.draws.acting
            run.draws.record(collected.success, collected.task_return)
        store_episode(run, collected)
        progress.update(len(collected.episode))
        phase = state.phase
        infos = train_after_episode(run, len(collected.episode))
        log_episode(run, collected, infos)
        finished = state.env_step >= cfg.total_steps
        fitted = phase == "seeding" and state.phase == "online"  # (the agent before any online update)
        policy.set_env_step(state.env_step)
        if state.env_step >= next_eval or finished:
            record_eval(run)
            next_eval += cfg.eval.freq
        if state.env_step >= next_save or finished or fitted:
            checkpoint = save_checkpoint(
                cfg, policy, run.pre, run.post, run.learner, state, run.demos, run.online, run.rng, run.draws
            )
            log_checkpoint(run.wandb, cfg, checkpoint)
            state.checkpoints += 1
            if run.model_sync is not None:
                run.model_sync.written(state.checkpoints)
            next_save = (state.env_step // cfg.save_freq + 1) * cfg.save_freq
    progress.close()
    if run.sync is not None:
        if not run.sync.flush(state.dataset_episodes, timeout=120):
            log.warning(
                "the final hub push did not finish; the dataset is complete on disk at %s", run.writer.root
            )
        run.sync.close()
    if run.model_sync is not None:
        if not run.model_sync.flush(state.checkpoints, timeout=cfg.checkpoints.final_push_timeout_s):
            log.warning(
                "the final push of the policy did not finish; it is on disk at %s", run.last_checkpoint
            )
        run.model_sync.close()
    plot = plot_run(state, run.train_log, cfg.output_dir / "plots" / "success_and_safety.png")
    return {
        "state": state,
        "plot": plot,
        "policy": policy,
        "dataset": run.writer.root,
        "hub_sync": run.sync,
        "model_sync": run.model_sync,
    }


def build_run(cfg: OnlineConfig, source: EpisodeSource, rng: np.random.Generator) -> Run:
    """Check the policy, demos and features against the source; build policy, processors,
    learner, replays and the online dataset writer. Nothing moves a robot here."""
    out = cfg.output_dir
    env_features = source.features
    pcfg: ModemV2Config = cfg.policy
    pcfg.device = "cpu" if pcfg.device is None else pcfg.device
    expected_action = env_features[ACTION].shape[0]
    if not pcfg.input_features:
        pcfg.output_features = {k: f for k, f in env_features.items() if k == ACTION}
        pcfg.input_features = {k: f for k, f in env_features.items() if k != ACTION}
    if pcfg.output_features[ACTION].shape[0] != expected_action:
        raise ValueError(
            f"policy action size {pcfg.output_features[ACTION].shape[0]} != env action size {expected_action} "
            f"({source.name}); the checkpoint was trained for another task"
        )
    pcfg.validate_features()
    image_keys = pcfg.used_image_keys
    missing = [k for k in [*image_keys, *pcfg.state_keys] if k not in env_features]
    if missing:
        raise ValueError(f"{source.name}: no observation {missing}; it provides {sorted(env_features)}")

    demo_episodes, stats = _demos(cfg, source, image_keys)
    if cfg.resume:
        policy = ModemV2Policy.from_pretrained(out / "checkpoints" / "last" / "pretrained_model")
    elif pcfg.pretrained_path is not None:
        policy = ModemV2Policy.from_pretrained(pcfg.pretrained_path, config=pcfg)
    else:
        policy = ModemV2Policy(pcfg, dataset_stats=stats)
    pre, post = make_modem_v2_pre_post_processors(policy.config, dataset_stats=stats)

    first = demo_episodes[0]
    shapes = {k: first.images[k].shape[1:] for k in image_keys}
    state_dim, action_dim = first.state.shape[1], first.action.shape[1]
    env_state_dim = 0 if first.env_state is None else first.env_state.shape[1]
    capacity = cfg.replay.capacity or cfg.total_steps
    demo_rows = sum(map(len, demo_episodes))
    replay_args = dict(
        horizon=pcfg.horizon,
        frame_stack=pcfg.frame_stack,
        alpha=cfg.replay.per_alpha,
        beta=cfg.replay.per_beta,
        env_state_dim=env_state_dim,
        bc_feature_shape=bc_feature_cache_shape(cfg, policy, capacity + demo_rows),
        discount=pcfg.discount,
    )
    demos = EpisodeReplay(shapes, state_dim, action_dim, demo_rows, **replay_args)
    for episode in demo_episodes:
        demos.add_episode(episode)
    online = EpisodeReplay(
        shapes,
        state_dim,
        action_dim,
        capacity,
        directory=out / "replay" if cfg.replay.on_disk else None,
        **replay_args,
    )
    dataset_repo = cfg.dataset.repo_id or f"local/{source.name}_online"
    writer = EpisodeDatasetWriter(
        Path(cfg.dataset.root) if cfg.dataset.root else out / "online_dataset",
        dataset_repo,
        dataset_features(shapes, state_dim, action_dim, env_state_dim=env_state_dim),
        source.fps,
        robot_type=source.robot_type,
    )
    sync = None
    if cfg.dataset.push_to_hub:
        push = lerobot_push(dataset_repo, cfg.dataset.private)
        sync = HubSync.for_dataset(writer, cfg.dataset.push_every, push, out / ".hub_staging")
    needs_bc = not cfg.resume and pcfg.pretrained_path is None
    learner = Learner(policy, phase="bc" if needs_bc else "initial_fit")
    hub = cfg.checkpoints
    model_sync = None
    if hub.push_to_hub:
        model_sync = HubSync(
            lambda: snapshot_checkpoint(out, out / ".hub_staging_model", hub.repo_id),
            hub.push_every,
            hub_model_push(hub.repo_id, hub.private),
            what="checkpoints",
        )
    return Run(
        cfg, source, policy, pre, post, learner, demos, online, writer, sync, RunState(), rng, image_keys,
        model_sync=model_sync,
    )  # fmt: skip


def _demos(cfg: OnlineConfig, source: EpisodeSource, image_keys: list[str]) -> tuple[list[Episode], dict]:
    """The run's demos: the given dataset, or (sim, no --demos.repo_id) scripted-expert ones
    recorded once into the output folder."""
    if cfg.demos.repo_id is None:
        from lerobot_modem.envs.experts import make_expert

        demo_root = cfg.output_dir / "demos"
        cfg.demos.repo_id, cfg.demos.root = f"local/{source.name}_demos", str(demo_root)
        if not (demo_root / "meta" / "info.json").exists():  # (robot runs are refused without demos)
            shutil.rmtree(demo_root, ignore_errors=True)
            env = source.env
            record(
                env, make_expert(source.task), demo_root, cfg.demos.repo_id, image_keys, cfg.demos.num_episodes,
                seed=cfg.seed * DEMO_SEED_STRIDE, fps=source.fps, task_description=env.unwrapped.task_description,
            )  # fmt: skip
    episodes, stats = load_demo_episodes(
        cfg.demos.repo_id, cfg.demos.root, image_keys, cfg.demos.num_episodes
    )
    features = source.features
    first = episodes[0]
    dims = {OBS_STATE: first.state.shape[1], ACTION: first.action.shape[1]}
    if first.env_state is not None:
        dims[OBS_ENV_STATE] = first.env_state.shape[1]
    for key, dim in dims.items():
        if key in features and dim != features[key].shape[0]:
            raise ValueError(
                f"demos {cfg.demos.repo_id}: {key} has {dim} values but {source.name} has "
                f"{features[key].shape[0]}; the demos were recorded for another task or robot"
            )
    if OBS_ENV_STATE in cfg.policy.state_keys and first.env_state is None:
        raise ValueError(
            f"demos {cfg.demos.repo_id}: no '{OBS_ENV_STATE}', which the policy reads ({source.name} "
            "gives it); record the demos with the same --env.obs_type"
        )
    return episodes, stats


# Largest BC feature cache `--replay.bc_feature_cache=auto` keeps (demo + online rows).
BC_FEATURE_CACHE_AUTO_BYTES = 4 << 30


def bc_feature_cache_shape(
    cfg: OnlineConfig, policy: ModemV2Policy, rows: int
) -> tuple[int, int, int] | None:
    """(cams, shifts, latent) of the replay's BC feature cache, or None to run the BC encoder
    at every update instead. The cache stores, per row, the frozen BC encoder's camera parts
    under each of the (2 pad + 1)^2 shifts the augmentation can draw: the BC critic's latents
    at an update are then exactly those of its random-shifted frames, for the conv stack under
    S shifts per stored row (`layers.conv_all_shifts`: at 64 px about 9 frame stacks' FLOPs for
    the 49 shifts) instead of H + 1 stacks per sampled window at every update (384 per env
    step at UTD 1, batch 64). `auto` keeps it within 4 GiB."""
    mode = cfg.replay.bc_feature_cache
    if mode == "off" or not policy.config.uses_images:
        return None
    shape = policy.bc_feature_shape()
    size = rows * int(np.prod(shape)) * 4
    if mode == "auto" and size > BC_FEATURE_CACHE_AUTO_BYTES:
        log.info("BC feature cache off: %.1f GiB for %d rows (auto keeps <= 4 GiB)", size / 2**30, rows)
        return None
    return shape


def fill_bc_features(run: Run, replay: EpisodeReplay, start: int, stop: int, chunk: int = 64) -> None:
    """Cache the frozen BC encoder's camera parts of rows [start, stop) (no-op without a cache)."""
    if replay.bc_features is None:
        return
    for first in range(start, stop, chunk):
        rows = np.arange(first, min(first + chunk, stop))
        stack = replay.frame_stack_rows(rows)
        arrays = {f"image:{k}": np.asarray(v[stack]) for k, v in replay.images.items()}
        arrays["state"] = np.asarray(replay.state[stack])
        if replay.env_state is not None:
            arrays["env_state"] = np.asarray(replay.env_state[stack])
        arrays["action"] = np.zeros((len(rows), 1, replay.action.shape[1]), np.float32)
        arrays["reward"] = np.zeros((len(rows), 1), np.float32)
        batch = run.pre(replay_batch(arrays, run.image_keys))
        replay.bc_features[rows] = run.policy.bc_camera_features(batch).float().cpu().numpy()


def train_bc(run: Run) -> None:
    """Phase 1 (unless the policy came from a BC checkpoint), then the learned encoder and actors
    start as copies of the BC ones and the learner moves to the initial-fit phase."""
    cfg = run.cfg
    if run.learner.phase == "bc":
        steps = (
            cfg.bc_steps
            if cfg.bc_steps is not None
            else 2 * cfg.demos.num_episodes * run.source.episode_length
        )
        info: dict = {}
        for _ in tqdm(range(steps), desc="BC", leave=False):
            info = update(run, 1.0)
        log.info("BC done: loss %.4f after %d steps", info.get("bc_loss", math.nan), steps)
        if cfg.bc_draws > 1:
            run.draws = train_bc_draws(run, steps)
    run.policy.initialize_learned_from_bc()
    run.learner.set_phase("initial_fit")
    run.state.phase = "seeding"
    fill_bc_features(run, run.demos, 0, len(run.demos))


def train_bc_draws(run: Run, steps: int) -> BCDraws:
    """Draws 1..M-1 of --bc_draws: the BC policy trained again from newly initialised weights,
    with its own seed for the weights, the augmentation and the batches (the global RNG is
    restored after each, so the run goes on as with one draw). Draw 0, the run's own, is loaded
    again at the end: the first evaluation is the run's own BC policy."""
    cfg, model = run.cfg, run.policy.model
    seeds, states = [cfg.seed], [bc_state(model)]
    for index in range(1, cfg.bc_draws):
        seed = draw_seed(cfg.seed, index)
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            load_bc_state(model, fresh_bc_state(run.policy.config))
            learner, rng = Learner(run.policy, phase="bc"), np.random.default_rng(seed)
            info: dict = {}
            for _ in tqdm(range(steps), desc=f"BC draw {index}", leave=False):
                info = bc_update(run, learner, rng)
        log.info("BC draw %d (seed %d): loss %.4f", index, seed, info.get("bc_loss", math.nan))
        seeds.append(seed)
        states.append(bc_state(model))
    load_bc_state(model, states[0])
    return BCDraws(seeds=seeds, states=states)


def adopt_chosen_draw(run: Run) -> None:
    """End of seeding with --bc_draws > 1: the draw with the best seeding record becomes pi_0;
    the learned encoder and actors start from it, the replays' BC features are its encoder's, and
    a gated alpha's bar is its success (the bar the first evaluation set was draw 0's)."""
    draws, policy = run.draws, run.policy
    chosen = draws.choose(policy.model)
    policy.initialize_learned_from_bc()
    fill_bc_features(run, run.demos, 0, len(run.demos))
    fill_bc_features(run, run.online, 0, len(run.online))
    record = draws.summary()
    if policy.agency_gated:
        policy.restart_agency_gate()
        if policy.config.agency_gate_rule == "best":  # ('branches' compares branches, no bar to set)
            record["gate"] = gate_evaluation(run)
    (run.cfg.output_dir / "bc_draws.json").write_text(json.dumps(record, indent=1))
    log.info(
        "pi_0: BC draw %d (seed %d): %d of %d seeding episodes succeeded (draws: %s of %s)",
        chosen, draws.seeds[chosen], draws.successes[chosen], draws.episodes[chosen],
        draws.successes, draws.episodes,
    )  # fmt: skip


def resume(run: Run) -> None:
    """Restore run state, replays, optimisers and RNGs from `checkpoints/last`; episodes that
    reached the online dataset after that checkpoint are real interaction and go back into the
    replay and the step count."""
    cfg, last = run.cfg, run.last_checkpoint
    training_state = last / "training_state"
    run.state = state = RunState(**json.loads((training_state / "run_state.json").read_text()))
    run.online.load_state_dict(dict(np.load(training_state / "replay_online.npz")))
    run.demos.load_state_dict(dict(np.load(training_state / "replay_demos.npz")))
    fill_bc_features(run, run.demos, 0, len(run.demos))
    run.learner.load_state_dict(torch.load(training_state / "optimizer.pt", weights_only=False))
    if cfg.bc_draws > 1:
        draws_file = training_state / "bc_draws.pt"
        if not draws_file.exists():
            raise FileNotFoundError(f"resume: --bc_draws={cfg.bc_draws} but {draws_file} is missing")
        run.draws = BCDraws.from_state_dict(torch.load(draws_file, weights_only=False))
    rng_state = torch.load(training_state / "rng.pt", weights_only=False)
    torch.set_rng_state(rng_state["torch"])
    run.rng.bit_generator.state = rng_state["replay"]
    random.setstate(rng_state["python"])
    writer = run.writer
    on_disk = (
        json.loads((writer.root / "meta" / "info.json").read_text())["total_episodes"] if writer.exists else 0
    )
    if on_disk > state.dataset_episodes:
        # one read of the written episodes: their frames for the replay, their flags for the log
        dataset = open_episode_dataset(writer.repo_id, writer.root, run.image_keys)
        extra = read_episodes(
            dataset, run.image_keys, on_disk - state.dataset_episodes, state.dataset_episodes
        )
        summaries = recovered_summaries(dataset.hf_dataset.with_format(None), state.dataset_episodes, on_disk)
        logged = logged_steps(run.train_log)
        for episode, summary in zip(extra, summaries, strict=True):
            run.online.add_episode(episode)
            fill_bc_features(run, run.online, len(run.online) - len(episode), len(run.online))
            start = state.env_step
            state.env_step += len(episode)
            state.episodes += 1
            state.train_violations += summary["violations"]
            if state.env_step not in logged:  # killed between its dataset write and its log row
                log_recovered_episode(run, start, summary)
        state.dataset_episodes = on_disk
    log.info("resumed %s at env step %d (%d episodes)", cfg.output_dir, state.env_step, state.episodes)


def recovered_summaries(dataset_rows, first: int, stop: int) -> list[dict]:
    """What the train log records of online-dataset episodes first .. stop-1, from their rows
    (the dataset's `hf_dataset` without a format): the task's return (its sparse reward is the
    success flag), success (ours and official), safety violations and the model branch's share
    of the steps."""
    columns = {name: np.asarray(dataset_rows[name]) for name in ("episode_index", SUCCESS, SAFETY, BRANCH)}
    out = []
    for index in range(first, stop):
        rows = columns["episode_index"] == index
        solved = [bool(np.ravel(s)[0]) for s in columns[SUCCESS][rows]]
        out.append(
            {
                "return": float(sum(solved)),
                "success": solved[-1],
                "success_official": official_success(solved),
                "violations": int(sum(bool(np.ravel(v)[0]) for v in columns[SAFETY][rows])),
                "model_branch_fraction": round(
                    float(np.mean([np.ravel(b)[0] == BRANCH_CODES["model"] for b in columns[BRANCH][rows]])),
                    3,
                ),
            }
        )
    return out


def logged_steps(train_log: Path) -> set[int]:
    if not train_log.exists():
        return set()
    with train_log.open() as f:
        return {int(row["env_step"]) for row in csv.DictReader(f)}


def log_recovered_episode(run: Run, start: int, summary: dict) -> None:
    """The train-log row of an episode recovered from the online dataset on resume (no losses:
    its updates were lost with the process), so curves and violation counts skip nothing."""
    state, policy = run.state, run.policy
    policy.set_env_step(start)  # alpha and horizon as they were for the episode
    settings = policy.plan_settings(explore=True)
    row = {
        "env_step": state.env_step,
        "episode": state.episodes,
        "phase": "seeding" if start < policy.config.seed_steps else "online",
        **summary,
        "alpha": settings.alpha,
        "horizon": settings.horizon,
        "updates": state.updates,
    }
    append_csv(run.train_log, row)
    log.info(
        "logged episode %d recovered from the online dataset (env step %d)", state.episodes, state.env_step
    )


def collect_episode(run: Run) -> CollectedEpisode:
    """One exploring episode on the training env (nothing is stored or trained here)."""
    cfg, policy, keys = run.cfg, run.policy, run.image_keys
    env = run.source.env
    obs, info = env.reset(seed=cfg.seed + EPISODE_SEED_STRIDE * (run.state.episodes + 1))
    policy.reset()
    rows: dict[str, list] = {
        "state": [],
        "env_state": [],
        "action": [],
        "reward": [],
        "torque": [],
        "violation": [],
        **{k: [] for k in keys},
    }
    frames, solved, branches = [], [], []
    task = env.unwrapped.task_description
    done, t0 = False, time.perf_counter()
    while not done:
        action = act(policy, obs, run.pre, run.post, explore=True)
        branches.append(policy.last_plan_info.branch())
        next_obs, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        images = observation_images(obs, keys)
        for key, frame in images.items():
            rows[key].append(frame)
        env_state = obs.get("environment_state")
        frames.append(
            step_frame(
                images, obs["agent_pos"], action, reward, done, info, branches[-1], task, env_state=env_state
            )
        )
        rows["state"].append(obs["agent_pos"])
        rows["env_state"].append(env_state)
        rows["action"].append(action)
        rows["reward"].append(reward)
        rows["torque"].append(info.get("joint_torque_norm"))
        rows["violation"].append(info.get("safety_violation"))
        solved.append(bool(info["is_success"]))
        obs = next_obs
    task_return = float(np.sum(rows["reward"]))
    if "episode_rewards" in info:  # a post-episode check decided the rewards (and success)
        task_return = apply_episode_rewards(info["episode_rewards"], rows, frames)
        solved = [r > 0 for r in rows["reward"]]
    # a source that does not report a per-step quantity (None) cannot be charged for it
    torques, flags = (None if None in rows[key] else np.asarray(rows[key]) for key in ("torque", "violation"))
    penalties = run.policy.config
    rewards = training_rewards(
        np.asarray(rows["reward"]), torques, penalties.torque_penalty, flags, penalties.violation_penalty
    )
    for frame, r in zip(frames, rewards, strict=True):
        frame[REWARD] = np.array([r], dtype=np.float32)
    episode = Episode(
        images={k: np.stack(rows[k]) for k in keys},
        state=np.stack(rows["state"]).astype(np.float32),
        action=np.stack(rows["action"]),
        reward=rewards,
        env_state=None if rows["env_state"][0] is None else np.stack(rows["env_state"]).astype(np.float32),
        success=bool(info["is_success"]),
    )
    return CollectedEpisode(
        episode=episode,
        frames=frames,
        task_return=task_return,
        success=bool(info["is_success"]),
        success_official=official_success(solved),
        violations=int(info["safety_episode_violations"]),
        # control steps that overran the robot's period (RobotTaskEnv); a simulated task has none
        deadline_misses=int(info.get("episode_deadline_misses", 0)),
        model_branch_fraction=float(np.mean([b == "model" for b in branches])),
        seconds=time.perf_counter() - t0,
    )


def store_episode(run: Run, collected: CollectedEpisode) -> None:
    """Into the replay (episodes too short for one training window only into the dataset) and
    the online dataset; the step and violation counts follow."""
    state, length = run.state, len(collected.episode)
    if length > run.policy.config.horizon:
        run.online.add_episode(collected.episode)
        fill_bc_features(run, run.online, len(run.online) - length, len(run.online))
    state.dataset_episodes = run.writer.write_episode(collected.frames)
    if run.sync is not None:
        run.sync.written(state.dataset_episodes)
    state.env_step += length
    state.episodes += 1
    state.train_violations += collected.violations
    if collected.deadline_misses:
        log.warning(
            "episode %d: %d of %d control steps missed their deadline",
            state.episodes,
            collected.deadline_misses,
            length,
        )


def train_after_episode(run: Run, length: int) -> dict:
    """Seeding: nothing, until the step count reaches seed_steps, then the initial fit on frozen
    BC features and the switch to online training. Online: `utd_ratio` x `length` updates."""
    state, learner, pcfg = run.state, run.learner, run.policy.config
    fraction = current_demo_fraction(run)
    infos: dict = {}
    if state.phase == "seeding" and state.env_step >= pcfg.seed_steps:
        fit_updates = run.cfg.initial_fit_updates
        fit_updates = pcfg.seed_steps if fit_updates is None else fit_updates
        if run.draws is not None:
            adopt_chosen_draw(run)
        for _ in tqdm(range(fit_updates), desc="initial fit (frozen BC features)", leave=False):
            infos = update(run, fraction)
        learner.set_phase("online")  # (the model optimiser and its moments carry over)
        state.phase = "online"
    elif state.phase == "online":
        for _ in range(run.cfg.utd_ratio * length):
            infos = update(run, fraction)
    return infos


def current_demo_fraction(run: Run) -> float:
    demos = run.cfg.demos
    return demo_fraction(run.state.env_step, demos.fraction_start, demos.fraction_end, demos.fraction_steps)


def update(run: Run, fraction: float) -> dict:
    """One learner step on a batch: every demo observation in BC (no windows, no priorities),
    else demo and online windows mixed by `fraction`, with the new priorities written back."""
    cfg, learner = run.cfg, run.learner
    if learner.phase == "bc":
        return bc_update(run, learner, run.rng)
    arrays, parts, weights, n_demo = sample_mixed(run.demos, run.online, cfg.batch_size, fraction, run.rng)
    batch = run.pre(replay_batch(arrays, run.image_keys, uses_raw_frames(run.policy)))
    if "success" in arrays:  # after the processor, which keeps only LeRobot's own keys
        batch[EPISODE_SUCCESS] = torch.from_numpy(arrays["success"])
    if "return" in arrays:
        batch[RETURN_TO_GO] = torch.from_numpy(arrays["return"])
    result = learner.update(batch, weights, arrays.get("bc_features"))
    for buffer, starts, rows in parts:
        buffer.update_priorities(starts, result.priorities[rows])
    run.state.updates += 1
    return {**result.info, "demo_batch_fraction": n_demo / cfg.batch_size}


def bc_update(run: Run, learner: Learner, rng: np.random.Generator) -> dict:
    """One BC step of `learner` on demo observations drawn with `rng`."""
    arrays = run.demos.sample_observations(run.cfg.batch_size, rng)
    result = learner.update(run.pre(replay_batch(arrays, run.image_keys, uses_raw_frames(run.policy))))
    run.state.updates += 1
    return {**result.info, "demo_batch_fraction": 1.0}


def log_episode(run: Run, collected: CollectedEpisode, infos: dict) -> None:
    state, policy = run.state, run.policy
    settings = policy.plan_settings(explore=True)  # (the env step is still the episode's start)
    row = {
        "env_step": state.env_step,
        "episode": state.episodes,
        "phase": state.phase,
        "return": collected.task_return,
        "success": collected.success,
        "success_official": collected.success_official,
        "violations": collected.violations,
        "alpha": settings.alpha,
        "horizon": settings.horizon,
        "demo_fraction": current_demo_fraction(run),
        "model_branch_fraction": round(collected.model_branch_fraction, 3),
        "updates": state.updates,
        "episode_seconds": round(collected.seconds, 2),
        "deadline_misses": collected.deadline_misses,
        "bc_draw": collected.bc_draw,
        **{k: round(v, 5) for k, v in infos.items() if isinstance(v, float)},
    }
    append_csv(run.train_log, row)
    if run.wandb is not None:
        row = {**row, "violations_cumulative": state.train_violations}  # the safety curve
        run.wandb.log_dict(scalars(row), step=state.env_step, mode="train")


def gate_evaluation(run: Run) -> dict:
    """The success gate's evaluations (its own episodes, at each of `policy.gate_alphas()`) and
    the cap they set: one at the gate's alpha (agency_gate_rule 'best'), or the BC and the model
    branch on the same episodes ('branches'; none while seeding: {})."""
    policy, ev = run.policy, run.cfg.eval
    scores = {}
    for alpha in policy.gate_alphas():
        with policy.gate_evaluation(alpha):
            scores[alpha] = evaluate(
                run.source.eval_env, policy, run.pre, run.post, ev.gate_episode_count, ev.gate_seed
            )
    if not scores:
        return {}
    violations = sum(s["violations_total"] for s in scores.values())
    if policy.config.agency_gate_rule == "branches":
        bc, model = scores[0.0]["success_rate"], scores[1.0]["success_rate"]
        gate = policy.record_branch_evaluation(bc, model, ev.gate_episode_count)
        return {
            "gate_success_bc": bc, "gate_success_model": model, "gate_violations": violations,
            "agency_cap": gate.cap,
        }  # fmt: skip
    ((alpha, only),) = scores.items()
    gate = policy.record_gate_evaluation(only["success_rate"], ev.gate_episode_count)
    return {
        "gate_alpha": alpha, "gate_success": only["success_rate"], "gate_violations": violations,
        "agency_cap": gate.cap,
    }  # fmt: skip


def _gate_summary(result: dict) -> str:
    """The eval line's gate part ('' without a gate evaluation)."""
    if "gate_success_bc" in result:
        return (
            f"; gate: success {result['gate_success_bc']:.2f} BC branch, {result['gate_success_model']:.2f} "
            f"model branch, alpha cap -> {result['agency_cap']:.2f}"
        )
    if "gate_success" in result:
        return (
            f"; gate: success {result['gate_success']:.2f} at alpha {result['gate_alpha']:.2f}, "
            f"alpha cap -> {result['agency_cap']:.2f}"
        )
    return ""


def record_eval(run: Run) -> dict:
    state = run.state
    result = {"env_step": state.env_step, "phase": state.phase}
    result.update(
        evaluate(run.source.eval_env, run.policy, run.pre, run.post, run.cfg.eval.episodes, run.cfg.eval.seed)
    )
    if run.policy.agency_gated:
        # The gate reads its own episodes, so the evaluation above (the one reported) never
        # selects the alpha it is then run at.
        result.update(gate_evaluation(run))
    state.evals.append(result)
    run.eval_log.write_text(json.dumps(state.evals, indent=1))
    if run.wandb is not None:
        by_kind = {f"violations_{k}": v for k, v in result["violations_by_kind"].items()}
        run.wandb.log_dict(scalars({**result, **by_kind}), step=state.env_step, mode="eval")
    tqdm.write(
        f"eval @ {state.env_step}: success {result['success_rate']:.2f} (official {result['success_rate_official']:.2f}), "
        f"violations {result['violations_total']} ({result['planner']}, alpha {result['alpha']:.2f})"
        + _gate_summary(result)
    )
    return result
