"""GRIP's search mode (``method="grip", search=True``): the time it spends, its phases, its ablation start, its
errors (the benchmark script benchmarks/grip_search.py: tests/benchmarks/test_grip_search.py)."""

from __future__ import annotations

import itertools
import time

import pytest

import mssbcr
from mssbcr import InvalidParameterError
from mssbcr.generators import uniform
from solvers.grip import checkpoint as ckpt
from tests.timing import allowed, load_factor

pytest.importorskip("pyvrp", reason="search mode's last phase is PyVRP: pip install 'mssbcr[references]'")
needs_weights = pytest.mark.skipif(not ckpt.resolve_checkpoint(None).is_file(), reason="no shipped GRIP weights")


@needs_weights
def test_search_spends_the_limit_and_beats_its_own_start():
    inst = uniform(5, 60, seed=3)
    plain = mssbcr.solve(inst, "grip")
    policy = mssbcr.solve(inst, "grip", empty_start=False)  # the greedy decoding alone
    res = mssbcr.solve(inst, "grip", search=True, time_limit=0.6)
    s = res.stats
    # every phase ran, in order, and each is at least as good as the one before
    assert s["search"] and s["start"] == "grip" and s["pyvrp_iterations"] > 0
    assert s["start_reward"] <= s["refine_reward"] <= s["pyvrp_reward"] == pytest.approx(res.reward)
    assert res.reward >= plain.reward - 1e-9  # sampling keeps the greedy decoding among its candidates
    assert s["search_s"] >= 0.5 * 0.6  # it used the limit, not only GRIP's fraction of a second
    times = [t for t, _ in res.incumbents]
    values = [v for _, v in res.incumbents]
    assert len(values) >= 2 and values[-1] == res.reward
    assert all(a <= b for a, b in itertools.pairwise(times)) and all(a < b for a, b in itertools.pairwise(values))
    assert times[0] < 0.3 * 0.6 * load_factor()  # GRIP's decoding comes first, within its share (of CPU)
    assert values[0] == pytest.approx(policy.reward)  # the first incumbent is the greedy decoding
    assert s["start_reward"] >= plain.reward - 1e-9  # the empty start is among the starting candidates too


@needs_weights
def test_the_whole_call_honours_the_limit_on_a_large_instance():
    # without deadlines the sampling, refine's rounds and PyVRP's default time (5 s here) would take far longer
    inst = uniform(10, 500, seed=0)
    # warm-ups outside the timing (a warm-up may depend on the call's parameters: the same ones)
    mssbcr.solve(uniform(2, 6, seed=0), "grip", search=True, time_limit=0.1, samples=256)
    start = time.perf_counter()
    res = mssbcr.solve(inst, "grip", search=True, time_limit=0.8, samples=256)
    assert time.perf_counter() - start <= allowed(0.8)
    assert res.feasible and res.incumbents[-1][1] == res.reward


def test_insertion_start_is_the_same_search_from_insertion():
    inst = uniform(4, 40, seed=1)
    ins = mssbcr.solve(inst, "insertion")
    res = mssbcr.solve(inst, "grip", search=True, start="insertion", time_limit=0.4)
    assert res.stats["start"] == "insertion"
    assert res.stats["start_reward"] == pytest.approx(ins.reward)
    assert res.incumbents[0][1] == pytest.approx(ins.reward)
    assert res.reward >= ins.reward and res.stats["pyvrp_iterations"] > 0


def test_search_with_an_unlearned_stage_needs_no_weights(tiny_checkpoint):
    # the untrained tiny policy: the start's first candidate is its greedy decoding scored as one pass scores
    # it, and the start keeps the better of that and the empty start (start_reward: the checker's value)
    inst = uniform(3, 25, seed=2)
    policy = mssbcr.solve(inst, "grip", checkpoint=tiny_checkpoint, empty_start=False)
    plain = mssbcr.solve(inst, "grip", checkpoint=tiny_checkpoint)
    res = mssbcr.solve(inst, "grip", search=True, time_limit=0.3, checkpoint=tiny_checkpoint, samples=8)
    assert res.feasible and res.incumbents[0][1] == pytest.approx(policy.reward)
    assert res.stats["start_reward"] >= plain.reward - 1e-9
    # no learned stage: the nearest-depot assignment, scored as one pass scores it, comes first
    one_pass = mssbcr.solve(inst, "grip", stages="s3s4", base_assignment="nearest")
    s3 = mssbcr.solve(inst, "grip", search=True, time_limit=0.3, stages="s3s4", base_assignment="nearest")
    assert s3.feasible and s3.incumbents[0][1] == pytest.approx(one_pass.reward)
    assert s3.stats["start_reward"] >= one_pass.reward - 1e-9


def test_every_stat_is_there_when_the_start_uses_the_whole_limit():
    # a busy machine once made the start use the whole limit: refine and PyVRP are skipped, and say so
    inst = uniform(3, 25, seed=2)
    res = mssbcr.solve(inst, "grip", search=True, time_limit=0.001, stages="s3s4", base_assignment="nearest")
    s = res.stats
    assert res.feasible and s["pyvrp_iterations"] == 0 and s["pyvrp_skipped"] == "no time left"
    assert s["refine_skipped"] == "no time left" and s["refine_reward"] == s["start_reward"] == res.reward
    assert s["pyvrp_reward"] == res.reward and s["search_s"] >= s["start_s"] > 0


def test_search_defaults_yield_to_explicit_keywords(tiny_checkpoint):
    from solvers.grip.inference import GripParams
    from solvers.grip.search import SEARCH_DEFAULTS

    p = GripParams.from_kwargs(search=True, samples=5)
    assert p.samples == 5 and p.augment == SEARCH_DEFAULTS["augment"] and p.threads == 1
    assert GripParams.from_kwargs().samples == 0  # no search, no search defaults


@pytest.mark.parametrize(
    ("params", "limit", "message"),
    [
        ({"search": True}, None, "search=True needs a time_limit (search mode spends the whole limit), got None"),
        ({"search": "yes"}, 1.0, "search must be True or False, got 'yes'"),
        ({"start": "insertion"}, 1.0, "start='insertion' is a search-mode option: pass search=True with it"),
        ({"search": True, "start": "greedy"}, 1.0, "start must be one of 'grip', 'insertion', got 'greedy'"),
        ({"threads": 0}, 1.0, "threads must be None or an integer in [1, 4096], got 0"),
    ],
)
def test_bad_search_parameters_are_named(params, limit, message):
    with pytest.raises(InvalidParameterError) as err:
        mssbcr.solve(uniform(2, 5, seed=0), "grip", time_limit=limit, **params)
    assert message in str(err.value)


def test_cli_param_search_true(tmp_path):
    from mssbcr.cli import main
    from mssbcr.io import write_instance

    path = tmp_path / "u.json"
    write_instance(uniform(2, 12, seed=0), path)
    out = tmp_path / "r.csv"
    code = main(
        [
            "solve",
            str(path),
            "--method",
            "grip",
            "--time-limit",
            "0.3",
            "--param",
            "search=true",
            "--param",
            "start=insertion",
            "--out",
            str(out),
            "--no-progress",
            "--jobs",
            "1",
        ]
    )
    assert code == 0
    rows = mssbcr.read_results(out)
    assert len(rows) == 1 and float(rows[0]["reward"]) > 0
