"""A fast reachability check before handing an address to a driver that waits much longer."""

from __future__ import annotations

import socket


def probe_tcp(host: str, port: int, timeout_s: float) -> str | None:
    """None if a TCP connection to host:port opens within `timeout_s`, else the reason it did not."""
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return None
    except TimeoutError:
        return f"no answer within {timeout_s:.1f} s"
    except OSError as error:  # refused, unreachable network, unknown host
        return error.strerror or str(error)
