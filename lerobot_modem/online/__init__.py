"""The online MoDem-V2 engine: replay (PER + demo mixing), phases, evaluation, checkpoints."""

from lerobot_modem.online.config import DemoConfig, EvalConfig, OnlineConfig, ReplayConfig
from lerobot_modem.online.replay import Episode, EpisodeReplay

__all__ = ["DemoConfig", "Episode", "EpisodeReplay", "EvalConfig", "OnlineConfig", "ReplayConfig"]
