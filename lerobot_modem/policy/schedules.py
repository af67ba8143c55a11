"""Schedules of MoDem-V2 as small pure functions of the env step.

All of them take the *absolute* env step (seeding included), as the official code does, so a
checkpoint that stores the step reproduces every schedule value on resume.
"""

from __future__ import annotations

import math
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


def gate_tolerance(best_success: float, episodes: int, standard_errors: float) -> float:
    """How far below the best gate success an evaluation may score and still count as no worse:
    `standard_errors` standard errors of an `episodes`-episode success rate at the best's rate,
    Laplace-smoothed ((k + 1) / (n + 2)) so that a perfect best still allows for the noise of n
    episodes. 0 before any evaluation (`best_success` < 0) or with `standard_errors` 0."""
    if episodes < 1:
        raise ValueError(f"episodes: expected >= 1, got {episodes}")
    if standard_errors <= 0.0 or best_success < 0.0:
        return 0.0
    p = (best_success * episodes + 1.0) / (episodes + 2.0)
    return standard_errors * math.sqrt(p * (1.0 - p) / episodes)


def gated_agency_cap(
    gate: AgencyGate, success: float, alpha: float, step: float, tolerance: float = 0.0
) -> AgencyGate:
    """After a gate evaluation at `alpha` that scored `success`: no worse than the best so far
    (at least best - `tolerance`, see `gate_tolerance`) -> the cap moves one `step` beyond alpha,
    and alpha becomes the one to fall back to; worse -> the cap falls back to that alpha (what
    the agent was doing at its last evaluation that did no worse). The best success is the
    highest seen, so accepting evaluations within the tolerance never lowers the bar."""
    if success >= gate.best_success - tolerance:
        return AgencyGate(min(1.0, alpha + step), max(success, gate.best_success), alpha)
    return AgencyGate(gate.best_alpha, gate.best_success, gate.best_alpha)


def branch_agency_cap(
    cap: float, bc_success: float, model_success: float, step: float, tolerance: float = 0.0
) -> float:
    """After a gate evaluation that ran the BC branch (alpha 0) and the model branch (alpha 1) on
    the same episodes: the model branch no worse (at least `bc_success` - `tolerance`) -> the cap
    moves one `step` up; worse -> 0. An episode's success at alpha mixes the two branches', so
    while the model branch does worse every alpha > 0 expects less than the BC branch alone."""
    if model_success >= bc_success - tolerance:
        return min(1.0, cap + step)
    return 0.0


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
