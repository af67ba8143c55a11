"""What our command-line tools print: LeRobot's and its libraries' known noise, made quiet.

On a machine without FFmpeg, LeRobot logs a 30-line torchcodec loading traceback before "falling
back to pyav"; with no `--policy.device` on a CPU-only machine, "Device 'None' is not available"
and "No accelerated backend detected" (the CPU is the intended device); and the `datasets`
library prints a `Map: 100%` progress line for every episode the dataset writer saves, through
the run's own progress bar. `quiet_library_noise()` keeps the one line that matters of the first
(the fallback) and drops the others; nothing else is filtered.
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable
from typing import Any

_DROPPED_PREFIXES = ("Device 'None' is not available", "No accelerated backend detected")
_TORCHCODEC_FALLBACK = "'torchcodec' is installed but cannot be loaded"


class _LibraryNoise(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        message = record.getMessage()
        if message.startswith(_DROPPED_PREFIXES):
            return False
        if _TORCHCODEC_FALLBACK in message:
            record.msg, record.args = message[message.index(_TORCHCODEC_FALLBACK) :].split("\n")[0], ()
        return True


_FILTER = _LibraryNoise()


def quiet_library_noise() -> None:
    """Install the filter on the root logger's handlers and turn off `datasets`' progress bars
    (idempotent; call it from a CLI entry point, after logging is configured)."""
    import datasets

    datasets.disable_progress_bars()
    root = logging.getLogger()
    targets = list(root.handlers) or [root]
    for target in targets:
        if _FILTER not in target.filters:
            target.addFilter(_FILTER)


# What a wrong path, value or file raises: one line on stderr and exit status 2, no traceback
# (LOGLEVEL=DEBUG logs it). Anything else is a bug and keeps its traceback.
USER_ERRORS = (ValueError, FileNotFoundError, FileExistsError, NotADirectoryError, PermissionError)


def exit_on_user_error(program: str, fn: Callable[..., Any], *args: Any) -> Any:
    """fn(*args); a user error becomes `<program>: error: <message>` and SystemExit(2)."""
    try:
        return fn(*args)
    except USER_ERRORS as error:
        logging.getLogger("lerobot_modem").debug("the error in full", exc_info=True)
        print(f"{program}: error: {error}", file=sys.stderr)
        raise SystemExit(2) from None
