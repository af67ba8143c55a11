import math

import pytest

from lerobot_modem.policy.schedules import (
    AgencyGate,
    actor_pull_weight,
    agency_alpha,
    bc_branch_ess_floor,
    branch_agency_cap,
    demo_fraction,
    gate_tolerance,
    gated_agency_cap,
    linear,
    planning_horizon,
)


def test_agency_alpha_is_zero_during_seeding_then_ramps():
    assert agency_alpha(0, 5000, 100_000, True) == 0.0
    assert agency_alpha(4999, 5000, 100_000, True) == 0.0
    assert agency_alpha(5000, 5000, 100_000, True) == 0.0
    assert agency_alpha(55_000, 5000, 100_000, True) == pytest.approx(0.5)
    assert agency_alpha(105_000, 5000, 100_000, True) == 1.0
    assert agency_alpha(500_000, 5000, 100_000, True) == 1.0


def test_without_agency_transfer_the_planner_acts_from_the_first_online_step():
    assert agency_alpha(4999, 5000, 100_000, False) == 0.0
    assert agency_alpha(5000, 5000, 100_000, False) == 1.0


def test_planning_horizon_ramps_one_to_five_over_25k():
    assert planning_horizon(0, 1, 5, 25_000) == 1
    assert planning_horizon(5000, 1, 5, 25_000) == 1  # official: H = 1 at the end of seeding
    assert planning_horizon(12_500, 1, 5, 25_000) == 3
    assert planning_horizon(25_000, 1, 5, 25_000) == 5
    assert planning_horizon(10**6, 1, 5, 25_000) == 5


def test_demo_fraction_ramps_then_holds():
    assert demo_fraction(0) == 0.75
    assert demo_fraction(5000) == pytest.approx(0.70)
    assert demo_fraction(50_000) == 0.25
    assert demo_fraction(10**6) == 0.25


def test_linear_rejects_a_zero_duration():
    with pytest.raises(ValueError, match="duration"):
        linear(0, 1, 0, 0, 0)


def test_actor_pull_fades_with_alpha_down_to_its_floor_only_with_agency_transfer():
    assert actor_pull_weight(2.5, 0.0, 0.4, True) == 2.5
    assert actor_pull_weight(2.5, 0.5, 0.4, True) == 1.25
    assert actor_pull_weight(2.5, 1.0, 0.4, True) == 1.0  # the floor keeps the actors anchored
    assert actor_pull_weight(2.5, 1.0, 0.0, True) == 0.0
    assert actor_pull_weight(2.5, 1.0, 0.4, False) == 0.0  # v1 presets: the paper's actor loss


def test_the_agency_gate_hands_over_one_step_beyond_each_evaluation_that_does_no_worse():
    gate = AgencyGate()  # no evaluation yet: cap 0, the BC branch alone
    gate = gated_agency_cap(gate, success=0.6, alpha=0.0, step=0.25)
    assert gate == AgencyGate(cap=0.25, best_success=0.6, best_alpha=0.0)
    gate = gated_agency_cap(gate, success=0.6, alpha=0.25, step=0.25)  # a tie counts as no worse
    assert gate == AgencyGate(cap=0.5, best_success=0.6, best_alpha=0.25)
    gate = gated_agency_cap(gate, success=0.9, alpha=0.875, step=0.25)
    assert gate.cap == 1.0  # never above 1


def test_the_agency_gate_gives_back_the_agency_an_evaluation_lost():
    gate = AgencyGate(cap=0.75, best_success=0.7, best_alpha=0.5)
    worse = gated_agency_cap(gate, success=0.4, alpha=0.75, step=0.25)
    assert worse == AgencyGate(cap=0.5, best_success=0.7, best_alpha=0.5)
    again = gated_agency_cap(worse, success=0.7, alpha=0.5, step=0.25)  # as good again: retry
    assert again.cap == 0.75


def test_the_branch_cap_steps_up_while_the_model_branch_does_no_worse_and_drops_to_zero_when_worse():
    assert branch_agency_cap(0.0, bc_success=0.6, model_success=0.6, step=0.25) == 0.25  # a tie
    assert branch_agency_cap(0.875, bc_success=0.6, model_success=0.9, step=0.25) == 1.0
    assert branch_agency_cap(0.75, bc_success=0.6, model_success=0.5, step=0.25) == 0.0
    assert branch_agency_cap(0.75, bc_success=0.6, model_success=0.55, step=0.25, tolerance=0.08) == 1.0


def test_the_gate_tolerance_is_standard_errors_of_the_gate_evaluation_at_the_best_rate():
    assert gate_tolerance(-1.0, 30, 1.0) == 0.0  # no evaluation yet
    assert gate_tolerance(0.8, 30, 0.0) == 0.0  # the strict gate
    p = 25 / 32  # (24 + 1) / (30 + 2)
    assert gate_tolerance(0.8, 30, 1.0) == pytest.approx(math.sqrt(p * (1 - p) / 30))
    assert gate_tolerance(0.8, 120, 1.0) < gate_tolerance(0.8, 30, 1.0) / 1.9  # more episodes, finer
    assert 0.0 < gate_tolerance(1.0, 30, 1.0) < 0.05  # a perfect best still allows for noise
    assert gate_tolerance(0.8, 30, 2.0) == pytest.approx(2 * gate_tolerance(0.8, 30, 1.0))
    with pytest.raises(ValueError, match="episodes"):
        gate_tolerance(0.8, 0, 1.0)


def test_a_tolerant_gate_accepts_a_close_evaluation_and_keeps_the_highest_bar():
    gate = AgencyGate(cap=0.25, best_success=0.8, best_alpha=0.0)
    close = gated_agency_cap(gate, success=0.75, alpha=0.25, step=0.25, tolerance=0.08)
    assert close == AgencyGate(cap=0.5, best_success=0.8, best_alpha=0.25)  # fall back to 0.25 now
    assert gated_agency_cap(gate, success=0.75, alpha=0.25, step=0.25) == AgencyGate(0.0, 0.8, 0.0)
    far = gated_agency_cap(close, success=0.7, alpha=0.5, step=0.25, tolerance=0.08)
    assert far == AgencyGate(cap=0.25, best_success=0.8, best_alpha=0.25)


def test_the_bc_branch_trust_region_widens_with_the_agency_schedule_only_when_asked():
    assert [bc_branch_ess_floor(a, 0.5, ramp=True) for a in (0.0, 0.5, 1.0)] == [1.0, 0.75, 0.5]
    assert [bc_branch_ess_floor(a, 0.5, ramp=False) for a in (0.0, 1.0)] == [0.5, 0.5]
