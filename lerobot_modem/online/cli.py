"""`lerobot-modem-train`: the online MoDem-V2 run as a draccus CLI in LeRobot's style.

(No `from __future__ import annotations` here: LeRobot's `parser.wrap` reads the config class
from the real annotation of the wrapped function.)
"""

import logging
import os
import sys

from lerobot.configs import parser
from lerobot.utils.import_utils import register_third_party_plugins

import lerobot_modem  # noqa: F401  (registers the modem_v2 policy and the modem_<task> env types)
from lerobot_modem.online.config import OnlineConfig
from lerobot_modem.online.engine import train
from lerobot_modem.utils.console import quiet_library_noise

# What a wrong path, value or file raises: one line on stderr and exit status 2, no traceback
# (set LOGLEVEL=DEBUG to log it). Anything else is a bug and keeps its traceback.
USER_ERRORS = (ValueError, FileNotFoundError, FileExistsError, NotADirectoryError, PermissionError)
log = logging.getLogger("lerobot_modem.online")


@parser.wrap()
def run(cfg: OnlineConfig) -> None:
    try:
        result = train(cfg)
    except USER_ERRORS as error:
        log.debug("the error in full", exc_info=True)
        print(f"lerobot-modem-train: error: {error}", file=sys.stderr)
        raise SystemExit(2) from None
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
