"""Configuration of an online MoDem-V2 run (`lerobot-modem-train`), one object for the run.

Policy hyperparameters live in the policy config (`--policy.*`, or `--policy.path=<checkpoint>`
from `lerobot-train`); this object holds what belongs to the run: the env, the demos, the phases'
lengths, the replay, evaluation, checkpoints and logging.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field
from pathlib import Path

from lerobot.configs import parser
from lerobot.configs.default import WandBConfig
from lerobot.configs.policies import PreTrainedConfig
from lerobot.envs.configs import EnvConfig
from lerobot.robots.config import RobotConfig

from lerobot_modem.tasks import CONTROL_HZ

REWARD_SOURCES = ("robot", "colour", "drop_check", "upright_check", "none")
# reward sources that are a post-episode test on the robot, and the task each belongs to
POST_EPISODE_CHECK_TASKS = {"drop_check": "bin_pick", "upright_check": "in_hand_reorient"}


@dataclass
class ReplayConfig:
    capacity: int | None = None
    """Online replay capacity in steps; None = total_steps (the run never overwrites data)."""
    on_disk: bool = True
    """Keep frames in memory-mapped files under the run directory (only touched pages in RAM)."""
    per_alpha: float = 0.6
    per_beta: float = 0.4
    bc_feature_cache: str = "auto"
    """Cache the frozen BC encoder's camera features of every stored frame under every random
    shift, so the BC critic's latents cost no conv pass at an update (the same values): "on",
    "off", or "auto" (on while the cache stays within 4 GiB, e.g. 64 px runs; off at 224 px)."""


@dataclass
class DemoConfig:
    repo_id: str | None = None
    """LeRobotDataset of demonstrations (as written by lerobot-record or our recorder)."""
    root: str | None = None
    """Local folder of that dataset (offline use)."""
    num_episodes: int = 10
    """Demos to use; with no repo_id, this many scripted-expert episodes are recorded first."""
    fraction_start: float = 0.75
    fraction_end: float = 0.25
    fraction_steps: int = 50_000
    """Demo share of each batch: fraction_start -> fraction_end linearly over this many env steps."""


@dataclass
class EvalConfig:
    freq: int = 2500
    """Evaluate every this many env steps (and at the start and the end)."""
    episodes: int = 30
    seed: int = 10_000
    """Evaluation episodes use seeds seed, seed+1, ... (the same every round)."""
    gate_seed: int = 60_000
    """With a success-gated alpha (`--policy.agency_gate_step`), each evaluation is followed by
    gate episodes from this seed on: the gate moves alpha on those, never on the reported
    evaluation's episodes."""
    gate_episodes: int | None = None
    """How many gate episodes follow each evaluation (None: `episodes`). The gate compares
    success rates: with 30 episodes one rate's standard error is ~0.08, as large as the
    differences between the alphas it chooses among."""

    @property
    def gate_episode_count(self) -> int:
        """The gate episodes that follow each evaluation (`gate_episodes`, default `episodes`)."""
        return self.episodes if self.gate_episodes is None else self.gate_episodes


@dataclass
class OnlineDatasetConfig:
    """Where online episodes go: a LeRobotDataset, written as each episode ends."""

    repo_id: str | None = None
    """Default: local/<env type>_online (set a hub id, e.g. user/planar_push_online, to push)."""
    root: str | None = None
    """Default: <output_dir>/online_dataset."""
    push_to_hub: bool = False
    push_every: int = 10
    """Push (in the background, with retries) every this many episodes, and at the end."""
    private: bool | None = None


@dataclass
class CheckpointHubConfig:
    """Pushing the online policy to a model repo (`--checkpoints.*`), like `--dataset.*` for the data."""

    push_to_hub: bool = False
    repo_id: str | None = None
    """The model repo, <hub user or org>/<name>; loads with lerobot-eval --policy.path=<repo_id>."""
    push_every: int = 1
    """Push every this many checkpoints (--save_freq env steps apart), and at the end."""
    private: bool | None = None
    final_push_timeout_s: float = 120.0
    """How long the end of the run waits for the last push (the checkpoint stays on disk)."""


@dataclass
class ControlConfig:
    """The real-time loop of a `--robot.type` run (a simulated `--env.type` run steps as fast as it can)."""

    fps: float = CONTROL_HZ
    """Control rate (Hz); every step is paced to 1/fps, as the simulated tasks' 12.5 Hz."""
    episode_length: int = 0
    """Control steps per episode; 0 = the task's (docs/tasks.md)."""
    deadline_tolerance_s: float = 0.01
    """Lateness beyond the period still counted as on time; later steps are reported as missed."""


@dataclass
class RobotRewardConfig:
    """Where a robot run's sparse reward comes from (docs/hardware.md)."""

    source: str = "robot"
    """"robot": the robot's own `task_reward()` (modem_sim: the simulator's reward); "colour": the
    push tasks' LUV detector on `camera` over `mask`; "drop_check" (bin pick): after every episode
    the paper's drop test (image the bin, release over `drop_position`, image again; see
    lerobot_modem.robots.procedures) decides success, and the episode's rewards are back-filled
    from the TCP heights before it is stored; "upright_check" (in-hand): after every episode the
    hand opens and moves to `away_position`, the depth of `camera` over `mask` decides whether the
    bottle stands, and the rewards are back-filled from the TCP heights and MCP joints; "none": zero
    reward online (episodes are labelled afterwards with lerobot_modem.rewards.labelling; nothing
    to learn from meanwhile)."""
    camera: str | None = None
    """Camera whose frame the colour detector or the drop test reads (a key of the robot's cameras)."""
    mask: list[int] = field(default_factory=list)
    """[top, bottom, left, right] pixel window: of the goal (colour), of the bin (upright_check)."""
    target_uv: list[float] = field(default_factory=list)
    """LUV chroma direction (u, v) of the object colour."""
    max_angle: float = 0.35
    """Largest hue angle (rad) still counted as the object's colour."""
    window: list[int] = field(default_factory=list)
    """drop_check: [row, col, half_size] pixel window around the drop point in `camera`."""
    drop_position: list[float] = field(default_factory=list)
    """drop_check: TCP position (world, m) over the bin where the gripper opens."""
    away_position: list[float] = field(default_factory=list)
    """drop_check, upright_check: TCP position (world, m) with the arm out of the camera's view."""
    upright_max_depth: float = 0.0
    """upright_check: depth (m) from the camera below which a pixel belongs to a standing bottle."""
    upright_min_pixels: int = 250
    """upright_check: how many such pixels in `mask` make the bottle upright (scale with the image)."""
    mcp_open_below: float = 0.6
    """upright_check: MCP flexion (rad) under which a finger counts as open."""
    drop_threshold: float = 0.15
    """drop_check: smallest mean absolute image change (images in [0, 1]) that counts as a drop."""
    table_z: float = 0.824
    """drop_check, upright_check: table-top height in the world frame (m)."""
    low_height: float = 0.10
    """drop_check, upright_check: the gripper or hand is "down" below this height above the table (m)."""


@dataclass
class OnlineConfig:
    env: EnvConfig | None = None
    """A simulated task (--env.type=modem_<task>); or drive a robot with --robot.type instead."""
    robot: RobotConfig | None = None
    """A LeRobot robot (--robot.type=modem_franka, modem_franka_dmanus, modem_sim), with its task."""
    control: ControlConfig = field(default_factory=ControlConfig)
    reward: RobotRewardConfig = field(default_factory=RobotRewardConfig)
    policy: PreTrainedConfig | None = None
    demos: DemoConfig = field(default_factory=DemoConfig)
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    dataset: OnlineDatasetConfig = field(default_factory=OnlineDatasetConfig)
    checkpoints: CheckpointHubConfig = field(default_factory=CheckpointHubConfig)
    output_dir: Path | None = None
    seed: int = 1
    total_steps: int = 200_000
    """Env steps of the whole run, seeding included."""
    bc_steps: int | None = None
    """BC gradient steps when no BC checkpoint is given; None = 2 x demos x episode length."""
    bc_draws: int = 1
    """BC policies trained from the demos under other seeds (each `bc_steps`); with more than one,
    each seeding episode acts with one of them (Thompson sampling on their successes) and the one
    with the best record becomes pi_0 when seeding ends (online/bc_draws.py). 1 = the paper."""
    initial_fit_updates: int | None = None
    """Model updates on frozen BC features after seeding; None = seed_steps (official)."""
    batch_size: int = 256
    utd_ratio: int = 1
    """Gradient updates per online env step, run after each episode (`utd_ratio` x its length);
    1 = the official MoDem-V2 (and TD-MPC). More reuses the same data for the critics' ranking
    at the cost of update time, which is most of the loop on a CPU. The initial fit is
    `initial_fit_updates` whatever this is."""
    save_freq: int = 2500
    """Checkpoint every this many env steps (at episode ends)."""
    resume: bool = False
    job_name: str | None = None
    """The run's name on wandb; None = `<method>_<task>`."""
    wandb: WandBConfig = field(default_factory=lambda: WandBConfig(project="lerobot-modem"))
    """LeRobot's wandb settings (`--wandb.enable=true`, `--wandb.project`, `--wandb.mode=offline`,
    `--wandb.disable_artifact`, ...); logged as lerobot-train logs, see online/wandb_logging.py."""

    def __post_init__(self) -> None:
        policy_path = parser.get_path_arg("policy")
        if policy_path:
            overrides = parser.get_cli_overrides("policy") or []
            self.policy = PreTrainedConfig.from_pretrained(policy_path, cli_overrides=overrides)
            self.policy.pretrained_path = Path(policy_path)
        if self.output_dir is None:
            stamp = dt.datetime.now().strftime("%Y-%m-%d/%H-%M-%S")
            name = self.env.type if self.env is not None else self.robot.type if self.robot else "run"
            self.output_dir = Path("outputs/modem_online") / stamp / name
        self.output_dir = Path(self.output_dir)

    def validate(self) -> None:
        if (self.env is None) == (self.robot is None):
            raise ValueError(
                "env/robot: expected exactly one of --env.type=<task> (e.g. modem_planar_push) or "
                f"--robot.type=<robot> (e.g. modem_franka), got env={self.env and self.env.type!r}, "
                f"robot={self.robot and self.robot.type!r}"
            )
        if self.robot is not None:
            self._validate_robot()
        if self.policy is None:
            raise ValueError("policy: expected --policy.type=modem_v2 or --policy.path=<BC checkpoint>")
        if self.policy.type != "modem_v2":
            raise ValueError(f"policy: expected a modem_v2 policy, got type {self.policy.type!r}")
        if isinstance(self.utd_ratio, bool) or not isinstance(self.utd_ratio, int):
            raise ValueError(
                f"utd_ratio: expected an int >= 1 (updates per env step), got {self.utd_ratio!r}"
            )
        if isinstance(self.bc_draws, bool) or not isinstance(self.bc_draws, int) or self.bc_draws < 1:
            raise ValueError(
                f"bc_draws: expected an int >= 1 (BC policies to choose from), got {self.bc_draws!r}"
            )
        if self.bc_draws > 1 and self.policy.pretrained_path is not None:
            raise ValueError(
                f"bc_draws: {self.bc_draws} draws need the engine's BC phase, but --policy.path gives one "
                "trained BC policy; train from --policy.type=modem_v2 or keep --bc_draws=1"
            )
        if self.bc_draws > 1 and self.policy.seed_steps <= 0:
            raise ValueError(
                f"bc_draws: the seeding episodes choose among the {self.bc_draws} draws, but "
                f"policy.seed_steps is {self.policy.seed_steps}; give seed_steps > 0 or keep --bc_draws=1"
            )
        for name in ("total_steps", "batch_size", "save_freq", "utd_ratio"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name}: expected > 0, got {getattr(self, name)}")
        if self.wandb.mode not in (None, "online", "offline", "disabled"):
            raise ValueError(f"wandb.mode: expected online, offline or disabled, got {self.wandb.mode!r}")
        if self.eval.freq <= 0 or self.eval.episodes <= 0:
            raise ValueError("eval: expected freq > 0 and episodes > 0")
        ev = self.eval
        if ev.gate_episodes is not None and ev.gate_episodes < 1:
            raise ValueError(f"eval.gate_episodes: expected None or an int >= 1, got {ev.gate_episodes}")
        gate_last, eval_last = ev.gate_seed + ev.gate_episode_count - 1, ev.seed + ev.episodes - 1
        if self.policy.agency_gated and ev.gate_seed <= eval_last and ev.seed <= gate_last:
            raise ValueError(
                f"eval.gate_seed: the gate's episodes (seeds {ev.gate_seed}..{gate_last}) "
                f"must not overlap the evaluation's ({ev.seed}..{eval_last})"
            )
        if self.replay.bc_feature_cache not in ("auto", "on", "off"):
            raise ValueError(
                f"replay.bc_feature_cache: expected auto, on or off, got {self.replay.bc_feature_cache!r}"
            )
        hub = self.checkpoints
        if hub.push_every <= 0:
            raise ValueError(f"checkpoints.push_every: expected > 0 checkpoints, got {hub.push_every}")
        if hub.push_to_hub and (
            not hub.repo_id or "/" not in hub.repo_id or hub.repo_id.startswith("local/")
        ):
            raise ValueError(
                "checkpoints.repo_id: --checkpoints.push_to_hub=true needs a hub model repo "
                f"<hub user or org>/<name>, got {hub.repo_id!r}"
            )
        if self.dataset.push_every <= 0:
            raise ValueError(f"dataset.push_every: expected > 0 episodes, got {self.dataset.push_every}")
        if self.demos.num_episodes <= 0:
            raise ValueError(f"demos.num_episodes: expected > 0, got {self.demos.num_episodes}")
        env_penalty = getattr(self.env, "torque_penalty", 0.0) or 0.0
        if env_penalty > 0 and (self.policy.torque_penalty or 0.0) > 0:
            raise ValueError(
                f"torque_penalty: set in both --env.torque_penalty={env_penalty} and "
                f"--policy.torque_penalty={self.policy.torque_penalty}, which would subtract it twice; "
                "keep --policy.torque_penalty (the modem_v1_torque_penalty preset sets it)"
            )

    def _validate_robot(self) -> None:
        if not isinstance(getattr(self.robot, "task", None), str):
            raise ValueError(
                f"robot: --robot.type={self.robot.type} has no `task`; the online engine drives the modem "
                "robots (modem_franka, modem_franka_dmanus, modem_sim), whose --robot.task picks the task"
            )
        if self.demos.repo_id is None:
            raise ValueError(
                "demos.repo_id: a robot run learns from recorded demos; record them with lerobot-record "
                "(label rewards with lerobot_modem.rewards.labelling) and pass --demos.repo_id and --demos.root"
            )
        if self.control.fps <= 0 or self.control.episode_length < 0 or self.control.deadline_tolerance_s < 0:
            raise ValueError(
                "control: expected fps > 0, episode_length >= 0 (0 = the task's) and deadline_tolerance_s >= 0, "
                f"got {self.control.fps}, {self.control.episode_length}, {self.control.deadline_tolerance_s}"
            )
        if self.reward.source not in REWARD_SOURCES:
            raise ValueError(f"reward.source: expected one of {REWARD_SOURCES}, got {self.reward.source!r}")
        if self.reward.source == "colour" and (
            not self.reward.camera or len(self.reward.mask) != 4 or len(self.reward.target_uv) != 2
        ):
            raise ValueError(
                "reward: the colour detector needs reward.camera, reward.mask=[top,bottom,left,right] and "
                f"reward.target_uv=[u,v]; got {self.reward.camera!r}, {self.reward.mask}, {self.reward.target_uv}"
            )

        r = self.reward
        task = POST_EPISODE_CHECK_TASKS.get(r.source)
        if task is not None and self.robot.task != task:
            raise ValueError(
                f"reward.source={r.source}: the post-episode test of {task}, got --robot.task={self.robot.task}"
            )
        if r.source == "drop_check" and (
            not r.camera or len(r.window) != 3 or len(r.drop_position) != 3 or len(r.away_position) != 3
        ):
            raise ValueError(
                "reward: the drop test needs reward.camera, reward.window=[row,col,half_size], "
                "reward.drop_position=[x,y,z] and reward.away_position=[x,y,z]; got "
                f"{r.camera!r}, {r.window}, {r.drop_position}, {r.away_position}"
            )
        if r.source == "upright_check" and (
            not r.camera or len(r.mask) != 4 or len(r.away_position) != 3 or r.upright_max_depth <= 0
        ):
            raise ValueError(
                "reward: the upright test needs reward.camera (with depth), reward.mask=[top,bottom,left,right], "
                "reward.away_position=[x,y,z] and reward.upright_max_depth > 0 (m); got "
                f"{r.camera!r}, {r.mask}, {r.away_position}, {r.upright_max_depth}"
            )

    @classmethod
    def __get_path_fields__(cls) -> list[str]:
        return ["policy"]
