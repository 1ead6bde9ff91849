"""The O2O schedule: BC weight f(t) and exploration scale g(t) at every boundary."""

import pytest

from lerobot_o2o.policies.o2o_td3.schedule import O2OSchedule


def test_values_at_every_boundary():
    s = O2OSchedule(offline_steps=100, transition_steps=50)
    assert [s.bc_weight(t) for t in (0, 100, 101, 125, 149, 150, 151, 10_000)] == pytest.approx(
        [1.0, 1.0, 0.98, 0.5, 0.02, 0.0, 0.0, 0.0]
    )
    assert [s.exploration_scale(t) for t in (0, 100, 125, 150, 10_000)] == pytest.approx([0, 0, 0.5, 1, 1])
    assert [s.phase(t) for t in (0, 100, 101, 149, 150)] == ["offline"] * 2 + ["transition"] * 2 + ["online"]


def test_bc_term_exactly_zero_after_and_noise_exactly_zero_before_the_transition():
    s = O2OSchedule(offline_steps=10, transition_steps=7)
    assert all(s.bc_weight(t) == 0.0 for t in range(17, 40))
    assert all(s.exploration_scale(t) == 0.0 for t in range(0, 11))


def test_abrupt_switch_and_the_two_schedules_sum_to_one():
    s = O2OSchedule(offline_steps=5, transition_steps=0)
    assert [s.bc_weight(t) for t in (5, 6)] == [1.0, 0.0]
    s = O2OSchedule(offline_steps=3, transition_steps=9)
    assert all(s.bc_weight(t) + s.exploration_scale(t) == pytest.approx(1.0) for t in range(20))


def test_negative_steps_are_rejected():
    with pytest.raises(ValueError, match="schedule steps must be >= 0"):
        O2OSchedule(offline_steps=-1, transition_steps=5)
