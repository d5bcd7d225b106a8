"""Rebuild the reference TOP solutions checked by ``tests/test_top.py`` (run by hand, not by the tests).

``python tests/data/top_solutions/make.py`` solves a few shipped Chao instances with PyVRP (prize-collecting,
``max_distance``, distinct start and end depots) on distances scaled by 10^4 and rounded *up*, so every
PyVRP-feasible route is feasible with the real Euclidean distances. A solution is written (as
``mssbcr.solution.v1``) only when its reward, re-measured by ``mssbcr.evaluate``, equals the value in
``instances/top/best_known.csv``; otherwise the script says so and writes nothing for that instance.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import mssbcr
from mssbcr.datasets import data_path
from mssbcr.top import read_top, read_top_best_known

INSTANCES = ["p1.2.h", "p3.3.k", "p5.2.m", "p7.2.d"]
SCALE = 10_000
PRIZE_SCALE = 10**6


def solve(inst: mssbcr.Instance, seconds: float) -> mssbcr.Solution:
    import pyvrp
    from pyvrp.stop import MaxRuntime

    model = pyvrp.Model()
    locs = [model.add_location(x=0, y=0) for _ in range(inst.num_locations)]
    D = inst.num_depots
    depots = [model.add_depot(locs[k]) for k in range(D)]
    for i, r in enumerate(inst.rewards):
        model.add_client(locs[D + i], prize=round(float(r) * PRIZE_SCALE), required=False)
    for a in inst.agents:
        model.add_vehicle_type(
            1,
            start_depot=depots[a.start],
            end_depot=depots[a.end],
            max_distance=math.floor(a.budget * SCALE),
        )
    d = inst.dist
    for a, u in enumerate(locs):
        for b, v in enumerate(locs):
            if a != b:
                model.add_edge(u, v, distance=math.ceil(d[a, b] * SCALE))
    res = model.solve(stop=MaxRuntime(seconds), seed=0, display=False)
    tours = [[] for _ in range(inst.num_agents)]
    for route in res.best.routes():
        tours[route.vehicle_type()] = [int(a.idx) for a in route if a.is_client()]
    return mssbcr.Solution(tours)


def main() -> None:
    best = read_top_best_known()
    here = Path(__file__).resolve().parent
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 2.0
    for stem in INSTANCES:
        inst = read_top(data_path("top", "chao1996", f"{stem}.txt"))
        sol = solve(inst, seconds)
        ev = mssbcr.evaluate(inst, sol)
        target = best[stem].value
        if ev.feasible and ev.reward == target:
            mssbcr.write_solution(sol, here / f"{stem}.json", instance_name=stem)
            print(f"{stem}: reward {ev.reward:g} = best known, written")
        else:
            print(f"{stem}: reward {ev.reward:g} (feasible {ev.feasible}), best known {target:g}: skipped")


if __name__ == "__main__":
    main()
