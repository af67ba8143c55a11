"""Online episodes -> a LeRobotDataset on disk, and background pushes of it to the hub.

Crash safety: `root` is a symbolic link to one complete version of the dataset. Each episode is
written by LeRobot's own resume/save/finalize into a staging copy of the current version (the
write-once parquet files are hard links, so the copy costs metadata only), flushed to disk, and
made current by atomically replacing the link. LeRobot keeps its parquet writers open until
`finalize()` and rewrites info.json in place, so writing into the live folder would leave a
footer-less file or a half-written info.json behind a kill; with the swap, a run killed at any
instant leaves the previous version, loadable, and loses at most the episode being written.

Constant cost per episode: each resumed write starts a new episode-metadata file, and
`LeRobotDataset.resume` loads every such file through `datasets.Dataset.from_parquet`, which
converts them into a new Arrow cache under `HF_DATASETS_CACHE` each time: O(episodes) time and
cache per write, O(episodes^2) disk over a run (3.2 s and 430 KB per write at 200 episodes of
50 frames, `scripts/bench_dataset_write.py`). The writer needs only the last episode's row (where
the next data and metadata files start; LeRobot's batched video encoding, never used here, is
the one part that reads earlier rows), so the staging copy gets the older metadata files after
LeRobot has written the new episode, and the Arrow cache of the one file it loaded is deleted.

Hub sync: every `every` episodes a snapshot of the folder (hard links to the parquet/video files,
copies of the metadata) is pushed by a background thread through LeRobot's own
`LeRobotDataset.push_to_hub`. A failed or slow push never blocks the control loop; it is retried
with backoff and the next push carries everything written in between, so nothing is lost.
"""

from __future__ import annotations

import logging
import os
import shutil
import threading
import time
from collections.abc import Callable
from pathlib import Path

log = logging.getLogger(__name__)


# Files LeRobot writes once and never rewrites (a resumed dataset starts new data/episode files).
WRITE_ONCE = (".parquet", ".mp4")


def _write_once(path: Path, root: Path) -> bool:
    rel = path.relative_to(root).parts
    return path.name.endswith(WRITE_ONCE) and (
        rel[0] in ("data", "videos") or rel[:2] == ("meta", "episodes")
    )


def _drop_arrow_cache(episodes) -> None:
    """Delete the Arrow cache `datasets` built for the episode metadata LeRobot loaded from a
    staging copy or a push snapshot (`meta.episodes`; None for a dataset without episodes):
    <HF_DATASETS_CACHE>/parquet/default-<id of its files>/..., keyed by those files, it is never
    read again, and would leave ~75 KB per write in the user's cache. Anything not laid out so is
    left alone."""
    import datasets

    if episodes is None:
        return
    cache_root = Path(datasets.config.HF_DATASETS_CACHE).resolve()
    for entry in episodes.cache_files:
        build = Path(entry["filename"]).resolve().parents[2]
        if build.name.startswith("default-") and build.parent == cache_root / "parquet":
            shutil.rmtree(build, ignore_errors=True)
            for lock in cache_root.glob(f"*_parquet_{build.name}_*.lock"):  # its (empty) file lock
                lock.unlink(missing_ok=True)


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class EpisodeDatasetWriter:
    def __init__(self, root: Path, repo_id: str, features: dict, fps: float, robot_type: str) -> None:
        self.root, self.repo_id, self.features = Path(root), repo_id, features
        self.fps, self.robot_type = float(fps), robot_type  # 12.5 Hz stays 12.5 (lerobot_modem.datasets)
        self.versions = self.root.parent / f".{self.root.name}.versions"
        self.lock = threading.Lock()

    @property
    def exists(self) -> bool:
        return (self.root / "meta" / "info.json").exists()

    def write_episode(self, frames: list[dict]) -> int:
        """Append one episode (frames in LeRobot's add_frame format); returns the episode count."""
        from lerobot.datasets import LeRobotDataset

        if not frames:
            raise ValueError("write_episode: an episode needs at least one frame")
        with self.lock:
            current = self._adopt()
            self.versions.mkdir(parents=True, exist_ok=True)
            stage = self.versions / "staging"
            shutil.rmtree(stage, ignore_errors=True)  # what a killed write left behind
            held_back: list[Path] = []
            if current is not None:
                held_back = self._copy(current, stage, hold_back_episode_metadata=True)
                ds = LeRobotDataset.resume(self.repo_id, root=stage, video_backend="pyav")
            else:
                ds = LeRobotDataset.create(
                    repo_id=self.repo_id, fps=self.fps, features=self.features, root=stage,
                    use_videos=False, robot_type=self.robot_type, video_backend="pyav",
                )  # fmt: skip
            for frame in frames:
                ds.add_frame(frame)
            ds.save_episode()
            ds.finalize()
            total = ds.meta.total_episodes
            for rel in held_back:  # a name LeRobot wrote meanwhile would fail here, never be replaced
                os.link(current / rel, stage / rel)
            _drop_arrow_cache(ds.meta.episodes)
            for path in stage.rglob("*"):  # on disk before it becomes current (power loss too)
                if path.is_file() and path.stat().st_nlink == 1:
                    _fsync(path)
            version = self.versions / f"{total:06d}"  # one episode more than `current`, never it
            shutil.rmtree(version, ignore_errors=True)  # an earlier attempt that never became current
            os.rename(stage, version)
            self._point_to(version)
            if current is not None and current.parent == self.versions:
                shutil.rmtree(current, ignore_errors=True)
            return total

    def _adopt(self) -> Path | None:
        """The current version's folder; a plain dataset folder at `root` (written before
        versioning, or by hand) is moved into the versions first."""
        if self.root.is_symlink():
            return self.root.resolve() if self.exists else None
        if not self.root.exists():
            return None
        if not self.exists:
            raise FileExistsError(
                f"dataset.root={self.root} exists but is not a LeRobotDataset (no meta/info.json); "
                "choose an empty or new folder"
            )
        self.versions.mkdir(parents=True, exist_ok=True)
        legacy = self.versions / "adopted"
        os.rename(self.root, legacy)
        self._point_to(legacy)
        return legacy

    def _point_to(self, version: Path) -> None:
        link = self.root.parent / f".{self.root.name}.link"
        link.unlink(missing_ok=True)
        os.symlink(os.path.relpath(version, self.root.parent), link)  # relative: the run folder can move
        os.replace(link, self.root)
        _fsync(self.root.parent)

    def _copy(self, source: Path, target: Path, hold_back_episode_metadata: bool = False) -> list[Path]:
        """Copy `source` to `target`, write-once files as hard links. With
        `hold_back_episode_metadata`, every episode-metadata file but the last (in the order
        LeRobot reads them: its `episodes[-1]` is that file's last row) is left out; their paths
        relative to `source` are returned, for the caller to link in afterwards."""
        from lerobot.datasets.utils import EPISODES_DIR

        held_back: list[Path] = []
        if hold_back_episode_metadata:  # sorted as LeRobot's load_nested_dataset reads them
            files = sorted((source / EPISODES_DIR).glob("*/*.parquet"))
            held_back = [path.relative_to(source) for path in files[:-1]]
        skip = {str(source / rel) for rel in held_back}

        def link_or_copy(src: str, dst: str) -> None:
            if _write_once(Path(src), source):
                os.link(src, dst)
            else:
                shutil.copy2(src, dst)

        def ignore(folder: str, names: list[str]) -> set[str]:
            return {name for name in names if os.path.join(folder, name) in skip}

        shutil.copytree(source, target, copy_function=link_or_copy, ignore=ignore if skip else None)
        return held_back

    def snapshot(self, target: Path) -> Path:
        """A consistent copy of the current version (write-once files as hard links)."""
        with self.lock:
            shutil.rmtree(target, ignore_errors=True)
            self._copy(self.root.resolve(), target)
        return target


def lerobot_push(repo_id: str, private: bool | None) -> Callable[[Path], None]:
    """The real push path: LeRobot's `LeRobotDataset.push_to_hub` on a snapshot folder.

    The dataset is opened by `LeRobotDataset.resume`, which reads the metadata only: the push
    uploads the folder and needs nothing else. Opened for reading, LeRobot would convert every
    frame of the snapshot into a new Arrow cache under `HF_DATASETS_CACHE` at each push; the
    metadata's own cache is deleted after the push."""

    def push(folder: Path) -> None:
        from lerobot.datasets import LeRobotDataset

        ds = LeRobotDataset.resume(repo_id, root=folder, video_backend="pyav")
        try:
            ds.push_to_hub(private=private)
        finally:
            ds.finalize()  # writes nothing: no episode was added
            _drop_arrow_cache(ds.meta.episodes)

    return push


class HubSync:
    """Push a folder to the hub every `every` new items (episodes of the online dataset,
    checkpoints of the online policy) from a background thread, with retries.

    `snapshot()` returns the folder to push (a consistent copy of what has been written so far);
    `push(folder)` sends it. The control loop only calls `written(total)`, which returns at once;
    a failed push is retried with backoff, and the next push carries everything written since."""

    def __init__(
        self,
        snapshot: Callable[[], Path],
        every: int,
        push: Callable[[Path], None],
        what: str = "online episodes",
        retry_seconds: float = 30.0,
        max_retry_seconds: float = 600.0,
    ) -> None:
        if every <= 0:
            raise ValueError(f"push_every: expected > 0 {what}, got {every}")
        self.snapshot, self.every, self.push_fn, self.what = snapshot, every, push, what
        self.retry_seconds, self.max_retry_seconds = retry_seconds, max_retry_seconds
        self.pushed = 0
        self.failures = 0
        self._wanted = 0  # items the next push must cover
        self._cond = threading.Condition()
        self._stop = False
        self._thread = threading.Thread(target=self._loop, name="modem-hub-sync", daemon=True)
        self._thread.start()

    @classmethod
    def for_dataset(
        cls, writer: EpisodeDatasetWriter, every: int, push: Callable[[Path], None], staging: Path, **kwargs
    ) -> HubSync:
        """The online dataset's sync: hard-link snapshots of its current version."""
        return cls(lambda: writer.snapshot(Path(staging)), every, push, "online episodes", **kwargs)

    def written(self, total: int) -> None:
        """Called by the control loop after each new item; returns at once."""
        with self._cond:
            if total - self.pushed >= self.every:
                self._wanted = max(self._wanted, total)
                self._cond.notify()

    def _loop(self) -> None:
        delay = self.retry_seconds
        while True:
            with self._cond:
                while not self._stop and self._wanted <= self.pushed:
                    self._cond.wait()
                if self._stop and self._wanted <= self.pushed:
                    return
                wanted = self._wanted
            try:
                self.push_fn(self.snapshot())
            except Exception as err:  # the network, the hub, credentials: retried, never fatal
                self.failures += 1
                log.warning(
                    "hub push of %d %s failed (%s); retrying in %.0f s", wanted, self.what, err, delay
                )
                with self._cond:
                    self._cond.wait(timeout=delay)
                    if self._stop:
                        return
                delay = min(delay * 2, self.max_retry_seconds)
                continue
            delay = self.retry_seconds
            with self._cond:
                self.pushed = max(self.pushed, wanted)
            log.info("pushed %d %s to the hub", wanted, self.what)

    def flush(self, total: int, timeout: float) -> bool:
        """Ask for a final push of everything and wait up to `timeout` s; True if it went out."""
        with self._cond:
            self._wanted = max(self._wanted, total)
            self._cond.notify()
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.pushed >= total:
                return True
            time.sleep(0.05)
        return False

    def close(self) -> None:
        with self._cond:
            self._stop = True
            self._cond.notify()
        self._thread.join(timeout=5)
