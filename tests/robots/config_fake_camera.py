"""Config of the test camera (registered as camera type `modem_test_camera`)."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.cameras import CameraConfig


@CameraConfig.register_subclass("modem_test_camera")
@dataclass
class FakeCameraConfig(CameraConfig):
    """Attributes:
    use_depth: also deliver a depth stream (uint16 millimetres, like a RealSense).
    depth_mm: the constant depth it reports.
    """

    use_depth: bool = False
    depth_mm: int = 1000
