"""The online MoDem-V2 loop: BC -> seeding -> initial model fit -> online interaction.

Everything is visible top to bottom in `train()`; the helpers below only convert data. Phases
(paper, ALGORITHM.md):
1. BC pretraining of the BC encoder + actor on the demos (skipped with --policy.path=<BC ckpt>).
2. Seeding: `seed_steps` env steps with the noisy BC policy.
3. Initial fit: `initial_fit_updates` model updates on frozen BC features.
4. Online: the planner acts (alpha from the agency schedule); after every episode, one update per
   env step of that episode (UTD 1) -- never inside the control loop, as on a real robot.
Batches mix demos and online data (demo fraction 0.75 -> 0.25), each buffer with its own PER.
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

import draccus
import gymnasium as gym
import numpy as np
import torch
from lerobot.envs.utils import preprocess_observation
from lerobot.utils.constants import ACTION, OBS_STATE, REWARD, SUCCESS
from tqdm import tqdm

from lerobot_modem.online.config import OnlineConfig
from lerobot_modem.online.dataset_sync import EpisodeDatasetWriter, HubSync, lerobot_push
from lerobot_modem.online.demos import (
    dataset_features,
    load_demo_episodes,
    observation_images,
    record,
    step_frame,
)
from lerobot_modem.online.replay import Episode, EpisodeReplay
from lerobot_modem.online.sources import open_source
from lerobot_modem.policy import ModemV2Config, ModemV2Policy, make_modem_v2_pre_post_processors
from lerobot_modem.policy.modeling_modem_v2 import BC_LATENTS, PER_WEIGHTS
from lerobot_modem.policy.schedules import demo_fraction

log = logging.getLogger(__name__)


@dataclass
class RunState:
    """Everything of the run besides weights, optimiser and replay (saved at each checkpoint)."""

    env_step: int = 0
    episodes: int = 0
    updates: int = 0
    phase: str = "bc"  # bc -> seeding -> online (the initial fit happens at the seeding->online edge)
    train_violations: int = 0
    dataset_episodes: int = 0
    evals: list[dict] = field(default_factory=list)


# ---------------------------------------------------------------------------------------------
# data conversion
# ---------------------------------------------------------------------------------------------


def replay_batch(arrays: dict[str, np.ndarray], image_keys: list[str]) -> dict[str, torch.Tensor]:
    """Replay window arrays -> a LeRobot-style training batch (images (B, T, C, H, W) in [0, 1])."""
    batch = {
        k: torch.from_numpy(arrays[f"image:{k}"]).permute(0, 1, 4, 2, 3).float().div_(255) for k in image_keys
    }
    batch[OBS_STATE] = torch.from_numpy(arrays["state"])
    batch[ACTION] = torch.from_numpy(arrays["action"])
    batch[REWARD] = torch.from_numpy(arrays["reward"])
    return batch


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


def fill_bc_latents(
    policy: ModemV2Policy, pre, replay: EpisodeReplay, start: int, stop: int, chunk: int = 256
) -> None:
    """Cache the frozen BC encoder's latent of every observation row in [start, stop)."""
    for first in range(start, stop, chunk):
        rows = np.arange(first, min(first + chunk, stop))
        stack = replay.frame_stack_rows(rows)
        arrays = {f"image:{k}": np.asarray(v[stack]) for k, v in replay.images.items()}
        arrays.update(
            state=np.asarray(replay.state[stack]),
            action=np.zeros((len(rows), 1, replay.action.shape[1]), np.float32),
        )
        arrays["reward"] = np.zeros((len(rows), 1), np.float32)
        batch = pre(replay_batch(arrays, replay.image_keys))
        replay.bc_latent[rows] = policy.bc_latents(batch).float().cpu().numpy()


def policy_observation(obs: dict, preprocessor) -> dict[str, torch.Tensor]:
    batch = preprocess_observation({k: v for k, v in obs.items() if k != "depth"})
    return preprocessor(batch)


def last_branch(policy: ModemV2Policy, explore: bool) -> str:
    """Which part of the agent chose the last action (recorded with every online step)."""
    if policy.plan_settings(explore).mode == "actor":
        return "actor"
    return "model" if bool(policy.last_plan_info.used_model[0]) else "bc"


def act(policy: ModemV2Policy, obs: dict, preprocessor, postprocessor, explore: bool) -> np.ndarray:
    with torch.no_grad():
        action = policy.select_action(policy_observation(obs, preprocessor), explore=explore)
        action = postprocessor(action)
    return action[0].cpu().numpy().astype(np.float32)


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


def evaluate(env: gym.Env, policy: ModemV2Policy, pre, post, episodes: int, seed: int) -> dict:
    """Deterministic-mode evaluation. Success criterion (one, documented): the task is solved at
    the episode's last step. Safety: violations per episode from the env's monitor."""
    was_training = policy.training
    policy.eval()
    successes, violations, returns = [], [], []
    for i in range(episodes):
        obs, info = env.reset(seed=seed + i)
        policy.reset()
        done, ret = False, 0.0
        while not done:
            obs, reward, terminated, truncated, info = env.step(act(policy, obs, pre, post, explore=False))
            ret += reward
            done = terminated or truncated
        if "episode_rewards" in info:  # a post-episode check decided the rewards (and success)
            ret = float(np.sum(info["episode_rewards"]))
        successes.append(bool(info["is_success"]))
        violations.append(int(info["safety_episode_violations"]))
        returns.append(ret)
    policy.train(was_training)
    settings = policy.plan_settings(explore=False)
    return {
        "success_rate": float(np.mean(successes)),
        "violations_total": int(np.sum(violations)),
        "violations_per_episode": violations,
        "return_mean": float(np.mean(returns)),
        "mode": "deterministic",
        "alpha": settings.alpha if settings.mode == "plan" else 0.0,
        "planner": settings.mode,
    }


# ---------------------------------------------------------------------------------------------
# logs, plots, checkpoints
# ---------------------------------------------------------------------------------------------


TRAIN_COLUMNS = (
    "env_step", "episode", "phase", "return", "success", "violations", "alpha", "horizon", "demo_fraction",
    "updates", "episode_seconds", "deadline_misses", "loss", "grad_norm", "demo_batch_fraction", "bc_loss", "consistency_loss",
    "reward_loss", "value_loss", "model_loss", "pi_loss",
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
    optimizer,
    state: RunState,
    demos: EpisodeReplay,
    online: EpisodeReplay,
    rng: np.random.Generator,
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
    torch.save(optimizer.state_dict(), state_dir / "optimizer.pt")
    (state_dir / "run_state.json").write_text(json.dumps(state.__dict__, indent=1))
    torch.save(
        {"torch": torch.get_rng_state(), "replay": rng.bit_generator.state, "python": random.getstate()},
        state_dir / "rng.pt",
    )
    np.savez(state_dir / "replay_online.npz", **online.state_dict())
    np.savez(state_dir / "replay_demos.npz", **demos.state_dict())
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
    return json.loads(json.dumps(encoded, default=str))


# ---------------------------------------------------------------------------------------------
# the run
# ---------------------------------------------------------------------------------------------


def train(cfg: OnlineConfig) -> dict:
    cfg.validate()
    out = cfg.output_dir
    last = out / "checkpoints" / "last"
    if out.exists() and not cfg.resume and any(out.iterdir()):
        raise FileExistsError(
            f"output_dir {out} exists; pass --resume=true to continue that run, or a new folder"
        )
    if cfg.resume and not cfg.replay.on_disk:
        raise ValueError(
            "resume: needs --replay.on_disk=true (an in-memory replay does not survive the stop)"
        )
    if cfg.resume and not last.exists():
        raise FileNotFoundError(f"resume: no checkpoint under {out / 'checkpoints'}")
    out.mkdir(parents=True, exist_ok=True)
    config_file = out / "run_config.json"
    if cfg.resume:
        saved = json.loads(config_file.read_text())
        if saved != run_config_json(cfg):
            diff = sorted(
                k
                for k in set(saved) | set(run_config_json(cfg))
                if saved.get(k) != run_config_json(cfg).get(k)
            )
            raise ValueError(
                f"resume: {out} was run with another config (differs in {diff}); use a new output_dir"
            )
    else:
        config_file.write_text(json.dumps(run_config_json(cfg), indent=1))

    random.seed(cfg.seed)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)

    source = open_source(cfg)  # a robot is created here but connected only after every check below
    try:
        return _run(cfg, source, rng)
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


def _run(cfg: OnlineConfig, source, rng: np.random.Generator) -> dict:
    out = cfg.output_dir
    last = out / "checkpoints" / "last"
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
    missing_cams = [k for k in image_keys if k not in env_features]
    if missing_cams:
        raise ValueError(f"{source.name}: no camera for {missing_cams}; it provides {sorted(env_features)}")

    # --- demos ------------------------------------------------------------------------------
    if cfg.demos.repo_id is None:
        from lerobot_modem.envs.experts import make_expert

        demo_root = out / "demos"
        cfg.demos.repo_id, cfg.demos.root = f"local/{source.name}_demos", str(demo_root)
        if not (demo_root / "meta" / "info.json").exists():  # (robot runs are refused without demos)
            shutil.rmtree(demo_root, ignore_errors=True)
            env = source.env
            record(
                env, make_expert(source.task), demo_root, cfg.demos.repo_id, image_keys, cfg.demos.num_episodes,
                seed=cfg.seed * 1000, fps=source.fps, task_description=env.unwrapped.task_description,
            )  # fmt: skip
    demo_episodes, stats = load_demo_episodes(
        cfg.demos.repo_id, cfg.demos.root, image_keys, cfg.demos.num_episodes
    )
    for key, dim in (
        (OBS_STATE, demo_episodes[0].state.shape[1]),
        (ACTION, demo_episodes[0].action.shape[1]),
    ):
        if key in env_features and dim != env_features[key].shape[0]:
            raise ValueError(
                f"demos {cfg.demos.repo_id}: {key} has {dim} values but {source.name} has "
                f"{env_features[key].shape[0]}; the demos were recorded for another task or robot"
            )

    # --- policy, processors, replay ------------------------------------------------------------
    horizon, frames = pcfg.horizon, pcfg.frame_stack
    if cfg.resume:
        policy = ModemV2Policy.from_pretrained(last / "pretrained_model")
    elif pcfg.pretrained_path is not None:
        policy = ModemV2Policy.from_pretrained(pcfg.pretrained_path, config=pcfg)
    else:
        policy = ModemV2Policy(pcfg, dataset_stats=stats)
    pre, post = make_modem_v2_pre_post_processors(policy.config, dataset_stats=stats)
    shapes = {k: demo_episodes[0].images[k].shape[1:] for k in image_keys}
    state_dim, action_dim = demo_episodes[0].state.shape[1], demo_episodes[0].action.shape[1]
    replay_args = dict(
        horizon=horizon,
        frame_stack=frames,
        alpha=cfg.replay.per_alpha,
        beta=cfg.replay.per_beta,
        latent_dim=policy.config.latent_dim,
    )
    demos = EpisodeReplay(shapes, state_dim, action_dim, sum(map(len, demo_episodes)), **replay_args)
    for episode in demo_episodes:
        demos.add_episode(episode)
    capacity = cfg.replay.capacity or cfg.total_steps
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
        dataset_features(shapes, state_dim, action_dim),
        source.fps,
        robot_type=source.robot_type,
    )
    sync = None
    if cfg.dataset.push_to_hub:
        sync = HubSync(
            writer,
            cfg.dataset.push_every,
            lerobot_push(dataset_repo, cfg.dataset.private),
            out / ".hub_staging",
        )

    state = RunState()
    episode_length = source.episode_length
    bc_steps = cfg.bc_steps if cfg.bc_steps is not None else 2 * cfg.demos.num_episodes * episode_length
    fit_updates = cfg.initial_fit_updates if cfg.initial_fit_updates is not None else pcfg.seed_steps
    train_log, eval_log = out / "train_log.csv", out / "eval_log.json"

    def make_optimizer(phase: str):
        policy.set_phase(phase)
        params = policy.get_optim_params() if phase == "bc" else [p for p in policy.model.parameters()]
        return torch.optim.Adam(params, lr=policy.config.optimizer_lr)

    def update(optimizer, fraction: float) -> dict:
        if policy.objective == "bc":  # phase 1: every demo observation, no windows, no priorities
            arrays, parts, n_demo = demos.sample_observations(cfg.batch_size, rng), [], cfg.batch_size
            weights = np.ones(cfg.batch_size, np.float32)
        else:
            arrays, parts, weights, n_demo = sample_mixed(demos, online, cfg.batch_size, fraction, rng)
        batch = pre(replay_batch(arrays, image_keys))
        batch[PER_WEIGHTS] = torch.from_numpy(weights)
        if policy.objective == "world_model":
            batch[BC_LATENTS] = torch.from_numpy(arrays["bc_latent"])
        policy.train()
        loss, info = policy.forward(batch)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(
            [p for g in optimizer.param_groups for p in g["params"]], policy.config.grad_clip_norm
        )
        optimizer.step()
        policy.update()
        if policy.objective == "world_model":
            priorities = policy.last_priorities.cpu().numpy()
            for buffer, starts, rows in parts:
                buffer.update_priorities(starts, priorities[rows])
        state.updates += 1
        return {
            **info,
            "loss": loss.item(),
            "grad_norm": float(grad_norm),
            "demo_batch_fraction": n_demo / cfg.batch_size,
        }

    def record_eval() -> dict:
        result = {"env_step": state.env_step, "phase": state.phase}
        result.update(evaluate(eval_env, policy, pre, post, cfg.eval.episodes, cfg.eval.seed))
        state.evals.append(result)
        eval_log.write_text(json.dumps(state.evals, indent=1))
        tqdm.write(
            f"eval @ {state.env_step}: success {result['success_rate']:.2f}, violations {result['violations_total']}"
            f" ({result['planner']}, alpha {result['alpha']:.2f})"
        )
        return result

    if cfg.resume:
        saved = json.loads((last / "training_state" / "run_state.json").read_text())
        state = RunState(**saved)
        online.load_state_dict(dict(np.load(last / "training_state" / "replay_online.npz")))
        fill_bc_latents(policy, pre, demos, 0, len(demos))
        demos.load_state_dict(dict(np.load(last / "training_state" / "replay_demos.npz")))
        optimizer = make_optimizer("online" if state.env_step >= pcfg.seed_steps else "initial_fit")
        optimizer.load_state_dict(torch.load(last / "training_state" / "optimizer.pt", weights_only=False))
        rng_state = torch.load(last / "training_state" / "rng.pt", weights_only=False)
        torch.set_rng_state(rng_state["torch"])
        rng.bit_generator.state = rng_state["replay"]
        random.setstate(rng_state["python"])
        on_disk = (
            json.loads((writer.root / "meta" / "info.json").read_text())["total_episodes"]
            if writer.exists
            else 0
        )
        if on_disk > state.dataset_episodes:
            # Episodes that reached the dataset after the last checkpoint are real interaction:
            # nothing is thrown away, they go into the replay and the step count.
            extra, _ = load_demo_episodes(
                dataset_repo,
                writer.root,
                image_keys,
                on_disk - state.dataset_episodes,
                first=state.dataset_episodes,
            )
            for episode in extra:
                online.add_episode(episode)
                fill_bc_latents(policy, pre, online, len(online) - len(episode), len(online))
                state.env_step += len(episode)
                state.episodes += 1
            state.dataset_episodes = on_disk
        log.info("resumed %s at env step %d (%d episodes)", out, state.env_step, state.episodes)
    else:
        # --- phase 1: BC ---------------------------------------------------------------------
        if pcfg.pretrained_path is None:
            optimizer = make_optimizer("bc")
            for _ in tqdm(range(bc_steps), desc="BC", leave=False):
                info = update(optimizer, 1.0)
            log.info("BC done: loss %.4f after %d steps", info["bc_loss"] if bc_steps else math.nan, bc_steps)
        policy.initialize_learned_from_bc()
        fill_bc_latents(policy, pre, demos, 0, len(demos))
        state.phase = "seeding"
        optimizer = make_optimizer("initial_fit")

    # --- the robot connects only now, after every check and the (long) BC phase ----------------
    source.start()
    env, eval_env = source.env, source.eval_env
    if not cfg.resume:
        record_eval()

    # --- phases 2-4: seeding, initial fit, online --------------------------------------------
    progress = tqdm(total=cfg.total_steps, initial=state.env_step, desc="env steps")
    next_save = (state.env_step // cfg.save_freq + 1) * cfg.save_freq
    next_eval = (state.env_step // cfg.eval.freq + 1) * cfg.eval.freq
    while state.env_step < cfg.total_steps:
        policy.set_env_step(state.env_step)  # alpha/horizon fixed within an episode (official)
        obs, info = env.reset(seed=cfg.seed + 7919 * (state.episodes + 1))
        policy.reset()
        rows: dict[str, list] = {"state": [], "action": [], "reward": [], **{k: [] for k in image_keys}}
        frames: list[dict] = []
        task = env.unwrapped.task_description
        done, ret, t0 = False, 0.0, time.perf_counter()
        while not done:
            action = act(policy, obs, pre, post, explore=True)
            branch = last_branch(policy, explore=True)
            next_obs, reward, terminated, truncated, info = env.step(action)
            images = observation_images(obs, image_keys)
            for key, frame in images.items():
                rows[key].append(frame)
            frames.append(
                step_frame(
                    images, obs["agent_pos"], action, reward, terminated or truncated, info, branch, task
                )
            )
            rows["state"].append(obs["agent_pos"])
            rows["action"].append(action)
            rows["reward"].append(reward)
            ret += reward
            done = terminated or truncated
            obs = next_obs
        if "episode_rewards" in info:
            ret = apply_episode_rewards(info["episode_rewards"], rows, frames)
        length = len(rows["action"])
        if length > horizon:
            first_row = len(online)
            online.add_episode(
                Episode(
                    images={k: np.stack(rows[k]) for k in image_keys},
                    state=np.stack(rows["state"]).astype(np.float32),
                    action=np.stack(rows["action"]),
                    reward=np.asarray(rows["reward"], dtype=np.float32),
                )
            )
            fill_bc_latents(policy, pre, online, first_row, len(online))
        state.dataset_episodes = writer.write_episode(frames)
        if sync is not None:
            sync.episode_written(state.dataset_episodes)
        state.env_step += length
        state.episodes += 1
        violations = int(info["safety_episode_violations"])
        state.train_violations += violations
        # control steps that overran the robot's period (RobotTaskEnv); a simulated task has none
        misses = int(info.get("episode_deadline_misses", 0))
        if misses:
            log.warning(
                "episode %d: %d of %d control steps missed their deadline", state.episodes, misses, length
            )
        progress.update(length)
        fraction = demo_fraction(
            state.env_step, cfg.demos.fraction_start, cfg.demos.fraction_end, cfg.demos.fraction_steps
        )

        infos: dict = {}
        if state.phase == "seeding" and state.env_step >= pcfg.seed_steps:
            for _ in tqdm(range(fit_updates), desc="initial fit (frozen BC features)", leave=False):
                infos = update(optimizer, fraction)
            optimizer = make_optimizer("online")
            state.phase = "online"
        elif state.phase == "online":
            for _ in range(length):
                infos = update(optimizer, fraction)
        append_csv(
            train_log,
            {
                "env_step": state.env_step,
                "episode": state.episodes,
                "phase": state.phase,
                "return": ret,
                "success": bool(info["is_success"]),
                "violations": violations,
                "alpha": policy.plan_settings(explore=True).alpha,
                "horizon": policy.plan_settings(explore=True).horizon,
                "demo_fraction": fraction,
                "updates": state.updates,
                "episode_seconds": round(time.perf_counter() - t0, 2),
                "deadline_misses": misses,
                **{k: round(v, 5) for k, v in infos.items() if isinstance(v, float)},
            },
        )
        if state.env_step >= next_eval or state.env_step >= cfg.total_steps:
            policy.set_env_step(state.env_step)
            record_eval()
            next_eval += cfg.eval.freq
        if state.env_step >= next_save or state.env_step >= cfg.total_steps:
            policy.set_env_step(state.env_step)
            save_checkpoint(cfg, policy, pre, post, optimizer, state, demos, online, rng)
            next_save += cfg.save_freq
    progress.close()
    if sync is not None:
        if not sync.flush(state.dataset_episodes, timeout=120):
            log.warning(
                "the final hub push did not finish; the dataset is complete on disk at %s", writer.root
            )
        sync.close()
    plot = plot_run(state, train_log, out / "plots" / "success_and_safety.png")
    return {"state": state, "plot": plot, "policy": policy, "dataset": writer.root, "hub_sync": sync}
