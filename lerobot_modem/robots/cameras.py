"""LeRobot cameras inside our robots: features, connection with actionable errors, frame reads.

Depth from a RealSense arrives as uint16 millimetres; it is stored the way the simulated tasks store
it (control.depth: uint8 linear in metres under `<camera>_depth`), so a policy sees the same units.
A camera that stops delivering raises `CameraStalledError` within its timeout; the robot catches it,
stops the arm, counts a safety violation and re-raises.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from lerobot.cameras import Camera, CameraConfig

from lerobot_modem.control.depth import depth_to_uint8


class CameraStalledError(RuntimeError):
    """A camera delivered no fresh frame within its timeout."""


def camera_features(configs: dict[str, CameraConfig]) -> dict[str, tuple[int, int, int]]:
    """`<name>`: (H, W, 3) for colour, `<name>_depth`: (H, W, 1) when the camera has depth on."""
    features: dict[str, tuple[int, int, int]] = {}
    for name, cfg in configs.items():
        if getattr(cfg, "use_rgb", True):
            features[name] = (cfg.height, cfg.width, 3)
        if getattr(cfg, "use_depth", False):
            features[f"{name}_depth"] = (cfg.height, cfg.width, 1)
    return features


def describe(name: str, cfg: CameraConfig) -> str:
    ident = getattr(cfg, "serial_number_or_name", None) or getattr(cfg, "index_or_path", None)
    return f"camera '{name}' (type {cfg.type}, {ident})"


def hint(cfg: CameraConfig) -> str:
    if cfg.type == "intelrealsense":
        return (
            "check that it is plugged into a USB 3 port, that its serial number is right "
            "(`lerobot-find-cameras realsense` lists the connected ones) and that pyrealsense2 is "
            "installed (`pip install 'lerobot_policy_modem_v2[hardware]'`)"
        )
    if cfg.type == "opencv":
        return "check the cable and the device index/path (`lerobot-find-cameras opencv` lists them)"
    return "check its cable and configuration"


def connect_cameras(cameras: dict[str, Camera], configs: dict[str, CameraConfig]) -> None:
    """Connect every camera or raise ConnectionError naming the camera and what to check.

    Cameras connected before the failing one are disconnected again.
    """
    connected: list[Camera] = []
    for name, camera in cameras.items():
        try:
            camera.connect()
        except Exception as error:
            for other in connected:
                other.disconnect()
            cfg = configs[name]
            raise ConnectionError(f"{describe(name, cfg)} did not connect ({error}); {hint(cfg)}") from error
        connected.append(camera)


def read_frames(
    cameras: dict[str, Camera], configs: dict[str, CameraConfig], timeout_ms: float
) -> dict[str, Any]:
    """Latest colour (and depth) frame of every camera, no older than `timeout_ms`."""
    frames: dict[str, Any] = {}
    for name, camera in cameras.items():
        cfg = configs[name]
        try:
            if getattr(cfg, "use_rgb", True):
                frames[name] = camera.read_latest(max_age_ms=int(timeout_ms))
            if getattr(cfg, "use_depth", False):
                depth_mm = camera.read_latest_depth(max_age_ms=int(timeout_ms))
                frames[f"{name}_depth"] = depth_to_uint8(np.asarray(depth_mm, np.float32) / 1000.0)
        except (TimeoutError, RuntimeError) as error:
            raise CameraStalledError(
                f"{describe(name, cfg)} delivered no frame within {timeout_ms:.0f} ms ({error}); {hint(cfg)}"
            ) from error
    return frames
