"""`lerobot-train --policy.type=modem_v2` end to end, offline, on a dataset the test writes."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from lerobot_modem.policy import ModemV2Policy

pytestmark = pytest.mark.slow

BIN = Path(sys.executable).parent


def write_dataset(
    root: Path,
    repo_id: str = "local/modem_train_test",
    reward: bool = True,
    size: int = 32,
    cameras: tuple[str, ...] = ("left", "right"),
    env_state_dim: int = 0,
    single_camera: bool = False,
):
    """single_camera: one image under LeRobot's `observation.image` instead of `cameras`."""
    from lerobot.datasets import LeRobotDataset

    image_keys = ["observation.image"] if single_camera else [f"observation.images.{cam}" for cam in cameras]
    features = {
        key: {"dtype": "image", "shape": (size, size, 3), "names": ["height", "width", "channels"]}
        for key in image_keys
    }
    if env_state_dim:
        features["observation.environment_state"] = {
            "dtype": "float32",
            "shape": (env_state_dim,),
            "names": None,
        }
    features |= {
        "observation.state": {"dtype": "float32", "shape": (6,), "names": [f"q{i}" for i in range(6)]},
        "action": {"dtype": "float32", "shape": (3,), "names": ["x", "y", "z"]},
        "next.done": {"dtype": "bool", "shape": (1,), "names": None},
    }
    if reward:
        features["next.reward"] = {"dtype": "float32", "shape": (1,), "names": None}
    ds = LeRobotDataset.create(
        repo_id=repo_id, fps=10, features=features, root=root, use_videos=False, robot_type="sim"
    )
    rng = np.random.default_rng(0)
    for _ in range(3):
        length = 12
        for t in range(length):
            frame = {
                **{key: rng.integers(0, 255, (size, size, 3), dtype=np.uint8) for key in image_keys},
                "observation.state": rng.standard_normal(6).astype(np.float32),
                "action": rng.uniform(-1, 1, 3).astype(np.float32),
                "next.done": np.array([t == length - 1]),
                "task": "push the block",
            }
            if reward:
                frame["next.reward"] = np.array([float(t > 8)], dtype=np.float32)
            if env_state_dim:
                # one constant dim (a fixed goal): its std is 0, which the normalisation must survive
                env_state = rng.standard_normal(env_state_dim).astype(np.float32)
                env_state[-1] = 0.5
                frame["observation.environment_state"] = env_state
            ds.add_frame(frame)
        ds.save_episode()
    ds.finalize()
    return repo_id


def train(tmp_path: Path, repo_id: str, root: Path, *extra: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl", "WANDB_MODE": "disabled"}
    cmd = [
        str(BIN / "lerobot-train"),
        "--policy.type=modem_v2",
        f"--dataset.repo_id={repo_id}",
        f"--dataset.root={root}",
        "--steps=3",
        "--batch_size=4",
        "--num_workers=0",
        "--save_freq=3",
        "--log_freq=1",
        "--policy.push_to_hub=false",
        "--policy.device=cpu",
        "--policy.latent_dim=16",
        "--policy.mlp_dim=32",
        "--policy.num_samples=50",
        "--policy.num_elites=8",
        f"--output_dir={tmp_path / 'out'}",
        *extra,
    ]
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)


@pytest.mark.parametrize("objective", ["bc", "world_model"])
def test_lerobot_train_writes_a_loadable_checkpoint(tmp_path, objective):
    root = tmp_path / "ds"
    repo_id = write_dataset(root)
    proc = train(tmp_path, repo_id, root, f"--policy.training_objective={objective}")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    ckpt = tmp_path / "out" / "checkpoints" / "last" / "pretrained_model"
    assert (ckpt / "model.safetensors").exists() and (ckpt / "policy_preprocessor.json").exists()
    policy = ModemV2Policy.from_pretrained(ckpt)
    assert policy.config.training_objective == objective
    assert policy.config.camera_names == ["left", "right"]
    obs = {
        "observation.images.left": torch.rand(1, 3, 32, 32),
        "observation.images.right": torch.rand(1, 3, 32, 32),
        "observation.state": torch.randn(1, 6),
    }
    assert policy.select_action(obs).shape == (1, 3)


def test_lerobot_train_world_model_without_reward_fails_clearly(tmp_path):
    root = tmp_path / "ds"
    repo_id = write_dataset(root, repo_id="local/noreward", reward=False)
    proc = train(tmp_path, repo_id, root, "--policy.training_objective=world_model")
    assert proc.returncode != 0
    assert "needs a 'next.reward' feature" in proc.stdout + proc.stderr


@pytest.mark.parametrize("objective", ["bc", "world_model"])
def test_lerobot_train_on_a_state_only_dataset(tmp_path, objective):
    """The state mode: no camera, proprioception + the privileged object state."""
    root = tmp_path / "ds"
    repo_id = write_dataset(root, repo_id="local/state_only", cameras=(), env_state_dim=5)
    proc = train(tmp_path, repo_id, root, f"--policy.training_objective={objective}")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    policy = ModemV2Policy.from_pretrained(tmp_path / "out" / "checkpoints" / "last" / "pretrained_model")
    assert policy.config.camera_names == [] and policy.config.state_keys == [
        "observation.state",
        "observation.environment_state",
    ]
    obs = {"observation.state": torch.randn(1, 6), "observation.environment_state": torch.randn(1, 5)}
    action = policy.select_action(obs)
    assert action.shape == (1, 3) and torch.isfinite(action).all()


def test_lerobot_train_on_a_single_camera_dataset(tmp_path):
    """LeRobot's single-camera convention, `observation.image`: the camera `image`."""
    root = tmp_path / "ds"
    repo_id = write_dataset(root, repo_id="local/single_camera", single_camera=True)
    proc = train(tmp_path, repo_id, root, "--policy.training_objective=world_model")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    policy = ModemV2Policy.from_pretrained(tmp_path / "out" / "checkpoints" / "last" / "pretrained_model")
    assert policy.config.camera_names == ["image"]
    obs = {"observation.image": torch.rand(1, 3, 32, 32), "observation.state": torch.randn(1, 6)}
    assert policy.select_action(obs).shape == (1, 3)
