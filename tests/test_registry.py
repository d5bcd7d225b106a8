"""The registry: entry points declare every shipped method; `import mssbcr` imports no backend."""

from __future__ import annotations

import subprocess
import sys

import mssbcr
from mssbcr import registry

SHIPPED = {
    "insertion",
    "city",
    "greedy",
    "el",
    "refine",
    "ortools",
    "pyvrp",
    "cpsat",
    "milp",
    "bnp",
    "bruteforce",
    "grip",
}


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


def test_warm_up_is_lazy_shared_and_once_per_process(monkeypatch):
    import types

    mod = types.ModuleType("_mssbcr_test_warm")
    mod.calls = 0

    def warm():
        mod.calls += 1

    mod.warm = warm
    monkeypatch.setitem(sys.modules, mod.__name__, mod)
    monkeypatch.setattr(registry, "_WARMED", {})
    a = registry.MethodSpec(name="a", target="x:y", description="", warmup=f"{mod.__name__}:warm")
    b = registry.MethodSpec(name="b", target="x:y", description="", warmup=f"{mod.__name__}:warm")
    assert mod.calls == 0  # declaring a spec imports nothing
    seconds = a.warm_up()
    assert isinstance(seconds, float) and seconds >= 0 and mod.calls == 1
    assert a.warm_up() is None and b.warm_up() is None and mod.calls == 1  # same warm-up: one run
    assert registry.MethodSpec(name="c", target="x:y", description="").warm_up() is None


def test_every_shipped_warm_up_names_a_function():
    for name in SHIPPED:
        w = registry.get(name).warmup
        if isinstance(w, str):
            module, _, attr = w.partition(":")
            assert attr and callable(getattr(__import__(module, fromlist=[attr]), attr)), w
