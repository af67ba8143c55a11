"""`lerobot-modem-train`: the online MoDem-V2 run as a draccus CLI in LeRobot's style.

(No `from __future__ import annotations` here: LeRobot's `parser.wrap` reads the config class
from the real annotation of the wrapped function.)
"""

import logging

from lerobot.configs import parser
from lerobot.utils.import_utils import register_third_party_plugins

import lerobot_modem  # noqa: F401  (registers the modem_v2 policy and the modem_<task> env types)
from lerobot_modem.online.config import OnlineConfig
from lerobot_modem.online.engine import train


@parser.wrap()
def run(cfg: OnlineConfig) -> None:
    result = train(cfg)
    last = result["state"].evals[-1]
    print(
        f"final evaluation at step {last['env_step']}: success {last['success_rate']:.2f}, "
        f"safety violations {last['violations_total']}; plot {result['plot']}; dataset {result['dataset']}"
    )


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(asctime)s %(name)s: %(message)s")
    register_third_party_plugins()
    run()


if __name__ == "__main__":
    main()
