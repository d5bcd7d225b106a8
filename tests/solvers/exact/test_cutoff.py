"""``bnp``'s ``cutoff``: only solutions worth more than it are searched for; the certificate stays valid whether
the cutoff lies below the optimum (the optimum is found and proven) or at or above it (the bound is the cutoff)."""

from __future__ import annotations

import math

import pytest

import mssbcr
from mssbcr import Status

COMMON = dict(method="bnp", time_limit=60, warm_start=False, compact_nodes=0)


def _case(seed: int) -> mssbcr.Instance:
    from exact_instances import random_instance

    kind = dict(open_paths=seed % 4 == 1, shared_depot=seed % 4 == 2, non_metric=seed % 4 == 3)
    return random_instance(2 + seed % 3, 12 + seed % 7, seed, **kind)


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 6])
def test_a_cutoff_below_the_optimum_changes_nothing_but_the_time(seed):
    inst = _case(seed)
    plain = mssbcr.solve(inst, **COMMON)
    assert plain.status is Status.OPTIMAL
    for below in (plain.reward - 1e-6 * max(1.0, plain.reward), 0.5 * plain.reward, -3.0):
        res = mssbcr.solve(inst, **COMMON, cutoff=below)
        assert res.status is Status.OPTIMAL
        assert res.reward == pytest.approx(plain.reward, rel=1e-9)
        assert res.bound == pytest.approx(plain.reward, rel=1e-6)  # (the optimality tolerance)


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 6])
def test_a_cutoff_at_or_above_the_optimum_certifies_the_cutoff(seed):
    """At the optimum or above, nothing better exists: the bound is the cutoff (valid), the answer is feasible
    and worth at most the optimum, and it is OPTIMAL only when its value meets the bound."""
    inst = _case(seed)
    opt = mssbcr.solve(inst, **COMMON).reward
    for cut in (opt, opt + 0.5, 2 * opt + 1):
        res = mssbcr.solve(inst, **COMMON, cutoff=cut)
        assert res.bound >= opt - 1e-9
        assert res.reward <= opt + 1e-9
        if res.status is Status.OPTIMAL:
            assert res.reward == pytest.approx(opt, rel=1e-9)


def test_a_cutoff_one_unit_below_the_optimum_with_integer_rewards():
    """The anchor's setting (``-u``: the optimum minus one): the optimum is found and proven."""
    import numpy as np

    inst = _case(1)
    inst = inst.replace(rewards=np.round(10 * np.asarray(inst.rewards)))
    opt = mssbcr.solve(inst, **COMMON).reward
    res = mssbcr.solve(inst, **COMMON, cutoff=opt - 1)
    assert res.status is Status.OPTIMAL and res.reward == opt


@pytest.mark.parametrize("bad", [math.nan, math.inf, "10", True])
def test_cutoff_is_checked(bad):
    with pytest.raises(mssbcr.InvalidParameterError, match="cutoff"):
        mssbcr.solve(_case(0), **COMMON, cutoff=bad)
