"""The MoDem-V2 dataset format: LeRobotDataset (v3) features, rows, scripted-expert recording and the
dataset cards. Below envs/ and online/ (both use it); it imports neither.

Dataset rows follow LeRobot's convention: row t holds o_t, a_t, `next.reward` r_t (the reward
after a_t), `next.done`, `next.success`, plus the step's safety-violation flag (and, in recorded
sim demos, which monitor raised it).

fps: the tasks run at 12.5 Hz and the datasets store 12.5, not a rounded 12. LeRobot 0.6's
metadata annotates fps as int but only computes with it (`timestamp = frame_index / fps`,
`resolve_delta_timestamps`: i / fps, `check_delta_timestamps` and `get_delta_indices`:
round(ts * fps)), so a float is exact for image (PNG-in-parquet) datasets, and 12 would make every
timestamp 4% wrong. Video encoding is the exception: LeRobot's video writer builds
`Fraction(1, fps)`, which a float breaks, so these datasets are written with `use_videos=False`.

Depth: the envs and robots hand depth to policies as 1-channel uint8 images linear in metres
(`control.depth`). LeRobot 0.6's image writer stores no 1-channel uint8 image, but it has depth
maps: features flagged `is_depth_map`, written as float32 TIFF with `depth_unit` "m" and read back
in metres. Rows store the metres the uint8 encodes (exact round trip: `depth_to_uint8`), so a
dataset says what it holds and `LeRobotDataset` returns metric depth.
"""

from __future__ import annotations

import json
import logging
import re
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np
from lerobot.utils.constants import (
    ACTION,
    DONE,
    OBS_ENV_STATE,
    OBS_IMAGE,
    OBS_IMAGES,
    OBS_STATE,
    REWARD,
    SUCCESS,
)

from lerobot_modem.control.depth import uint8_to_depth

log = logging.getLogger(__name__)

SAFETY = "safety_violation"
SAFETY_KINDS = ("safety_torque_violation", "safety_contact_violation", "safety_velocity_violation")
"""Per-monitor flags (demanded joint torque, robot-world contact force, joint velocity) of the sim's
safety monitor; recorded in demo datasets, where the env provides them."""
BRANCH = "policy_branch"
"""Which part of the agent chose the step's action: 0 the BC actor (seeding, `bc`), 1 the BC
branch of the planner, 2 the model branch, 3 a scripted expert (demos)."""
BRANCH_CODES = {"actor": 0, "bc": 1, "model": 2, "expert": 3}
RECORDING_INFO = "meta/modem_recording.json"
"""Our sidecar in a recorded dataset: seeds of the kept demos, attempts, next free seed."""
CARDS_DIR = Path(__file__).resolve().parent / "datasets_cards"  # package data: ships in the wheel


def dataset_features(
    image_shapes: dict[str, tuple[int, int, int]],
    state_dim: int,
    action_dim: int,
    safety_kinds: bool = False,
    env_state_dim: int = 0,
) -> dict:
    """LeRobotDataset features of a MoDem task episode (images stored as PNG in parquet: small
    CPU datasets need no video decoder). `safety_kinds` adds one flag per safety monitor;
    `env_state_dim` > 0 adds `observation.environment_state` (the sims' privileged object state)."""
    features = {}
    for key, shape in image_shapes.items():
        features[key] = {"dtype": "image", "shape": tuple(shape), "names": ["height", "width", "channels"]}
        if is_depth_shape(shape):
            features[key]["info"] = {"is_depth_map": True, "depth_unit": "m"}
    features[OBS_STATE] = {"dtype": "float32", "shape": (state_dim,), "names": None}
    if env_state_dim:
        features[OBS_ENV_STATE] = {"dtype": "float32", "shape": (env_state_dim,), "names": None}
    features[ACTION] = {"dtype": "float32", "shape": (action_dim,), "names": None}
    features[REWARD] = {"dtype": "float32", "shape": (1,), "names": None}
    features[DONE] = {"dtype": "bool", "shape": (1,), "names": None}
    features[SUCCESS] = {"dtype": "bool", "shape": (1,), "names": None}
    features[SAFETY] = {"dtype": "bool", "shape": (1,), "names": None}
    if safety_kinds:
        for key in SAFETY_KINDS:
            features[key] = {"dtype": "bool", "shape": (1,), "names": None}
    features[BRANCH] = {"dtype": "int64", "shape": (1,), "names": None}
    return features


def step_frame(
    images: dict[str, np.ndarray],
    state: np.ndarray,
    action: np.ndarray,
    reward: float,
    done: bool,
    info: dict,
    branch: str,
    task: str,
    safety_kinds: bool = False,
    env_state: np.ndarray | None = None,
) -> dict:
    """One dataset row (LeRobot's convention: o_t, a_t, r_t after a_t); 1-channel uint8 depth
    images become depth maps in metres. `env_state`: the observation's `environment_state`."""
    frame = {
        **{k: uint8_to_depth(v) if is_depth_shape(v.shape) else v for k, v in images.items()},
        OBS_STATE: np.asarray(state, dtype=np.float32),
        ACTION: np.asarray(action, dtype=np.float32),
        REWARD: np.array([reward], dtype=np.float32),
        DONE: np.array([done]),
        SUCCESS: np.array([bool(info["is_success"])]),
        SAFETY: np.array([bool(info["safety_violation"])]),
        BRANCH: np.array([BRANCH_CODES[branch]], dtype=np.int64),
        "task": task,
    }  # fmt: skip
    if env_state is not None:
        frame[OBS_ENV_STATE] = np.asarray(env_state, dtype=np.float32)
    if safety_kinds:
        for key in SAFETY_KINDS:
            frame[key] = np.array([bool(info[key])])
    return frame


def is_depth_shape(shape: tuple[int, ...]) -> bool:
    """A 1-channel HWC image is a depth image (the envs' and robots' `<cam>_depth`)."""
    return len(shape) == 3 and shape[-1] == 1


def observation_images(obs: dict, image_keys: list[str]) -> dict[str, np.ndarray]:
    """Policy image key -> HWC uint8 frame from a gym observation's `pixels`: a dict of cameras
    (`observation.images.<cam>`), or one array (LeRobot's single-camera `observation.image`)."""
    pixels = obs.get("pixels", {})
    if isinstance(pixels, np.ndarray):
        if image_keys not in ([], [OBS_IMAGE]):
            raise ValueError(
                f"observation: the env gives one camera image ('pixels'); the policy needs {image_keys}"
            )
        return {OBS_IMAGE: pixels} if image_keys else {}
    out = {}
    for key in image_keys:
        cam = key.removeprefix(f"{OBS_IMAGES}.")
        if cam not in pixels:
            raise ValueError(f"observation: the env gives no camera {cam!r} (has {sorted(pixels)})")
        out[key] = pixels[cam]
    return out


@dataclass
class RecordingSummary:
    """What a recording run did (also kept in the dataset's meta/modem_recording.json)."""

    kept_seeds: list[int] = field(default_factory=list)
    attempts: int = 0
    next_seed: int = 0
    violations: int = 0

    @property
    def success_rate(self) -> float:
        return len(self.kept_seeds) / self.attempts if self.attempts else 0.0


def record(
    env: gym.Env,
    expert,
    root: Path,
    repo_id: str,
    image_keys: list[str],
    num_episodes: int,
    seed: int,
    fps: float,
    task_description: str,
    resume: bool = False,
    safety_kinds: bool = False,
    robot_type: str = "franka_sim",
    progress=None,
) -> RecordingSummary:
    """Run the scripted expert on seeded episodes (seed, seed + 1, ...) and write `num_episodes`
    successful ones to a LeRobotDataset at `root` (failed demos are excluded, as in the paper).

    With `resume`, append `num_episodes` more to the dataset at `root`, continuing after the
    seeds it already used. Returns the summary of this run (`read_recording_summary(root)` tells
    what the whole dataset kept); `progress(kept, attempts)` is called after each attempt."""
    from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata

    if num_episodes <= 0:
        raise ValueError(f"num_episodes: expected >= 1, got {num_episodes}")
    root = Path(root)
    obs, _ = env.reset(seed=seed)
    shapes = {k: v.shape for k, v in observation_images(obs, image_keys).items()}
    env_state_dim = obs["environment_state"].shape[0] if "environment_state" in obs else 0
    features = dataset_features(
        shapes, obs["agent_pos"].shape[0], env.action_space.shape[0], safety_kinds, env_state_dim
    )
    previous = read_recording_summary(root) if resume else RecordingSummary(next_seed=seed)
    if resume:
        meta = LeRobotDatasetMetadata(repo_id, root=root)  # checked before the writer opens
        check_same_features(meta.features, features, root)
        if abs(float(meta.fps) - float(fps)) > 1e-9:
            raise ValueError(f"resume {root}: the dataset runs at {meta.fps} fps, the env at {fps}")
        ds = LeRobotDataset.resume(repo_id, root=root)
    else:
        ds = LeRobotDataset.create(
            repo_id=repo_id,
            fps=float(fps),
            features=features,
            root=root,
            use_videos=False,
            robot_type=robot_type,
        )
    summary = RecordingSummary(next_seed=max(seed, previous.next_seed))
    kept = 0
    while kept < num_episodes:
        if summary.attempts >= 5 * num_episodes:
            ds.finalize()
            _write_recording_summary(root, previous, summary)
            raise RuntimeError(
                f"scripted expert: only {kept}/{num_episodes} successful demos in {summary.attempts} tries"
            )
        episode_seed = summary.next_seed
        obs, _ = env.reset(seed=episode_seed)
        expert.reset(episode_seed)
        summary.attempts += 1
        summary.next_seed += 1
        frames, done, success, info = [], False, False, {}
        while not done:
            action = expert.act(env)
            next_obs, reward, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            success = bool(info["is_success"])
            frames.append(
                step_frame(
                    observation_images(obs, image_keys), obs["agent_pos"], action, reward, done, info, "expert",
                    task_description, safety_kinds, obs.get("environment_state"),
                )
            )  # fmt: skip
            obs = next_obs
        if success:
            for frame in frames:
                ds.add_frame(frame)
            ds.save_episode()
            kept += 1
            summary.kept_seeds.append(episode_seed)
            summary.violations += int(info.get("safety_episode_violations", 0))
        if progress is not None:
            progress(kept, summary.attempts)
    ds.finalize()
    _write_recording_summary(root, previous, summary)
    return summary


def check_same_features(existing: dict, expected: dict, root: Path) -> None:
    """Clear error when appending episodes whose features differ from the dataset's."""
    problems = []
    for key in sorted(set(existing) | set(expected)):
        if key in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
            continue
        if key not in existing:
            problems.append(f"{key} is new")
        elif key not in expected:
            problems.append(f"{key} would be missing")
        elif tuple(existing[key]["shape"]) != tuple(expected[key]["shape"]):
            problems.append(
                f"{key} has shape {tuple(existing[key]['shape'])}, the env gives {expected[key]['shape']}"
            )
        elif existing[key]["dtype"] != expected[key]["dtype"]:
            problems.append(f"{key} has dtype {existing[key]['dtype']}, expected {expected[key]['dtype']}")
    if problems:
        raise ValueError(
            f"resume {root}: the dataset's features differ from this env's: {'; '.join(problems)}"
        )


def read_recording_summary(root: Path) -> RecordingSummary:
    """The recording sidecar of a dataset (empty when the dataset was written by someone else)."""
    path = Path(root) / RECORDING_INFO
    if not path.exists():
        return RecordingSummary()
    data = json.loads(path.read_text())
    return RecordingSummary(
        data["kept_seeds"], data["attempts"], data["next_seed"], data.get("violations", 0)
    )


def _write_recording_summary(root: Path, previous: RecordingSummary, new: RecordingSummary) -> None:
    data = {
        "kept_seeds": previous.kept_seeds + new.kept_seeds,
        "attempts": previous.attempts + new.attempts,
        "next_seed": new.next_seed,
        "violations": previous.violations + new.violations,
    }
    (Path(root) / RECORDING_INFO).write_text(json.dumps(data, indent=2) + "\n")


# ---------------------------------------------------------------------------------------------
# dataset cards
# ---------------------------------------------------------------------------------------------


def card_path(name: str) -> Path:
    """datasets_cards/<name>/README.md: a task key for demo datasets, or "online"."""
    path = CARDS_DIR / name / "README.md"
    if not path.exists():
        known = sorted(p.name for p in CARDS_DIR.iterdir()) if CARDS_DIR.is_dir() else []
        raise FileNotFoundError(f"dataset card {name!r}: no {path} (cards: {known})")
    return path


def split_card(text: str) -> tuple[dict, str]:
    """A card's YAML header (as a dict) and its markdown body."""
    import yaml

    match = re.match(r"^---\n(.*?)\n---\n(.*)$", text, flags=re.DOTALL)
    if match is None:
        raise ValueError("dataset card: expected a YAML header between '---' lines")
    return yaml.safe_load(match.group(1)), match.group(2)


def push_with_card(root: Path, repo_id: str, card_text: str, private: bool | None = None) -> None:
    """Push a dataset through LeRobot's `LeRobotDataset.push_to_hub`, with our card.

    LeRobot uploads the folder and then replaces README.md with the card it generates; its
    keyword arguments put our tags, license and description into that card (plus LeRobot's own
    `meta/info.json` summary), so the hub card says what ours says."""
    from lerobot.datasets import LeRobotDataset

    header, body = split_card(card_text)
    tags = [t for t in header.get("tags", []) if t != "LeRobot"]
    LeRobotDataset(repo_id, root=root).push_to_hub(
        tags=tags, license=header.get("license"), private=private, dataset_description=body.strip()
    )
