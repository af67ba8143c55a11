"""Reward labelling of recorded datasets (what runs after lerobot-record), on rendered frames."""

from __future__ import annotations

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_modem.rewards import mean_uv
from lerobot_modem.rewards.labelling import LabelConfig, label_dataset
from lerobot_modem.robots import PROPRIOCEPTION_NAMES
from tests.rewards.scenes import Scene
from tests.rewards.test_detectors import BLOCK_COLOUR, PUSH_GOAL, SIZE

TABLE_Z = 0.824


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Two episodes as lerobot-record writes them: the block pushed onto the goal, then not."""
    root = tmp_path_factory.mktemp("recorded") / "push"
    features = {
        "observation.images.right": {
            "dtype": "image",
            "shape": (SIZE, SIZE, 3),
            "names": ["height", "width", "channels"],
        },
        "observation.state": {"dtype": "float32", "shape": (23,), "names": list(PROPRIOCEPTION_NAMES)},
        "action": {"dtype": "float32", "shape": (5,), "names": ["x", "y", "z", "yaw_cos", "yaw_sin"]},
    }
    dataset = LeRobotDataset.create("local/push", fps=12, features=features, root=root, use_videos=False)
    scene = Scene("planar_push")
    z_index = PROPRIOCEPTION_NAMES.index("tcp.z")
    tracks = [np.concatenate((np.linspace(0.28, -0.1, 10), np.full(6, -0.1))), np.full(8, 0.28)]
    heights = [np.concatenate((np.full(5, 1.0), np.full(5, 0.86), np.linspace(0.9, 1.1, 6))), np.full(8, 1.0)]
    for ys, zs in zip(tracks, heights, strict=True):
        for y, z in zip(ys, zs, strict=True):
            scene.place_object([0.48, y, 0.845])
            state = np.zeros(23, np.float32)
            state[z_index] = z
            dataset.add_frame(
                {
                    "observation.images.right": scene.render("right", SIZE),
                    "observation.state": state,
                    "action": np.zeros(5, np.float32),
                    "task": "push",
                }
            )
        dataset.save_episode()
    dataset.finalize()
    mask = scene.region_mask("right", PUSH_GOAL, 0.02, 0.015, SIZE)
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    scene.close()
    return root, [int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1]


def labelled_rewards(path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    table = LeRobotDataset("local/labelled", root=path).hf_dataset.with_format("numpy")
    return (
        np.asarray(table["episode_index"]),
        np.asarray(table["next.reward"]).reshape(-1),
        np.asarray(table["next.done"]).reshape(-1),
    )


def test_push_rewards_from_the_colour_detector(recorded, tmp_path):
    root, window = recorded
    target_uv = [float(v) for v in mean_uv(BLOCK_COLOUR, np.ones((1, 1), bool))]
    label_dataset(
        LabelConfig(
            repo_id="local/push",
            root=str(root),
            output_dir=str(tmp_path / "out"),
            output_repo_id="local/labelled",
            task="planar_push",
            camera="right",
            mask=window,
            target_uv=target_uv,
        )
    )
    episode, reward, done = labelled_rewards(tmp_path / "out")
    first = reward[episode == 0]
    assert first[:5].sum() == 0 and np.all(first[-6:] == 1.0)
    assert reward[episode == 1].sum() == 0
    assert done.sum() == 2 and done[episode == 0][-1] and done[episode == 1][-1]


def test_pick_rewards_back_filled_from_the_recorded_height(recorded, tmp_path):
    root, _ = recorded
    label_dataset(
        LabelConfig(
            repo_id="local/push",
            root=str(root),
            output_dir=str(tmp_path / "out"),
            output_repo_id="local/labelled",
            task="bin_pick",
            success=[True, True],
            table_z=TABLE_Z,
        )
    )
    episode, reward, _ = labelled_rewards(tmp_path / "out")
    assert reward[episode == 0].tolist() == [0.0] * 11 + [1.0] * 5  # after the last step below 10 cm
    assert np.all(reward[episode == 1] == 1.0)  # never went down: lifted all along


def test_label_errors_name_the_field(recorded, tmp_path):
    root, window = recorded
    base = {"repo_id": "local/push", "root": str(root), "output_dir": str(tmp_path / "x")}
    with pytest.raises(ValueError, match="success must give one verdict per episode \\(2 episodes"):
        label_dataset(LabelConfig(**base, task="bin_pick", success=[True]))
    with pytest.raises(ValueError, match="camera must name a recorded camera"):
        label_dataset(
            LabelConfig(**base, task="planar_push", camera="left", mask=window, target_uv=[1.0, 0.0])
        )
    with pytest.raises(ValueError, match="observation.state .* has no \\['tf_mcp.pos'"):
        label_dataset(LabelConfig(**base, task="in_hand_reorient", success=[True, False]))
    with pytest.raises(ValueError, match="task must be one of"):
        label_dataset(LabelConfig(**base, task="stacking"))
