"""`lerobot-modem-train`: the online MoDem-V2 run as a draccus CLI in LeRobot's style.

(No `from __future__ import annotations` here: LeRobot's `parser.wrap` reads the config class
from the real annotation of the wrapped function.)
"""

import logging
import os

from lerobot.configs import parser
from lerobot.utils.import_utils import register_third_party_plugins

import lerobot_modem  # noqa: F401  (registers the modem_v2 policy and the modem_<task> env types)
from lerobot_modem.online.config import OnlineConfig
from lerobot_modem.online.engine import train
from lerobot_modem.utils.console import exit_on_user_error, quiet_library_noise


@parser.wrap()
def run(cfg: OnlineConfig) -> None:
    result = exit_on_user_error("lerobot-modem-train", train, cfg)
    last = result["state"].evals[-1]
    print(
        f"final evaluation at step {last['env_step']}: success {last['success_rate']:.2f}, "
        f"safety violations {last['violations_total']}; plot {result['plot']}; dataset {result['dataset']}"
    )


def main() -> None:
    level = logging.DEBUG if os.environ.get("LOGLEVEL", "").upper() == "DEBUG" else logging.INFO
    logging.basicConfig(level=level, format="%(levelname)s %(asctime)s %(name)s: %(message)s")
    quiet_library_noise()
    register_third_party_plugins()
    run()


if __name__ == "__main__":
    main()
