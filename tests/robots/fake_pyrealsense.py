"""A stand-in for the `pyrealsense2` driver module with no camera plugged in.

LeRobot's RealSenseCamera runs unchanged on top of it; only the driver boundary is replaced, and
it answers as librealsense does on a machine without that camera: no devices to query, and
`pipeline.start()` raising RuntimeError("No device connected").
"""

from __future__ import annotations

import types


def make_module() -> types.ModuleType:
    rs = types.ModuleType("pyrealsense2")

    class Enum:
        def __getattr__(self, name: str) -> str:
            return name

    class Config:
        def __init__(self) -> None:
            self.device, self.streams = None, []

        def enable_device(self, serial: str) -> None:
            self.device = serial

        def enable_stream(self, *args) -> None:
            self.streams.append(args)

    class Pipeline:
        def start(self, config: Config):
            raise RuntimeError("No device connected")

        def stop(self) -> None:
            pass

    class Context:
        def query_devices(self) -> list:
            return []

    rs.config, rs.pipeline, rs.context = Config, Pipeline, Context
    rs.stream, rs.format, rs.camera_info, rs.option = Enum(), Enum(), Enum(), Enum()
    return rs
