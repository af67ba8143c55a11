"""Online episodes -> a LeRobotDataset on disk, and background pushes of it to the hub.

Crash safety: every episode is written in its own resume/save/finalize cycle, which adds new
parquet files and rewrites only the small metadata, so a run killed between episodes leaves a
loadable dataset, and a run killed during a write loses at most the episode being written.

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


class EpisodeDatasetWriter:
    def __init__(self, root: Path, repo_id: str, features: dict, fps: float, robot_type: str) -> None:
        self.root, self.repo_id, self.features = Path(root), repo_id, features
        self.fps, self.robot_type = float(fps), robot_type  # 12.5 Hz stays 12.5 (lerobot_modem.datasets)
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
            if self.exists:
                ds = LeRobotDataset.resume(self.repo_id, root=self.root, video_backend="pyav")
            else:
                ds = LeRobotDataset.create(
                    repo_id=self.repo_id, fps=self.fps, features=self.features, root=self.root,
                    use_videos=False, robot_type=self.robot_type, video_backend="pyav",
                )  # fmt: skip
            for frame in frames:
                ds.add_frame(frame)
            ds.save_episode()
            ds.finalize()
            return ds.meta.total_episodes

    def snapshot(self, target: Path) -> Path:
        """A consistent copy of the dataset folder: data files are hard links (never rewritten in
        place), metadata files are copied (rewritten at every episode)."""

        def link_or_copy(src: str, dst: str) -> None:
            if src.endswith((".parquet", ".mp4")) and "meta" not in Path(src).relative_to(self.root).parts:
                os.link(src, dst)
            else:
                shutil.copy2(src, dst)

        with self.lock:
            shutil.rmtree(target, ignore_errors=True)
            shutil.copytree(self.root, target, copy_function=link_or_copy)
        return target


def lerobot_push(repo_id: str, private: bool | None) -> Callable[[Path], None]:
    """The real push path: LeRobot's `LeRobotDataset.push_to_hub` on a snapshot folder."""

    def push(folder: Path) -> None:
        from lerobot.datasets import LeRobotDataset

        LeRobotDataset(repo_id, root=folder, video_backend="pyav").push_to_hub(private=private)

    return push


class HubSync:
    """Push the online dataset every `every` episodes from a background thread, with retries."""

    def __init__(
        self,
        writer: EpisodeDatasetWriter,
        every: int,
        push: Callable[[Path], None],
        staging: Path,
        retry_seconds: float = 30.0,
        max_retry_seconds: float = 600.0,
    ) -> None:
        if every <= 0:
            raise ValueError(f"push_every: expected > 0 episodes, got {every}")
        self.writer, self.every, self.push_fn, self.staging = writer, every, push, Path(staging)
        self.retry_seconds, self.max_retry_seconds = retry_seconds, max_retry_seconds
        self.pushed_episodes = 0
        self.failures = 0
        self._wanted = 0  # episodes the next push must cover
        self._cond = threading.Condition()
        self._stop = False
        self._thread = threading.Thread(target=self._loop, name="modem-hub-sync", daemon=True)
        self._thread.start()

    def episode_written(self, total_episodes: int) -> None:
        """Called by the control loop after each episode; returns at once."""
        with self._cond:
            if total_episodes - self.pushed_episodes >= self.every:
                self._wanted = max(self._wanted, total_episodes)
                self._cond.notify()

    def _loop(self) -> None:
        delay = self.retry_seconds
        while True:
            with self._cond:
                while not self._stop and self._wanted <= self.pushed_episodes:
                    self._cond.wait()
                if self._stop and self._wanted <= self.pushed_episodes:
                    return
                wanted = self._wanted
            try:
                folder = self.writer.snapshot(self.staging)
                self.push_fn(folder)
            except Exception as err:  # the network, the hub, credentials: retried, never fatal
                self.failures += 1
                log.warning("hub push of %d episodes failed (%s); retrying in %.0f s", wanted, err, delay)
                with self._cond:
                    self._cond.wait(timeout=delay)
                    if self._stop:
                        return
                delay = min(delay * 2, self.max_retry_seconds)
                continue
            delay = self.retry_seconds
            with self._cond:
                self.pushed_episodes = max(self.pushed_episodes, wanted)
            log.info("pushed %d online episodes to the hub", wanted)

    def flush(self, total_episodes: int, timeout: float) -> bool:
        """Ask for a final push of everything and wait up to `timeout` s; True if it went out."""
        with self._cond:
            self._wanted = max(self._wanted, total_episodes)
            self._cond.notify()
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.pushed_episodes >= total_episodes:
                return True
            time.sleep(0.05)
        return False

    def close(self) -> None:
        with self._cond:
            self._stop = True
            self._cond.notify()
        self._thread.join(timeout=5)
