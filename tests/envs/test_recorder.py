"""`lerobot-modem-record`: recorded demos load back offline, resume/overwrite, card, hub push, errors,
and a `lerobot-train --policy.type=modem_v2` BC run on a recorded dataset."""

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from lerobot.datasets import LeRobotDataset
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.envs.configs import EnvConfig

import lerobot_modem.envs  # noqa: F401
from lerobot_modem.datasets import SAFETY_KINDS, read_recording_summary, split_card
from lerobot_modem.envs.record import RecordConfig, record_dataset
from lerobot_modem.online.demos import load_demo_episodes
from lerobot_modem.policy import ModemV2Config
from tests.online.fake_hub import FakeHub
from tests.policy.test_lerobot_train import train

BIN = Path(sys.executable).parent
SIZE = 32
DEPTH_KEYS = ["observation.images.left_depth", "observation.images.right_depth"]
CAMERA_KEYS = ["observation.images.left", "observation.images.right", *DEPTH_KEYS]


def config(env_type: str, root: Path, repo_id: str = "local/demos", **kwargs) -> RecordConfig:
    env_kwargs = {k.removeprefix("env_"): kwargs.pop(k) for k in list(kwargs) if k.startswith("env_")}
    env = EnvConfig.get_choice_class(env_type)(**{"image_size": SIZE, **env_kwargs})
    return RecordConfig(env=env, repo_id=repo_id, root=str(root), **kwargs)


@pytest.fixture(scope="module")
def bin_pick(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("rec") / "bin_pick"
    record_dataset(config("modem_bin_pick", root, num_episodes=2, env_depth=True))
    return root


def test_recorded_dataset_loads_back_with_the_features(bin_pick):
    ds = LeRobotDataset("local/demos", root=bin_pick)
    assert ds.meta.total_episodes == 2 and len(ds) == 200  # bin pick: 100 steps per episode
    assert ds.fps == 12.5
    item = ds[150]
    for key in CAMERA_KEYS[:2]:
        assert item[key].shape == (3, SIZE, SIZE)
    for key in DEPTH_KEYS:
        assert item[key].shape == (1, SIZE, SIZE)
    assert set(ds.meta.depth_keys) == set(DEPTH_KEYS)
    assert item["observation.state"].shape == (23,) and item["action"].shape == (6,)
    assert abs(float(item["timestamp"]) - 50 / 12.5) < 1e-4
    keys = {"next.reward", "next.done", "next.success", "safety_violation", "policy_branch", *SAFETY_KINDS}
    assert keys <= set(ds.meta.features)
    assert int(item["policy_branch"]) == 3  # scripted expert
    columns = ds.hf_dataset.with_format(None)
    episode = np.asarray(columns["episode_index"])
    done, success = np.asarray(columns["next.done"]).ravel(), np.asarray(columns["next.success"]).ravel()
    reward = np.asarray(columns["next.reward"], dtype=np.float32).ravel()
    for ep in (0, 1):
        rows = episode == ep
        assert done[rows][-1] and not done[rows][:-1].any()
        assert success[rows][-1]  # only successful demos are kept
        assert np.array_equal(reward[rows], success[rows].astype(np.float32))  # sparse +1 while solved
    assert read_recording_summary(bin_pick).kept_seeds == [0, 1]


def test_recorded_frames_match_the_env(bin_pick):
    """Depth maps in metres decode back to exactly the env's uint8 depth images."""
    episodes, stats = load_demo_episodes("local/demos", bin_pick, CAMERA_KEYS, 2)
    env = gym.make("lerobot_modem/bin_pick-v0", image_size=SIZE, depth=True, cameras=("left", "right"))
    obs, _ = env.reset(seed=1)
    env.close()
    for key in CAMERA_KEYS:
        cam = key.removeprefix("observation.images.")
        assert np.array_equal(episodes[1].images[key][0], obs["pixels"][cam])
    assert np.allclose(episodes[1].state[0], obs["agent_pos"])
    assert stats["observation.state"]["mean"].shape == (23,)


def test_delta_timestamps_at_12_5_hz(bin_pick):
    """As lerobot-train loads it: resolve_delta_timestamps at fps 12.5, default tolerance."""
    meta = LeRobotDataset("local/demos", root=bin_pick).meta
    cfg = ModemV2Config(training_objective="world_model", horizon=3, frame_stack=2)
    deltas = resolve_delta_timestamps(cfg, meta)
    assert deltas["action"] == [0.0, 0.08, 0.16]
    ds = LeRobotDataset("local/demos", root=bin_pick, delta_timestamps=deltas)
    item = ds[10]
    assert item["observation.state"].shape == (5, 23)  # frames t-1 .. t+3
    assert item["action"].shape == (3, 6) and item["next.reward"].shape == (3,)
    assert not item["action_is_pad"].any()
    full = LeRobotDataset("local/demos", root=bin_pick)
    assert np.allclose(item["action"][2].numpy(), full[12]["action"].numpy())


def test_card_is_written_with_the_recording(bin_pick):
    header, body = split_card((bin_pick / "README.md").read_text())
    assert header["license"] == "apache-2.0" and header["task_categories"] == ["robotics"]
    assert header["tags"] == ["LeRobot", "MoDem-V2", "bin_pick"]
    assert header["configs"] == [{"config_name": "default", "data_files": "data/*/*.parquet"}]
    assert "## This recording" in body and "kept seeds: [0, 1]" in body and "(RGB + depth) at 32x32" in body


@pytest.mark.parametrize("name", ["planar_push", "incline_push", "bin_pick", "in_hand_reorient", "online"])
def test_cards_have_the_hub_header(name):
    from lerobot_modem.datasets import card_path

    header, body = split_card(card_path(name).read_text())
    assert header["tags"] == ["LeRobot", "MoDem-V2", name]
    assert header["task_categories"] == ["robotics"] and header["license"] == "apache-2.0"
    assert "`next.reward`" in body and "`safety_violation`" in body and "`policy_branch`" in body


def test_resume_appends_after_the_used_seeds(tmp_path):
    root = tmp_path / "push"
    record_dataset(config("modem_planar_push", root, num_episodes=1))
    record_dataset(config("modem_planar_push", root, num_episodes=2, resume=True))
    ds = LeRobotDataset("local/demos", root=root)
    assert ds.meta.total_episodes == 3 and len(ds) == 150
    summary = read_recording_summary(root)
    assert summary.kept_seeds == sorted(set(summary.kept_seeds)) and len(summary.kept_seeds) == 3
    assert "out of 3 scripted-expert attempts" in (root / "README.md").read_text()
    with pytest.raises(ValueError, match="features differ.*observation.images.right has shape"):
        record_dataset(config("modem_planar_push", root, num_episodes=1, resume=True, env_image_size=16))
    assert LeRobotDataset("local/demos", root=root).meta.total_episodes == 3
    record_dataset(config("modem_planar_push", root, num_episodes=1, overwrite=True))
    assert LeRobotDataset("local/demos", root=root).meta.total_episodes == 1


def test_push_to_hub_sends_the_dataset_and_its_card(tmp_path, monkeypatch):
    hub = FakeHub(tmp_path / "remote")
    root = tmp_path / "ds"
    with hub.serving(monkeypatch):  # LeRobot's push_to_hub, huggingface_hub faked at its HTTP transport
        record_dataset(
            config("modem_incline_push", root, "user/incline_demos", num_episodes=1, push_to_hub=True)
        )
    assert hub.unexpected == []
    remote = hub.files("user/incline_demos")
    local = {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*") if p.is_file()}
    assert {k: v for k, v in remote.items() if k != "README.md"} == {
        k: v for k, v in local.items() if not k.startswith("images/") and k != "README.md"
    }
    assert any(k.startswith("data/") and k.endswith(".parquet") for k in remote)
    header, body = split_card(remote["README.md"].decode())
    assert header["tags"] == ["LeRobot", "MoDem-V2", "incline_push"] and header["license"] == "apache-2.0"
    assert "Push the yellow capsule up the incline" in body and "## This recording" in body


def test_bad_configuration_is_refused(tmp_path):
    existing = tmp_path / "existing"
    existing.mkdir()
    (existing / "notes.txt").write_text("not a dataset")
    cases = [
        (config("modem_bin_pick", tmp_path / "a", num_episodes=0), "num_episodes: expected >= 1"),
        (config("modem_bin_pick", tmp_path / "a", num_episodes=-3), "num_episodes: expected >= 1"),
        (RecordConfig(repo_id="local/x", root=str(tmp_path / "a")), "env: expected --env.type"),
        (config("modem_bin_pick", tmp_path / "a", repo_id=None), "repo_id: expected <owner>/<name>"),
        (config("modem_bin_pick", existing), "already exists; pass --resume=true"),
        (config("modem_bin_pick", existing, overwrite=True), "refusing to delete it"),
        (config("modem_bin_pick", tmp_path / "a", resume=True), "no LeRobotDataset at"),
        (config("modem_bin_pick", existing, resume=True, overwrite=True), "pick one"),
        (config("modem_bin_pick", tmp_path / "a", push_to_hub=True), "is a local id"),
        (config("modem_bin_pick", tmp_path / "a", env_obs_type="state"), "expected 'pixels'"),
    ]
    for cfg, message in cases:
        with pytest.raises(ValueError, match=message):
            record_dataset(cfg)
    assert (existing / "notes.txt").exists() and not (tmp_path / "a").exists()


def run_cli(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"}
    return subprocess.run(
        [str(BIN / "lerobot-modem-record"), *args], env=env, capture_output=True, text=True, timeout=300
    )


def test_cli_records_and_refuses_an_unknown_task(tmp_path):
    proc = run_cli("--env.type=modem_stack_cups", "--repo_id=local/x", f"--root={tmp_path / 'x'}")
    assert proc.returncode != 0 and "invalid choice: 'modem_stack_cups'" in proc.stderr
    proc = run_cli("--env.type=pusht", "--repo_id=local/x", f"--root={tmp_path / 'x'}")
    assert proc.returncode != 0 and "scripted experts for the MoDem tasks only" in proc.stderr
    root = tmp_path / "cli"
    proc = run_cli(
        "--env.type=modem_planar_push", f"--env.image_size={SIZE}", "--num_episodes=1", "--seed=3",
        "--repo_id=local/cli_demos", f"--root={root}",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "1 episodes" in proc.stdout
    assert json.loads((root / "meta" / "info.json").read_text())["fps"] == 12.5
    assert read_recording_summary(root).kept_seeds[0] >= 3
    proc = run_cli("--env.type=modem_planar_push", "--repo_id=local/cli_demos", f"--root={root}")
    assert proc.returncode != 0 and "--resume=true" in proc.stderr


@pytest.mark.slow
@pytest.mark.parametrize("task", ["planar_push", "incline_push", "in_hand_reorient"])
def test_every_task_records(tmp_path, task):
    root = tmp_path / task
    record_dataset(config(f"modem_{task}", root, num_episodes=1))
    ds = LeRobotDataset("local/demos", root=root)
    env_cfg = EnvConfig.get_choice_class(f"modem_{task}")()
    assert ds.meta.total_episodes == 1 and len(ds) == env_cfg.episode_length
    assert ds[0]["action"].shape == env_cfg.features["action"].shape
    assert ds[0]["observation.state"].shape == env_cfg.features["agent_pos"].shape
    for cam in env_cfg.cameras:
        assert ds[0][f"observation.images.{cam}"].shape == (3, SIZE, SIZE)


@pytest.mark.slow
def test_lerobot_train_bc_on_recorded_demos(tmp_path):
    root = tmp_path / "demos"
    record_dataset(config("modem_planar_push", root, "local/planar_demos", num_episodes=2))
    proc = train(tmp_path, "local/planar_demos", root, "--policy.training_objective=bc")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    ckpt = tmp_path / "out" / "checkpoints" / "last" / "pretrained_model"
    assert (ckpt / "model.safetensors").exists()
    saved = json.loads((ckpt / "config.json").read_text())
    assert saved["type"] == "modem_v2" and saved["output_features"]["action"]["shape"] == [5]
    assert "observation.images.right" in saved["input_features"]


def test_online_writer_stores_depth_as_metres(tmp_path):
    """The engine's online dataset path (EpisodeDatasetWriter + step_frame) with a depth camera."""
    from lerobot_modem.datasets import dataset_features, step_frame
    from lerobot_modem.online.dataset_sync import EpisodeDatasetWriter

    rgb, depth = "observation.images.top", "observation.images.top_depth"
    rng = np.random.default_rng(0)
    images = [
        {rgb: rng.integers(0, 255, (8, 8, 3), np.uint8), depth: rng.integers(0, 255, (8, 8, 1), np.uint8)}
        for _ in range(5)
    ]
    info = {"is_success": False, "safety_violation": False}
    frames = [
        step_frame(im, np.zeros(23), np.zeros(3), 0.0, t == 4, info, "model", "push")
        for t, im in enumerate(images)
    ]
    features = dataset_features({rgb: (8, 8, 3), depth: (8, 8, 1)}, 23, 3)
    EpisodeDatasetWriter(tmp_path / "online", "user/online", features, 12.5, "franka_sim").write_episode(
        frames
    )
    ds = LeRobotDataset("user/online", root=tmp_path / "online", depth_output_unit="m")
    assert ds.fps == 12.5 and ds.meta.depth_keys == [depth]
    (episode,), _ = load_demo_episodes("user/online", tmp_path / "online", [rgb, depth], 1)
    assert np.array_equal(episode.images[depth], np.stack([im[depth] for im in images]))
    assert np.array_equal(episode.images[rgb], np.stack([im[rgb] for im in images]))
