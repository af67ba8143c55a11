"""Online episodes -> LeRobotDataset, and the hub push path with the hub client faked."""

import fnmatch
import os
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from lerobot_modem.online.dataset_sync import EpisodeDatasetWriter, HubSync, lerobot_push
from lerobot_modem.online.demos import BRANCH, dataset_features, step_frame

KEY = "observation.images.right"


def frames(length: int, offset: int) -> list[dict]:
    out = []
    for t in range(length):
        info = {"is_success": t == length - 1, "safety_violation": t == 2}
        image = np.full((16, 16, 3), (offset + t) % 255, np.uint8)
        state = np.full(23, offset + t, np.float32)
        out.append(
            step_frame(
                {KEY: image},
                state,
                np.zeros(5, np.float32),
                float(t > 3),
                t == length - 1,
                info,
                "model",
                "push",
            )
        )
    return out


def writer(root: Path) -> EpisodeDatasetWriter:
    return EpisodeDatasetWriter(
        root, "user/online", dataset_features({KEY: (16, 16, 3)}, 23, 5), 12.5, "franka_sim"
    )


def test_each_episode_leaves_a_loadable_dataset(tmp_path):
    from lerobot.datasets import LeRobotDataset

    w = writer(tmp_path / "ds")
    for i in range(3):
        assert w.write_episode(frames(6, 10 * i)) == i + 1
        ds = LeRobotDataset("user/online", root=tmp_path / "ds", video_backend="pyav")
        assert ds.meta.total_episodes == i + 1 and len(ds) == 6 * (i + 1)
    item = ds[13]
    assert int(item[BRANCH]) == 2 and float(item["observation.state"][0]) == 21.0
    assert {"next.reward", "next.done", "next.success", "safety_violation", BRANCH} <= set(ds.meta.features)
    with pytest.raises(ValueError, match="at least one frame"):
        w.write_episode([])


KILLED_WRITER = """
import os, signal, sys
from pathlib import Path
import lerobot.datasets.lerobot_dataset as lerobot_dataset
from tests.online.test_dataset_sync import frames, writer

w = writer(Path(sys.argv[1]))
w.write_episode(frames(6, 0))
w.write_episode(frames(6, 10))
# LeRobot has written info.json with 3 episodes but not yet closed its parquet writers: the
# instant where a kill used to leave a footer-less data file in the live dataset.
lerobot_dataset.LeRobotDataset.finalize = lambda self: os.kill(os.getpid(), signal.SIGKILL)
w.write_episode(frames(6, 20))
"""


def test_a_kill_during_a_write_leaves_the_previous_episodes_loadable(tmp_path):
    from lerobot.datasets import LeRobotDataset

    root = tmp_path / "ds"
    repo = Path(__file__).resolve().parents[2]
    done = subprocess.run([sys.executable, "-c", KILLED_WRITER, str(root)], cwd=repo, capture_output=True)
    assert done.returncode == -9, done.stderr.decode()[-2000:]
    ds = LeRobotDataset("user/online", root=root, video_backend="pyav")
    assert ds.meta.total_episodes == 2 and len(ds) == 12
    assert float(ds[11]["observation.state"][0]) == 15.0
    # The next run goes on from the last complete version and clears the killed attempt.
    assert writer(root).write_episode(frames(6, 30)) == 3
    ds = LeRobotDataset("user/online", root=root, video_backend="pyav")
    assert len(ds) == 18 and float(ds[17]["observation.state"][0]) == 35.0
    assert sorted(p.name for p in (tmp_path / ".ds.versions").iterdir()) == ["000003"]


def test_a_plain_dataset_folder_is_adopted_and_other_folders_refused(tmp_path):
    from lerobot.datasets import LeRobotDataset

    w = writer(tmp_path / "ds")
    w.write_episode(frames(6, 0))
    plain = tmp_path / "plain"
    shutil.copytree(tmp_path / "ds", plain)  # a real folder, as LeRobot itself would leave it
    assert writer(plain).write_episode(frames(6, 10)) == 2 and plain.is_symlink()
    assert len(LeRobotDataset("user/online", root=plain, video_backend="pyav")) == 12
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="dataset.root=.*not a LeRobotDataset"):
        writer(tmp_path / "other").write_episode(frames(6, 0))
    assert (tmp_path / "other" / "notes.txt").read_text() == "mine"
    assert os.path.islink(tmp_path / "ds")


class FakeHub:
    """Stands in for the hub's side of HfApi: uploads land in a local folder."""

    def __init__(self, remote: Path, failures: int = 0):
        self.remote, self.failures, self.uploads = remote, failures, 0
        self.lock = threading.Lock()

    def api(self):
        hub = self

        class FakeHfApi:
            def __init__(self, *args, **kwargs):
                pass

            def create_repo(self, repo_id, **kwargs):
                (hub.remote / repo_id).mkdir(parents=True, exist_ok=True)

            def upload_folder(self, repo_id, folder_path, ignore_patterns=None, **kwargs):
                with hub.lock:
                    if hub.failures > 0:
                        hub.failures -= 1
                        raise ConnectionError("hub unreachable")
                    hub.uploads += 1
                root = Path(folder_path)
                for path in root.rglob("*"):
                    rel = path.relative_to(root).as_posix()
                    if path.is_file() and not any(
                        fnmatch.fnmatch(rel, p + "*") for p in ignore_patterns or []
                    ):
                        target = hub.remote / repo_id / rel
                        target.parent.mkdir(parents=True, exist_ok=True)
                        shutil.copy2(path, target)

            def delete_tag(self, *args, **kwargs):
                pass

            def create_tag(self, *args, **kwargs):
                pass

        return FakeHfApi


@pytest.fixture
def fake_hub(tmp_path, monkeypatch):
    import huggingface_hub.repocard
    import lerobot.datasets.lerobot_dataset as lerobot_dataset

    hub = FakeHub(tmp_path / "remote")
    monkeypatch.setattr(lerobot_dataset, "HfApi", hub.api())
    monkeypatch.setattr(
        huggingface_hub.repocard.RepoCard,
        "push_to_hub",
        lambda card, repo_id, **kw: (hub.remote / repo_id / "README.md").write_text(str(card)),
    )
    return hub


def pushed_files_match(local: Path, remote: Path) -> bool:
    files = [p for p in local.rglob("*") if p.is_file()]
    return all((remote / p.relative_to(local)).read_bytes() == p.read_bytes() for p in files)


def test_pushed_files_match_the_dataset(tmp_path, fake_hub):
    w = writer(tmp_path / "ds")
    sync = HubSync(w, every=2, push=lerobot_push("user/online", None), staging=tmp_path / "stage")
    for i in range(4):
        sync.episode_written(w.write_episode(frames(6, 10 * i)))
    assert sync.flush(4, timeout=60)
    sync.close()
    remote = fake_hub.remote / "user/online"
    assert pushed_files_match(tmp_path / "ds", remote)
    assert (remote / "README.md").exists() and sync.pushed_episodes == 4


def test_a_failed_push_is_retried_and_nothing_is_lost(tmp_path, fake_hub):
    fake_hub.failures = 2
    w = writer(tmp_path / "ds")
    sync = HubSync(
        w, every=1, push=lerobot_push("user/online", None), staging=tmp_path / "stage", retry_seconds=0.05
    )
    for i in range(3):
        sync.episode_written(w.write_episode(frames(6, 10 * i)))  # never blocks on the failing hub
    assert sync.flush(3, timeout=60)
    sync.close()
    assert sync.failures == 2 and fake_hub.failures == 0
    assert pushed_files_match(tmp_path / "ds", fake_hub.remote / "user/online")


def test_push_every_must_be_positive(tmp_path):
    with pytest.raises(ValueError, match="push_every"):
        HubSync(writer(tmp_path / "ds"), every=0, push=lambda folder: None, staging=tmp_path / "s")
