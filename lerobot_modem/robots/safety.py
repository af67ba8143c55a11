"""Fault bookkeeping shared by the real robots: every fault is a safety violation (docs/tasks.md#safety-violations).

On hardware a "safety violation" is a fault that stops the robot: a reflex (collision, limit or
discontinuity), a lost connection, a camera that stopped delivering. Each one is counted and kept
with its reason, so the online engine can report `safety_violations` next to the success rate.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

logger = logging.getLogger(__name__)


class SafetyStopError(RuntimeError):
    """The robot stopped and cannot continue without a person (recovery budget spent or refused)."""


@dataclass(frozen=True)
class FaultRecord:
    """One fault: when, of which kind (reflex, camera, connection, ...), why, and if it was recovered."""

    time_s: float
    kind: str
    detail: str
    recovered: bool


@dataclass
class SafetyLog:
    """Counts faults; `safety_violations` is what the online engine reads per step and per episode."""

    faults: list[FaultRecord] = field(default_factory=list)
    recoveries: int = 0

    @property
    def safety_violations(self) -> int:
        return len(self.faults)

    def record(self, kind: str, detail: str, recovered: bool) -> FaultRecord:
        fault = FaultRecord(time.time(), kind, detail, recovered)
        self.faults.append(fault)
        if recovered:
            self.recoveries += 1
        logger.warning("safety violation #%d (%s): %s", self.safety_violations, kind, detail)
        return fault
