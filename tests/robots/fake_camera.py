"""A LeRobot camera that produces frames from a background thread and can be made to stall.

It stands in for a RealSense in the robot tests: same `read_latest(max_age_ms)` /
`read_latest_depth(max_age_ms)` contract (TimeoutError for a stale frame), so the robot's stall
handling is exercised through LeRobot's camera interface.
"""

from __future__ import annotations

import threading
import time

import numpy as np
from lerobot.cameras import Camera

from tests.robots.config_fake_camera import FakeCameraConfig


class FakeCamera(Camera):
    def __init__(self, config: FakeCameraConfig) -> None:
        super().__init__(config)
        self.config = config
        self._latest: tuple[float, np.ndarray] | None = None
        self._stalled = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.frame_fn = None  # optional () -> (H, W, 3) uint8: what the camera sees right now

    @property
    def is_connected(self) -> bool:
        return self._thread is not None

    @staticmethod
    def find_cameras() -> list[dict]:
        return []

    def connect(self, warmup: bool = True) -> None:
        self._thread = threading.Thread(target=self._produce, daemon=True)
        self._thread.start()
        while self._latest is None:
            time.sleep(0.005)

    def stall(self) -> None:
        """Stop delivering frames (a USB hiccup, a crashed driver)."""
        self._stalled.set()

    def _produce(self) -> None:
        count = 0
        while not self._stop.is_set():
            if not self._stalled.is_set():
                if self.frame_fn is not None:
                    frame = self.frame_fn()
                else:
                    frame = np.full((self.height, self.width, 3), count % 256, dtype=np.uint8)
                self._latest = (time.monotonic(), frame)
                count += 1
            time.sleep(1.0 / self.fps)

    def _fresh(self, max_age_ms: float) -> np.ndarray:
        stamp, frame = self._latest
        age_ms = (time.monotonic() - stamp) * 1e3
        if age_ms > max_age_ms:
            raise TimeoutError(f"{self} latest frame is {age_ms:.0f} ms old (max {max_age_ms} ms)")
        return frame

    def read(self) -> np.ndarray:
        return self._fresh(1e9)

    def async_read(self, timeout_ms: float = 200) -> np.ndarray:
        return self._fresh(timeout_ms)

    def read_latest(self, max_age_ms: int = 500) -> np.ndarray:
        return self._fresh(max_age_ms)

    def read_latest_depth(self, max_age_ms: int = 500) -> np.ndarray:
        self._fresh(max_age_ms)
        return np.full((self.height, self.width, 1), self.config.depth_mm, dtype=np.uint16)

    def disconnect(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1)
        self._thread = None
