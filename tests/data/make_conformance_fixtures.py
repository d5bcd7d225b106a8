"""Writes the conformance suite's fixtures (tests/data/Conformance*.json, AgentReachesNothing.json) and their
optima by bruteforce (tests/data/ConformanceOptima.json).

    python tests/data/make_conformance_fixtures.py

Run from the repository root; rerunning rewrites identical files. tests/solvers/test_conformance.py loads the
files and compares every backend with the stored optima; its re-derivation test recomputes them by bruteforce.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import mssbcr
from mssbcr.generators import uniform

DATA = Path(__file__).resolve().parent
OPTIMA = DATA / "ConformanceOptima.json"
COMMAND = "python tests/data/make_conformance_fixtures.py"


def _named(inst: mssbcr.Instance, name: str) -> mssbcr.Instance:
    return mssbcr.Instance(
        depots=inst.depots,
        nodes=inst.nodes,
        rewards=inst.rewards,
        budgets=inst.budgets,
        starts=inst.starts,
        ends=inst.ends,
        distances=inst.distances,
        name=name,
    )


def fixtures() -> dict[str, mssbcr.Instance]:
    """File name -> instance (the instance's name is the file's stem)."""
    rng = np.random.default_rng(7)
    asym = rng.uniform(0.1, 1.0, size=(7, 7))
    np.fill_diagonal(asym, 0.0)
    built = {
        "ConformanceUniformM2N6": uniform(2, 6, seed=0),
        "ConformanceUniformM3N8": uniform(3, 8, seed=1),
        "ConformanceSharedStartEndsDiffer": mssbcr.Instance(
            depots=[[0.0, 0.0], [1.0, 1.0]],
            nodes=rng.random((7, 2)).tolist(),
            rewards=rng.integers(1, 10, size=7).astype(float).tolist(),
            budgets=[1.8, 1.8],
            starts=[0, 0],
            ends=[1, 1],
        ),
        "AgentReachesNothing": mssbcr.Instance(
            depots=[[0.0, 0.0], [0.9, 0.9]],
            nodes=[[0.1, 0.1], [0.2, 0.3], [0.4, 0.1], [0.3, 0.3], [0.5, 0.5]],
            rewards=[1.0, 2.0, 3.0, 1.5, 0.5],
            budgets=[1.2, 0.0],
        ),
        "ConformanceSingleAgentN8": uniform(1, 8, seed=3),
        "ConformanceExplicitAsymmetricM2N5": mssbcr.Instance(
            depots=[[0.0, 0.0], [1.0, 0.0]],
            nodes=rng.random((5, 2)).tolist(),
            rewards=[1.0, 1.0, 2.0, 3.0, 5.0],
            budgets=[1.5, 1.0],
            distances=asym.tolist(),
        ),
        "ConformanceNoNodesTwoAgents": mssbcr.Instance(depots=[[0.0, 0.0]], nodes=[], rewards=[], budgets=[1.0, 2.0]),
    }
    return {f"{stem}.json": _named(inst, stem) for stem, inst in built.items()}


def optimum(inst: mssbcr.Instance) -> float:
    res = mssbcr.solve(inst, "bruteforce")
    assert res.status is mssbcr.Status.OPTIMAL, res.summary()
    return res.reward


def main() -> None:
    optima = {}
    for file, inst in fixtures().items():
        mssbcr.write_instance(inst, DATA / file)
        optima[file] = optimum(inst)
    about = (
        "optimum of each conformance fixture here, by the bruteforce backend; the instances and these values "
        f"are written by `{COMMAND}`"
    )
    OPTIMA.write_text(json.dumps({"about": about, "command": COMMAND, "optima": optima}, indent=1) + "\n")


if __name__ == "__main__":
    main()
