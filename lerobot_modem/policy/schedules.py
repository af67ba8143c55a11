"""Schedules of MoDem-V2 as small pure functions of the env step.

All of them take the *absolute* env step (seeding included), as the official code does, so a
checkpoint that stores the step reproduces every schedule value on resume.
"""

from __future__ import annotations

from dataclasses import dataclass


def linear(start: float, end: float, step: int, begin: int, duration: int) -> float:
    """Linear ramp from `start` at step `begin` to `end` at `begin + duration`, held outside."""
    if duration <= 0:
        raise ValueError(f"duration: expected > 0, got {duration}")
    frac = min(max((step - begin) / duration, 0.0), 1.0)
    return start + frac * (end - start)


def agency_alpha(step: int, seed_steps: int, ramp_steps: int, agency_transfer: bool) -> float:
    """Probability of acting with the planner (Algorithm 1's alpha).

    0 during seeding (the noisy BC policy collects data). With agency transfer it then ramps
    linearly to 1 over `ramp_steps`; without it the planner takes over at the first online step.
    """
    if step < seed_steps:
        return 0.0
    if not agency_transfer:
        return 1.0
    return linear(0.0, 1.0, step, seed_steps, ramp_steps)


def bc_branch_ess_floor(alpha: float, min_ess: float, ramp: bool) -> float:
    """The BC branch's trust region (ESS / N floor) at the agency schedule's `alpha`: `min_ess`,
    or with `ramp` widening from 1 (pi_0's own samples, uniform weights) at alpha 0 to `min_ess`
    at alpha 1, so Q_0 moves the action further only as the schedule trusts what was learned."""
    return 1.0 - (1.0 - min_ess) * alpha if ramp else min_ess


@dataclass(frozen=True)
class AgencyGate:
    """State of the success-gated alpha cap (`gated_agency_cap`)."""

    cap: float = 0.0
    best_success: float = -1.0
    """Best gate-evaluation success so far (-1: none yet)."""
    best_alpha: float = 0.0
    """The alpha that best evaluation ran at."""


def gated_agency_cap(gate: AgencyGate, success: float, alpha: float, step: float) -> AgencyGate:
    """After a gate evaluation at `alpha` that scored `success`: at least as good as the best so
    far -> that is the new best, and the cap moves one `step` beyond its alpha; worse -> the cap
    falls back to the best evaluation's alpha (what the agent was doing when it last did best)."""
    if success >= gate.best_success:
        return AgencyGate(min(1.0, alpha + step), success, alpha)
    return AgencyGate(gate.best_alpha, gate.best_success, gate.best_alpha)


def actor_pull_weight(weight: float, alpha: float, floor: float, agency_transfer: bool) -> float:
    """Weight of the learned actors' pull towards the replay's actions: weight * (1 - alpha), not
    below weight * floor while agency transfer runs (the v1 presets, alpha = 1 after seeding and
    no transfer, get weight * (1 - alpha) = 0: the paper's actor loss)."""
    factor = 1.0 - alpha
    if agency_transfer:
        factor = max(factor, floor)
    return weight * factor


def planning_horizon(step: int, start: int, end: int, ramp_steps: int) -> int:
    """Planning horizon: `start` -> `end` linearly over `ramp_steps` env steps (official: 1 -> 5
    over 25k), truncated to an int."""
    return int(min(end, linear(start, end, step, 0, ramp_steps)))


def demo_fraction(step: int, start: float = 0.75, end: float = 0.25, ramp_steps: int = 50_000) -> float:
    """Fraction of each batch drawn from the demonstrations (0.75 -> 0.25, then held)."""
    return linear(start, end, step, 0, ramp_steps)
