"""``grip`` at city scale: GRIP's core on cells of the agents, the tours merged, then ``city`` from them."""

from __future__ import annotations

import numpy as np
import pytest

import mssbcr
import mssbcr.instance
from mssbcr import InstanceTooLargeError, InvalidParameterError, Solution
from mssbcr.generators import uniform
from mssbcr.network import street_grid
from solvers.compose import cells
from tests.timing import allowed


@pytest.fixture
def small_limit(monkeypatch):
    """Instances above 300 locations count as city scale (no dense matrix)."""
    monkeypatch.setattr(mssbcr.instance, "DENSE_LIMIT", 300)


def test_the_cells_split_the_agents_and_give_each_reachable_site_to_one_cell():
    inst = uniform(9, 600, seed=4, budget_range=(0.2, 0.8))
    parts = cells.partition(inst, cell_agents=3, seed=0)
    agents = np.concatenate([a for a, _ in parts])
    nodes = np.concatenate([n for _, n in parts])
    assert sorted(agents.tolist()) == list(range(9))  # every agent in exactly one cell
    assert len(set(nodes.tolist())) == nodes.size  # no site in two cells
    out, back = inst.depot_distances()
    for a, n in parts:
        ratio = (out[inst.starts[a]][:, n] + back[inst.ends[a]][:, n]) / inst.budgets[a][:, None]
        assert (ratio.min(axis=0) <= 1.0 + 1e-9).all()  # a cell's sites are reachable by one of its agents
    reach = ((out[inst.starts] + back[inst.ends]) / inst.budgets[:, None]).min(axis=0) <= 1.0
    assert nodes.size == int(reach.sum())  # and every reachable site is in a cell (none above CELL_NODES here)
    assert 2 <= len(parts) <= 3


def test_a_cell_keeps_its_cheapest_sites_above_the_cap(monkeypatch):
    monkeypatch.setattr(cells, "CELL_NODES", 50)
    inst = uniform(2, 400, seed=1, budget_range=(3.0, 3.0))  # every site reachable by both agents
    ((agents, nodes),) = cells.partition(inst, cell_agents=2, seed=0)
    assert nodes.size == 50 and agents.tolist() == [0, 1]
    sub = cells.cell_instance(inst, agents, nodes, 0)
    assert sub.num_nodes == 50 and sub.num_agents == 2 and sub.dense
    np.testing.assert_allclose(sub.nodes, inst.nodes[nodes])
    np.testing.assert_allclose(sub.depots[sub.starts], inst.depots[inst.starts[agents]])


def test_a_cell_with_too_many_sites_is_split_between_its_agents(monkeypatch):
    monkeypatch.setattr(cells, "CELL_SPLIT", 100)
    inst = uniform(9, 600, seed=4, budget_range=(0.2, 0.8))
    parts = cells.partition(inst, cell_agents=9, seed=0)  # one k-means group: the splits make the cells
    assert len(parts) > 1
    assert sorted(np.concatenate([a for a, _ in parts]).tolist()) == list(range(9))
    nodes = np.concatenate([n for _, n in parts])
    assert len(set(nodes.tolist())) == nodes.size
    assert all(n.size <= 100 for a, n in parts if a.size > 1)  # only a single agent's cell may hold more
    whole = cells.partition(inst, cell_agents=9, seed=0)
    assert all((a1 == a2).all() and (n1 == n2).all() for (a1, n1), (a2, n2) in zip(parts, whole, strict=True))


def test_the_cells_run_side_by_side_with_the_answer_of_one_process(small_limit):
    inst = uniform(9, 700, seed=6)
    one = mssbcr.solve(inst, "grip", city_iterations=50, workers=1)
    two = mssbcr.solve(inst, "grip", city_iterations=50, workers=2)
    assert one.stats["workers"] == 1 and two.stats["workers"] == 2 and two.stats["cells_solved"] >= 2
    assert two.solution.tours == one.solution.tours
    timed = mssbcr.solve(inst, "grip", city_iterations=50, workers=2, time_limit=1.0)
    assert timed.feasible and timed.runtime <= allowed(1.0, 0.5)


def test_the_cells_stay_in_one_process_where_forking_is_unsafe():
    import threading

    assert cells.workers_for(4, 3) == 3 and cells.workers_for(2, 1) == 1
    assert cells.workers_for(4, 3, device="cuda") == 1  # CUDA does not survive a fork
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    service = threading.Thread(target=stop.wait, daemon=True)  # a progress monitor, a kernel's I/O thread
    service.start()
    try:
        assert cells.workers_for(4, 3) == 3
        other.start()
        assert cells.workers_for(4, 3) == 1  # a lock the caller's thread holds would stay held in a child
    finally:
        stop.set()
        other.join()
        service.join()
    with pytest.raises(InvalidParameterError, match="workers must be"):
        mssbcr.solve(uniform(2, 20, seed=0), "grip", workers=0)


def test_grip_above_the_limit_runs_on_cells_and_beats_their_merged_answer(small_limit):
    inst = uniform(6, 500, seed=3)
    assert not inst.dense
    res = mssbcr.solve(inst, "grip", city_iterations=100)
    assert res.feasible and res.stats["scale"] == "cells"
    assert res.stats["cells"] == res.stats["cells_solved"] == 2
    assert res.reward >= res.stats["start_reward"] - 1e-9  # city only keeps what is at least as good
    assert res.stats["city_iterations"] == 100
    assert res.bound is not None and res.bound >= res.reward
    assert "dist" not in inst.__dict__  # the whole instance's dense matrix was never built
    again = mssbcr.solve(inst, "grip", city_iterations=100)
    assert again.solution.tours == res.solution.tours  # deterministic without a time limit


def test_grip_cells_collect_more_than_granular_insertion_builds(small_limit):
    inst = uniform(6, 600, seed=5, budget_range=(0.5, 1.5))
    grip = mssbcr.solve(inst, "grip", city_iterations=0)
    ins = mssbcr.solve(inst, "insertion", polish=0)
    assert grip.reward >= ins.reward


def test_grip_search_mode_above_the_limit_keeps_its_time_limit(small_limit):
    inst = uniform(6, 500, seed=3)
    res = mssbcr.solve(inst, "grip", search=True, time_limit=2.0)
    assert res.feasible and res.stats["scale"] == "cells"
    assert res.runtime <= allowed(2.0, 0.5)
    assert res.stats["city_iterations"] > 0  # city ran until the deadline


def test_grip_refuses_refine_top_and_street_networks_above_the_limit(small_limit):
    with pytest.raises(InvalidParameterError, match=r"refine_top must be 0 above DENSE_LIMIT.*got 2"):
        mssbcr.solve(uniform(6, 500, seed=3), "grip", refine_top=2)
    rng = np.random.default_rng(0)
    chosen = rng.choice(400, size=305, replace=False)
    net = mssbcr.Instance.from_graph(
        street_grid(20, 20, seed=0),
        depots=[int(chosen[0])],
        sites=[int(v) for v in chosen[1:]],
        rewards=np.ones(304),
        budgets=[20.0],
    )
    with pytest.raises(InstanceTooLargeError, match=r"method 'grip' at city scale needs coordinates.*'city'"):
        mssbcr.solve(net, "grip")


def test_city_starts_from_an_initial_solution_and_keeps_it_feasible(small_limit):
    inst = uniform(4, 400, seed=2)
    start = mssbcr.solve(inst, "insertion", polish=0)
    res = mssbcr.solve(inst, "city", initial=start.solution, iterations=0)
    assert res.feasible and res.reward >= start.reward - 1e-9
    with pytest.raises(InvalidParameterError, match="initial solution is infeasible"):
        far = [[int(np.argmax(np.hypot(*(inst.nodes - inst.depots[0]).T)))]] + [[] for _ in range(3)]
        tiny = inst.replace(budgets=np.full(4, 1e-3))
        mssbcr.solve(tiny, "city", initial=Solution(far))


def test_ctrl_c_stops_grip_at_city_scale_with_130_and_no_worker_left(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    psutil = pytest.importorskip("psutil")
    path = mssbcr.write_instance(uniform(12, mssbcr.instance.DENSE_LIMIT + 200, seed=0), tmp_path / "city.json")
    cmd = [sys.executable, "-m", "mssbcr", "solve", str(path), "--method", "grip", "--param", "search=true"]
    cmd += ["--time-limit", "60", "--out", str(tmp_path / "out.csv"), "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        end = time.monotonic() + 60
        children: list = []
        while time.monotonic() < end and proc.poll() is None:  # until the cells' workers run (one core: none)
            children = psutil.Process(proc.pid).children(recursive=True)
            if len(children) >= 2 or ((os.cpu_count() or 1) < 2 and time.monotonic() > end - 55):
                break
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.3)
        t0 = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does: the whole process group
        _, err = proc.communicate(timeout=30)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    assert "interrupted (SIGINT)" in err and "Traceback" not in err, err
    assert took < 10.0, took
    _, alive = psutil.wait_procs(children, timeout=10)
    assert alive == []
