"""Gap and agreement arithmetic (mssbcr.metrics)."""

from __future__ import annotations

import pytest

import mssbcr
from mssbcr.metrics import gap, gap_to_reference, meets


@pytest.mark.parametrize(
    ("value", "bound", "expected"),
    [
        (1.0, 1.0 + 5e-7, True),  # within 1e-6 relative
        (1.0, 1.0 + 2e-6, False),
        (1e6, 1e6 + 0.5, True),
        (1e6, 1e6 + 5.0, False),
        (4.03e-9, 4.61e-9, False),  # 13% apart at a tiny scale: not optimal (max(1, |bound|) said it was)
        (4.61e-9, 4.61e-9 * (1 + 1e-7), True),
        (0.0, 0.0, True),
        (0.0, 1e-13, True),  # float dust around zero
        (0.0, 1e-9, False),
    ],
)
def test_meets_is_relative_at_every_scale(value, bound, expected):
    assert meets(value, bound) is expected


def test_a_tiny_reward_instance_is_certified_like_its_unit_scale_twin():
    """The same instance with rewards times 1e-9: the same status, never OPTIMAL on a wrong value."""
    inst = mssbcr.generators.uniform(2, 7, seed=3)
    tiny = mssbcr.Instance(depots=inst.depots, nodes=inst.nodes, rewards=inst.rewards * 1e-9, budgets=inst.budgets)
    exact = mssbcr.solve(tiny, method="bruteforce")
    assert exact.status is mssbcr.Status.OPTIMAL
    assert exact.reward == pytest.approx(mssbcr.solve(inst, method="bruteforce").reward * 1e-9, rel=1e-9)
    # a claim that is 10% short of the optimum does not meet the bound, whatever the scale
    assert not meets(0.9 * exact.reward, exact.reward)


def test_gap_formulas():
    assert gap(9.0, 10.0) == pytest.approx(0.1)
    assert gap(0.0, 0.0) == 0.0 and gap(1.0, None) is None
    assert gap_to_reference(11.0, 10.0) == pytest.approx(-0.1)
