"""The probe of the warm-up tests: which numba specialisations solving adds after the methods' warm-ups."""

from __future__ import annotations

import json
import subprocess
import sys

# In a fresh process: run the methods' warm-ups, then count, for every numba function of the solvers, the
# specialisations that solving real instances (Euclidean, explicit matrix, one agent) adds. Anything added
# would have been compiled or loaded inside the solve's clock.
SCRIPT = r"""
import json, sys, warnings
import numpy as np
import mssbcr
from mssbcr import registry
from numba.core.registry import CPUDispatcher

runs = json.loads(sys.argv[1])  # [[method, params], ...]
for m, _ in runs:
    spec = registry.get(m)
    spec.load()
    spec.warm_up()


def snapshot():
    out = {}
    for name, mod in list(sys.modules.items()):
        if name.startswith("solvers."):
            for k, v in vars(mod).items():
                if isinstance(v, CPUDispatcher):
                    out[f"{v.__module__}.{v.__qualname__}"] = len(v.signatures)
    return out


before = snapshot()
u = mssbcr.generators.uniform(3, 40, seed=1)
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    explicit = mssbcr.Instance(
        depots=u.coords[: u.num_depots], nodes=u.coords[u.num_depots :], rewards=u.rewards, budgets=u.budgets,
        starts=u.starts, ends=u.ends, distances=np.array(u.dist),
    )
for m, params in runs:
    for inst in (u, explicit, mssbcr.generators.uniform(1, 5, seed=0)):
        mssbcr.solve(inst, m, time_limit=5.0, **params)
after = snapshot()
print(json.dumps({k: [before.get(k, 0), v] for k, v in after.items() if v != before.get(k, 0)}))
"""


def compiled_while_solving(runs: list[tuple[str, dict]], timeout: float = 240) -> dict:
    """``{numba function: [specialisations before, after]}`` of those solving ``runs`` added after the
    warm-ups of their methods (in a fresh process)."""
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT, json.dumps(runs)],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])
