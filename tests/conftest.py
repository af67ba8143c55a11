import os

# mujoco reads MUJOCO_GL once, at import: set it before any test module imports mujoco.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
