"""`lerobot-eval --env.type=modem_<task>` end to end with a small MoDem-V2 checkpoint made here."""

import importlib.metadata
import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest
import torch
from lerobot.envs.configs import EnvConfig
from lerobot.envs.utils import env_to_policy_features, preprocess_observation

import lerobot_modem.envs  # noqa: F401
from lerobot_modem.envs.experts import make_expert
from lerobot_modem.policy import ModemV2Policy, make_modem_v2_pre_post_processors
from tests.policy.conftest import tiny_config

REPO = Path(__file__).resolve().parents[2]
IMAGE = 32


def small_checkpoint(
    path: Path, env_type: str, steps: int = 16, bc_updates: int = 30, rename: dict[str, str] | None = None
) -> float:
    """A small BC checkpoint: behaviour cloning of the task's scripted expert on `steps` env
    steps of its own rollout (what a user's demos would give), saved with its processors.
    `rename`: env feature key -> the checkpoint's (a dataset written in another convention).
    Returns the BC loss before / after the updates, so the test can see that it learnt."""
    rename = rename or {}
    env_cfg = EnvConfig.get_choice_class(env_type)(image_size=IMAGE)
    features = {rename.get(k, k): f for k, f in env_to_policy_features(env_cfg).items()}
    cfg = tiny_config(
        input_features={k: f for k, f in features.items() if k != "action"},
        output_features={"action": features["action"]},
    )
    env = gym.make(env_cfg.gym_id, **env_cfg.gym_kwargs)
    expert = make_expert(env_type.removeprefix("modem_"))
    expert.reset(0)
    obs, _ = env.reset(seed=0)
    frames, actions = [], []
    for _ in range(steps):
        action = expert.act(env)
        frame = preprocess_observation({k: _batched(v) for k, v in obs.items()})
        frames.append({rename.get(k, k): v for k, v in frame.items()})
        actions.append(torch.from_numpy(action))
        obs, *_ = env.step(action)
    env.close()
    # state statistics from the rollout, as a dataset would provide
    states = torch.cat([f["observation.state"] for f in frames])
    stats = {"observation.state": {"mean": states.mean(0), "std": states.std(0) + 1e-3}}
    pre, post = make_modem_v2_pre_post_processors(cfg, dataset_stats=stats)
    # BC windows (B, frame_stack, ...) ending at each step, as LeRobot's delta timestamps give them
    f = cfg.frame_stack
    ends = range(f - 1, steps)
    batch = {
        key: torch.stack([torch.cat([frames[t - i][key] for i in reversed(range(f))]) for t in ends])
        for key in frames[0]
    }
    batch = pre({**batch, "action": torch.stack([actions[t] for t in ends])[:, None]})
    torch.manual_seed(0)
    policy = ModemV2Policy(cfg).train()
    optim = torch.optim.Adam(policy.model.bc_parameters(), lr=3e-3)
    losses = []
    for _ in range(bc_updates):
        loss, _ = policy.forward(batch)
        optim.zero_grad()
        loss.backward()
        optim.step()
        losses.append(loss.item())
    policy.initialize_learned_from_bc()
    policy.save_pretrained(path)
    pre.save_pretrained(path)
    post.save_pretrained(path)
    return losses[0], losses[-1]


def _batched(value):
    return {k: v[None] for k, v in value.items()} if isinstance(value, dict) else value[None]


@pytest.mark.slow
@pytest.mark.parametrize(
    "env_type", ["modem_planar_push", "modem_incline_push", "modem_bin_pick", "modem_in_hand_reorient"]
)
def test_lerobot_eval_runs_our_env_type(tmp_path, env_type):
    # No plugin flags: LeRobot imports the installed `lerobot_policy_modem_v2` distribution, which
    # imports lerobot_modem and with it the env types, exactly as for a user.
    try:
        importlib.metadata.distribution("lerobot_policy_modem_v2")
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("lerobot_policy_modem_v2 is not installed (`make install`)")
    ckpt = tmp_path / "checkpoint"
    first, last = small_checkpoint(ckpt, env_type)
    assert last < first, (first, last)  # the checkpoint is BC-trained, not an initialisation
    out = tmp_path / "eval"
    env = {**os.environ, "PYTHONPATH": str(REPO), "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1"}
    cmd = [
        str(Path(sys.executable).with_name("lerobot-eval")),
        f"--policy.path={ckpt}",
        f"--env.type={env_type}",
        f"--env.image_size={IMAGE}",
        "--env.episode_length=8",
        "--eval.n_episodes=2",
        "--eval.batch_size=2",
        "--eval.use_async_envs=false",
        "--policy.device=cpu",
        f"--output_dir={out}",
    ]
    result = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    info = json.loads((out / "eval_info.json").read_text())
    overall = info["overall"]
    assert overall["n_episodes"] == 2
    assert 0.0 <= overall["pc_success"] <= 100.0
    # eval videos at the 12.5 Hz control rate (written by a thread that fails silently on a bad fps)
    videos = list((out / "videos").rglob("*.mp4"))
    assert videos and all(v.stat().st_size > 0 for v in videos)


@pytest.mark.slow
def test_lerobot_eval_runs_a_single_camera_checkpoint(tmp_path):
    """A policy trained on LeRobot's single-camera `observation.image`, evaluated on our planar
    push (camera `right`) through lerobot-eval's own --rename_map."""
    ckpt = tmp_path / "checkpoint"
    small_checkpoint(ckpt, "modem_planar_push", rename={"observation.images.right": "observation.image"})
    assert ModemV2Policy.from_pretrained(ckpt).config.camera_names == ["image"]
    out = tmp_path / "eval"
    env = {**os.environ, "PYTHONPATH": str(REPO), "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1"}
    cmd = [
        str(Path(sys.executable).with_name("lerobot-eval")),
        f"--policy.path={ckpt}", "--env.type=modem_planar_push", f"--env.image_size={IMAGE}",
        "--env.episode_length=8", "--eval.n_episodes=1", "--eval.batch_size=1", "--eval.use_async_envs=false",
        "--policy.device=cpu", f"--output_dir={out}",
        '--rename_map={"observation.images.right": "observation.image"}',
    ]  # fmt: skip
    result = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert json.loads((out / "eval_info.json").read_text())["overall"]["n_episodes"] == 1
