"""Config validation messages that reach the command line.

draccus turns a `ValueError` / `TypeError` raised in a config's `__post_init__` into "Couldn't
instantiate class X using the given arguments." and drops the message, so `lerobot-record
--teleop.task=...` would not say what is wrong. `@shows_config_errors` logs the message (logger
`lerobot_modem.config`, level ERROR: on stderr even before LeRobot configures logging) and
re-raises the same exception, so code constructing configs still catches it as before.
"""

from __future__ import annotations

import functools
import logging

logger = logging.getLogger("lerobot_modem.config")


def shows_config_errors(cls: type) -> type:
    """Class decorator for a config dataclass: its `__post_init__` errors are logged, then raised."""
    post_init = cls.__dict__.get("__post_init__")
    if post_init is None:
        raise TypeError(f"{cls.__name__} defines no __post_init__ to wrap")

    @functools.wraps(post_init)
    def checked(self) -> None:
        try:
            post_init(self)
        except (TypeError, ValueError) as error:
            if not getattr(error, "_modem_logged", False):  # once, also through super().__post_init__
                logger.error("invalid %s: %s", type(self).__name__, error)
                error._modem_logged = True
            raise

    cls.__post_init__ = checked
    return cls
