"""LeRobot `EnvConfig` registrations: `--env.type=modem_<task>` for lerobot-eval / lerobot-train.

Observation keys follow LeRobot (`lerobot.envs.utils.preprocess_observation`): `pixels/<cam>` ->
`observation.images.<cam>` (VISUAL, HWC uint8), `agent_pos` -> `observation.state`, and in the
state modes `environment_state` -> `observation.environment_state`. With depth on,
`pixels/<cam>_depth` (uint8, linear in metres, see control.depth) -> `observation.images.<cam>_depth`,
the key the MoDem-V2 policy fuses with `<cam>` into an RGB-D stack.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGES, OBS_STATE

from lerobot_modem.envs.base import CONTROL_HZ, ModemFrankaEnv, validate_env_options
from lerobot_modem.envs.bin_pick import BinPickEnv
from lerobot_modem.envs.in_hand_reorient import InHandReorientEnv
from lerobot_modem.envs.incline_push import InclinePushEnv
from lerobot_modem.envs.planar_push import PlanarPushEnv
from lerobot_modem.envs.registration import GYM_NAMESPACE


@dataclass
class ModemEnvConfig(EnvConfig):
    """Common fields of the MoDem-V2 Franka tasks (not registered itself).

    Attributes:
        task: gymnasium task name inside the `lerobot_modem` namespace (e.g. "planar_push-v0").
        fps: control rate (Hz); 12.5 as the official envs (2 ms x 40 substeps).
        obs_type: "pixels" (paper), "state" (privileged object state, no rendering) or "pixels_state".
        cameras: cameras in the pixel observation; empty list = the task's default cameras.
        image_size: square image side (64/96 for CPU, 224 for paper fidelity).
        depth: also render depth, as `observation.images.<cam>_depth` (1 channel).
        render_size: side of the frames returned by render() (eval videos).
        episode_length: control steps per episode (TimeLimit); 0 = the task's (docs/tasks.md).
        torque_penalty: weight of the -||tau|| reward term (paper appendix baseline); 0 = off.
        fault_on_violation: end the episode at the first safety violation (Franka reflex).
        orientation_noise_std: hidden roll/pitch noise per step (rad), as the official pick and
            reorient envs add; 0 = off.
    """

    env_class: ClassVar[type[ModemFrankaEnv]]

    task: str | None = None
    fps: float = float(CONTROL_HZ)
    obs_type: str = "pixels"
    cameras: list[str] = field(default_factory=list)
    image_size: int = 64
    depth: bool = False
    render_size: int = 224
    episode_length: int = 0
    torque_penalty: float = 0.0
    fault_on_violation: bool = False
    orientation_noise_std: float = 0.0

    def __post_init__(self) -> None:
        env_class = self.env_class
        expected_task = f"{env_class.task_key}-v0"
        if self.task is None:
            self.task = expected_task
        if self.task != expected_task:
            raise ValueError(
                f"task: env type {self.type!r} runs gym task {expected_task!r}, got {self.task!r}"
            )
        if not self.cameras:
            self.cameras = list(env_class.default_cameras)
        if self.episode_length < 0:
            raise ValueError(f"episode_length must be >= 1 (or 0 for the task's), got {self.episode_length}")
        if self.episode_length == 0:
            self.episode_length = env_class.episode_length
        validate_env_options(
            self.obs_type,
            tuple(self.cameras),
            self.image_size,
            self.render_size,
            "rgb_array",
            self.torque_penalty,
        )
        features: dict[str, PolicyFeature] = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(env_class.action_spec.dim,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(env_class.agent_pos_dim(),)),
        }
        features_map = {ACTION: ACTION, "agent_pos": OBS_STATE}
        if self.obs_type in ("pixels", "pixels_state"):
            for cam in self.cameras:
                features[f"pixels/{cam}"] = PolicyFeature(
                    type=FeatureType.VISUAL, shape=(self.image_size, self.image_size, 3)
                )
                features_map[f"pixels/{cam}"] = f"{OBS_IMAGES}.{cam}"
                if self.depth:
                    features[f"pixels/{cam}_depth"] = PolicyFeature(
                        type=FeatureType.VISUAL, shape=(self.image_size, self.image_size, 1)
                    )
                    features_map[f"pixels/{cam}_depth"] = f"{OBS_IMAGES}.{cam}_depth"
        if self.obs_type in ("state", "pixels_state"):
            features["environment_state"] = PolicyFeature(
                type=FeatureType.ENV, shape=(env_class.object_state_dim,)
            )
            features_map["environment_state"] = OBS_ENV_STATE
        # Derived from the fields above, so a CLI override of obs_type/cameras/size stays consistent.
        self.features = features
        self.features_map = features_map

    @property
    def package_name(self) -> str:
        return "lerobot_modem.envs"

    @property
    def gym_id(self) -> str:
        return f"{GYM_NAMESPACE}/{self.task}"

    @property
    def gym_kwargs(self) -> dict:
        return {
            "obs_type": self.obs_type,
            "cameras": tuple(self.cameras),
            "image_size": self.image_size,
            "depth": self.depth,
            "render_mode": "rgb_array",
            "render_size": self.render_size,
            "torque_penalty": self.torque_penalty,
            "fault_on_violation": self.fault_on_violation,
            "orientation_noise_std": self.orientation_noise_std,
            "max_episode_steps": self.episode_length,
        }


@EnvConfig.register_subclass("modem_planar_push")
@dataclass
class ModemPlanarPushEnvConfig(ModemEnvConfig):
    """Planar push: 5-D action (xyz + yaw cos/sin), right camera, 50 steps."""

    env_class: ClassVar[type[ModemFrankaEnv]] = PlanarPushEnv


@EnvConfig.register_subclass("modem_incline_push")
@dataclass
class ModemInclinePushEnvConfig(ModemEnvConfig):
    """Incline push: 3-D action (xyz), top camera, 50 steps."""

    env_class: ClassVar[type[ModemFrankaEnv]] = InclinePushEnv


@EnvConfig.register_subclass("modem_bin_pick")
@dataclass
class ModemBinPickEnvConfig(ModemEnvConfig):
    """Bin pick: 6-D action (xyz + yaw cos/sin + gripper), left + right cameras, 100 steps."""

    env_class: ClassVar[type[ModemFrankaEnv]] = BinPickEnv


@EnvConfig.register_subclass("modem_in_hand_reorient")
@dataclass
class ModemInHandReorientEnvConfig(ModemEnvConfig):
    """In-hand reorient: 15-D action (xyz + yaw cos/sin + 10 hand joints), left + right cameras, 150 steps."""

    env_class: ClassVar[type[ModemFrankaEnv]] = InHandReorientEnv
