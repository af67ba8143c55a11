"""Keep freed large blocks in the training process (glibc malloc), instead of faulting them in afresh.

glibc serves an allocation above its mmap threshold (128 KiB, raised on the fly up to 32 MiB)
by a fresh mapping, unmaps it again on free, and returns free memory at the top of its heap to
the OS beyond its trim threshold. A training update allocates and frees the same few hundred
MB of activations, crops and gradients every step, so with those defaults every update faults
its pages in anew from a zeroed kernel page: measured ~2600 minor page faults and ~5 ms of
system time per update at 64 px, batch 64 (2-core AVX512-BF16 CPU), 116 and 0.7 ms with the
thresholds fixed. `keep_freed_memory` fixes them (mmap threshold at glibc's 32 MiB ceiling,
trim threshold 1 GiB); the price is that the process keeps its peak heap, a few hundred MB.

Applied by the online engine (`lerobot-modem-train`) at start. A no-op, returning False, off
glibc (macOS, musl) and where the user set malloc's own knobs (`MALLOC_MMAP_THRESHOLD_`,
`MALLOC_TRIM_THRESHOLD_`, `GLIBC_TUNABLES=glibc.malloc.*`): theirs win.
"""

from __future__ import annotations

import ctypes
import functools
import logging
import os
import platform

log = logging.getLogger(__name__)

M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameters (malloc.h)
MMAP_THRESHOLD = 32 << 20
"""glibc's ceiling for M_MMAP_THRESHOLD on 64-bit: larger blocks are always mapped."""
TRIM_THRESHOLD = 1 << 30
USER_KNOBS = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_")


@functools.cache
def keep_freed_memory() -> bool:
    """Fix glibc's mmap and trim thresholds for this process (once); True when they were set."""
    if platform.system() != "Linux":
        return False
    if any(k in os.environ for k in USER_KNOBS) or "glibc.malloc." in os.environ.get("GLIBC_TUNABLES", ""):
        log.info("malloc thresholds left as the environment sets them")
        return False
    try:
        mallopt = ctypes.CDLL("libc.so.6").mallopt
    except (OSError, AttributeError):  # not glibc
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
