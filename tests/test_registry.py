"""The registry: entry points declare every shipped method; `import mssbcr` imports no backend."""

from __future__ import annotations

import subprocess
import sys

import mssbcr
from mssbcr import registry

SHIPPED = {"insertion", "greedy", "el", "refine", "ortools", "pyvrp", "cpsat", "milp", "bruteforce", "grip"}


def test_every_shipped_method_is_registered():
    assert SHIPPED <= set(mssbcr.methods())
    for name in SHIPPED:
        spec = registry.get(name)
        assert spec.name == name and spec.description


def test_import_is_light():
    code = (
        "import sys, mssbcr; mssbcr.methods(); "
        "heavy = [m for m in ('torch', 'ortools', 'pyvrp', 'cvxpy', 'highspy', 'numba', 'solvers.grip.inference') "
        "if m in sys.modules]; print(heavy)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_mssbcr_never_imports_solvers():
    import pathlib

    root = pathlib.Path(mssbcr.__file__).parent
    offenders = [
        str(p.relative_to(root))
        for p in root.rglob("*.py")
        if any(
            line.lstrip().startswith(("import solvers", "from solvers"))
            for line in p.read_text(encoding="utf-8").splitlines()
        )
    ]
    assert offenders == []


def test_refresh_reloads_entry_points():
    before = dict(registry.all_specs())
    registry.refresh()
    assert dict(registry.all_specs()).keys() == before.keys()
