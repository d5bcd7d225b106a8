"""The house rules that keep the backends one algorithm each (issue #22), checked on the source itself.

- No module under ``solvers/`` outside the composition package ``solvers/compose/`` calls :func:`mssbcr.solve`,
  uses :mod:`mssbcr.registry` or :mod:`mssbcr.compose`, or imports another backend family: composing methods
  has one home. ``solvers/routing/`` (shared kernels) is the only family every backend may import.
- :mod:`mssbcr` never imports a backend (``solvers``).
- No module in ``mssbcr/`` or ``solvers/`` is over 600 lines; no function in ``mssbcr/``, ``solvers/`` or
  ``benchmarks/`` is over 80 lines.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FAMILIES = ("heuristics", "exact", "grip", "references")
#: What a backend may take from the registry: the declarations, not the lookup.
DECLARATIONS = ("mssbcr.registry.MethodSpec", "mssbcr.registry.Outcome")
SHARED = ("routing", "compose")
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 80


def _modules(*roots: str) -> list[Path]:
    return sorted(p for root in roots for p in (REPO / root).rglob("*.py") if "__pycache__" not in p.parts)


def _family(path: Path) -> str | None:
    rel = path.relative_to(REPO).parts
    return rel[1] if rel[0] == "solvers" and len(rel) > 2 else None


def _imported(tree: ast.AST, path: Path) -> list[tuple[int, str]]:
    """``(line, dotted module)`` of every import, relative ones resolved against ``path``."""
    package = list(path.relative_to(REPO).with_suffix("").parts)
    if package[-1] != "__init__":
        package = package[:-1]
    else:
        package = package[:-1]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package[: len(package) - node.level + 1]
                base = ".".join([*parent, base] if base else parent)
            out.append((node.lineno, base))
            out += [(node.lineno, f"{base}.{a.name}") for a in node.names]
    return out


def _solve_calls(tree: ast.AST) -> list[int]:
    """Lines that call ``mssbcr.solve(...)`` or a ``solve`` imported from mssbcr."""
    names = {
        a.asname or a.name
        for n in ast.walk(tree)
        if isinstance(n, ast.ImportFrom) and n.module == "mssbcr"
        for a in n.names
        if a.name == "solve"
    }
    lines = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            f = node.func
            if (
                isinstance(f, ast.Attribute)
                and f.attr == "solve"
                and isinstance(f.value, ast.Name)
                and f.value.id == "mssbcr"
            ) or (isinstance(f, ast.Name) and f.id in names):
                lines.append(node.lineno)
    return lines


BACKENDS = [p for p in _modules("solvers") if _family(p) in FAMILIES]


@pytest.mark.parametrize("path", BACKENDS, ids=lambda p: str(p.relative_to(REPO)))
def test_a_backend_calls_no_other_method(path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    own = _family(path)
    bad = []
    imports = _imported(tree, path)
    named = {mod for _, mod in imports}
    for line, mod in imports:
        parts = mod.split(".")
        if mod in DECLARATIONS or (
            mod == "mssbcr.registry"
            and any(d in named for d in DECLARATIONS)
            and all(m in DECLARATIONS for m in named if m.startswith("mssbcr.registry."))
        ):
            continue
        if parts[:2] in (["mssbcr", "registry"], ["mssbcr", "compose"]):
            bad.append(f"line {line}: imports {mod}")
        elif parts[0] == "solvers" and len(parts) > 1 and parts[1] in FAMILIES and parts[1] != own:
            bad.append(f"line {line}: imports {mod} (another backend family)")
    bad += [f"line {line}: calls mssbcr.solve" for line in _solve_calls(tree)]
    assert not bad, f"{path.relative_to(REPO)} reaches another method outside solvers/compose/: {bad}"


@pytest.mark.parametrize("path", _modules("mssbcr"), ids=lambda p: str(p.relative_to(REPO)))
def test_the_core_imports_no_backend(path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    bad = [f"line {line}: {mod}" for line, mod in _imported(tree, path) if mod.split(".")[0] == "solvers"]
    assert not bad, f"{path.relative_to(REPO)} imports a backend: {bad}"


def test_the_rule_sees_a_back_door(tmp_path):
    """The checks above find what they look for (a fake module in a fake family)."""
    fake = REPO / "solvers" / "grip" / "_probe.py"
    tree = ast.parse("from mssbcr import registry, solve\nimport solvers.heuristics.insertion\nsolve(1)\n")
    mods = [m for _, m in _imported(tree, fake)]
    assert "mssbcr.registry" in mods and "solvers.heuristics.insertion" in mods
    assert _solve_calls(tree) == [3]
    rel = ast.parse("from ..heuristics import insertion\n")
    assert "solvers.heuristics.insertion" in [m for _, m in _imported(rel, fake)]


def test_no_module_is_over_600_lines():
    long = {
        str(p.relative_to(REPO)): n
        for p in _modules("mssbcr", "solvers")
        if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES
    }
    assert not long, f"modules over {MAX_MODULE_LINES} lines: {long}"


def test_no_function_is_over_80_lines():
    long = {}
    for p in _modules("mssbcr", "solvers", "benchmarks"):
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long[f"{p.relative_to(REPO)}:{node.name}"] = n
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines: {long}"
