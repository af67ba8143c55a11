"""Online episodes -> LeRobotDataset, and the hub push path with the hub faked at its HTTP boundary."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import httpx
import numpy as np
import pytest

from lerobot_modem.datasets import BRANCH, dataset_features, step_frame
from lerobot_modem.online.dataset_sync import EpisodeDatasetWriter, HubSync, lerobot_push
from tests.online.fake_hub import FakeHub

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


@pytest.fixture
def datasets_cache(tmp_path, monkeypatch) -> Path:
    """`datasets`' Arrow cache (HF_DATASETS_CACHE) in a fresh folder of the test's own."""
    import datasets

    cache = tmp_path / "hf_datasets_cache"
    monkeypatch.setattr(datasets.config, "HF_DATASETS_CACHE", cache)
    return cache


def assert_nothing_cached(cache: Path) -> None:
    assert list(cache.glob("parquet/default-*")) == [] and list(cache.glob("*.lock")) == []


def test_a_write_loads_one_episode_metadata_file_however_many_episodes(tmp_path, monkeypatch, datasets_cache):
    """Each resumed write starts a new meta/episodes file; LeRobot's resume loads all of them
    (into a new Arrow cache each time), so the staging copy holds only the last one while
    LeRobot writes, and gets the others after. The dataset must come out whole."""
    import lerobot.datasets.dataset_metadata as dataset_metadata
    from lerobot.datasets import LeRobotDataset

    seen = []
    load_episodes = dataset_metadata.load_episodes

    def counting_load(root: Path):
        seen.append(len(list((Path(root) / "meta" / "episodes").glob("*/*.parquet"))))
        return load_episodes(root)

    w = writer(tmp_path / "ds")
    # Three episodes in one metadata file first, as LeRobot's recorder leaves a demo dataset.
    plain = LeRobotDataset.create(
        repo_id="user/online", fps=12.5, features=w.features, root=tmp_path / "ds",
        use_videos=False, robot_type="franka_sim", video_backend="pyav",
    )  # fmt: skip
    for i in range(3):
        for frame in frames(6, 10 * i):
            plain.add_frame(frame)
        plain.save_episode()
    plain.finalize()
    monkeypatch.setattr(dataset_metadata, "load_episodes", counting_load)
    for i in range(3, 7):
        assert w.write_episode(frames(6, 10 * i)) == i + 1
    assert seen == [1, 1, 1, 1]
    # ... and the Arrow cache `datasets` made of each staging file is gone with it.
    assert_nothing_cached(datasets_cache)
    monkeypatch.undo()
    ds = LeRobotDataset("user/online", root=tmp_path / "ds", video_backend="pyav")
    assert len(list((tmp_path / "ds" / "meta" / "episodes").glob("*/*.parquet"))) == 5
    assert ds.meta.total_episodes == 7 and len(ds) == 42
    for i in range(7):
        ep = ds.meta.episodes[i]
        span = (ep["episode_index"], ep["dataset_from_index"], ep["dataset_to_index"])
        assert span == (i, 6 * i, 6 * i + 6)
        first = ds[6 * i]
        assert int(first["episode_index"]) == i and float(first["observation.state"][0]) == 10 * i
        assert float(ds[6 * i + 5]["observation.state"][0]) == 10 * i + 5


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


REPO = "user/online"


def assert_hub_holds_the_dataset(hub: FakeHub, local: Path) -> None:
    """The hub's main branch has exactly the dataset's files, byte for byte, plus a dataset card
    describing the same dataset, and LeRobot's codebase-version tag is on the last commit."""
    from lerobot.datasets.dataset_metadata import CODEBASE_VERSION

    folder = local.resolve()  # the dataset root is a link to the current version's folder
    expected = {p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*") if p.is_file()}
    assert any(k.startswith("data/") for k in expected) and "meta/info.json" in expected
    remote = hub.files(REPO)
    card = remote.pop("README.md").decode()
    assert sorted(remote) == sorted(expected)
    assert [k for k in expected if remote[k] != expected[k]] == []
    episodes = json.loads(expected["meta/info.json"])["total_episodes"]
    assert "LeRobot" in card and f'"total_episodes": {episodes}' in card
    repo = hub.repo(REPO)
    assert repo.tags == {CODEBASE_VERSION: repo.head}


def test_pushed_files_match_the_dataset(tmp_path, fake_hub, datasets_cache):
    w = writer(tmp_path / "ds")
    sync = HubSync.for_dataset(w, every=2, push=lerobot_push(REPO, None), staging=tmp_path / "stage")
    for i in range(4):
        sync.written(w.write_episode(frames(6, 10 * i)))
    assert sync.flush(4, timeout=60)
    sync.close()
    assert sync.pushed == 4 and sync.failures == 0
    # A push reads the snapshot's metadata, not its frames, and leaves nothing in the `datasets`
    # cache (a full load cached a copy of all frames per push: O(episodes^2) disk over a run).
    assert_nothing_cached(datasets_cache)
    assert_hub_holds_the_dataset(fake_hub, tmp_path / "ds")
    # The hub API calls LeRobot's push_to_hub makes, through huggingface_hub, to the fake.
    assert {
        "POST /api/repos/create",
        "POST /api/datasets/user/online/preupload/main",
        "POST /api/datasets/user/online/commit/main",
        "POST /api/validate-yaml",
        "DELETE /api/datasets/user/online/tag/v3.0",
        "POST /api/datasets/user/online/tag/main",
    } <= set(fake_hub.requests)


def test_a_failed_push_is_retried_and_nothing_is_lost(tmp_path, fake_hub):
    # The first push cannot reach the hub: the connection fails on its first request
    # (create_repo). The second gets its data commit answered 503 once, which huggingface_hub
    # itself retries a second later, and then has its dataset card's commit refused with a 503,
    # which create_commit does not retry: the push raises with the hub half updated. Both failed
    # pushes must be retried by HubSync, and the hub must end up with everything.
    fake_hub.fail("create_repo", httpx.ConnectError)
    fake_hub.fail("commit", 503, adding="meta/info.json")
    fake_hub.fail("commit", 503, adding="README.md")
    w = writer(tmp_path / "ds")
    sync = HubSync.for_dataset(
        w, every=1, push=lerobot_push(REPO, None), staging=tmp_path / "stage", retry_seconds=0.05
    )
    for i in range(3):
        sync.written(w.write_episode(frames(6, 10 * i)))  # never blocks on the failing hub
    assert sync.flush(3, timeout=60)
    sync.close()
    assert fake_hub.injected == 3 and sync.failures == 2
    assert_hub_holds_the_dataset(fake_hub, tmp_path / "ds")


def test_push_every_must_be_positive(tmp_path):
    with pytest.raises(ValueError, match="push_every"):
        HubSync.for_dataset(
            writer(tmp_path / "ds"), every=0, push=lambda folder: None, staging=tmp_path / "s"
        )
