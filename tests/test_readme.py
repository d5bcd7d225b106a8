"""The commands of the README and of the documentation site run as written, and CI installs exactly as the
README says.

Every fenced ```bash and ```python block of README.md and of the site's pages (``docs/*.md``) is found here (not
a hand-copied list, so an edit cannot escape this file) and run in a fresh temporary folder that sees the
repository's ``instances/`` through a symlink, with the current interpreter's ``bin/`` first on ``PATH`` (so
``mssbcr`` and ``python`` are this project's); a block whose text is the same on two pages runs once. Each block
must exit 0 without a traceback. The only parts not run are the set-up and test commands themselves
(:data:`SETUP_COMMANDS`: creating the venv, installing, linting, building the site and running this suite), which
CI runs (``.ci/run``, checked here to hold the README's two set-up commands verbatim; a page that shows them
shows them verbatim too). ```console (shell) and ```py (Python) blocks on the site are illustrative, not run:
commands that need a cluster, hours or a download (training, Dask, Slurm and Kubernetes set-ups, the full-scale
benchmarks, the CPU-only torch index).
```json blocks are the file-format examples of ``docs/formats.md``: they are read with mssbcr's own readers.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import mssbcr

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
DOCS = REPO / "docs"
FORMATS = DOCS / "formats.md"
#: ``&&``-separated commands of a bash block that are not run here: the set-up (venv, install) and the test
#: commands (lint, this suite). CI runs them (``.ci/run``).
SETUP_COMMANDS = (
    "python3 -m venv ",
    ". .venv/bin/activate",
    "pip install ",
    "python -m pip install ",
    "ruff check",
    "ruff format --check",
    "mypy",
    "mkdocs build",
    "pytest",
)
#: Fence languages a README block may have: the runnable ones and "" (a layout tree).
KNOWN_LANGUAGES = {"bash", "python", ""}
#: Fence languages a site page may have besides those: file formats and illustrative (not run) commands.
DOC_LANGUAGES = KNOWN_LANGUAGES | {"json", "toml", "console", "py", "text"}
#: Seconds one block may take (the slowest, the command-line block, needs about 30 s on a loaded machine).
BLOCK_TIMEOUT = 300

_FENCE = re.compile(r"^```([A-Za-z0-9_+-]*)[ \t]*\n(.*?)^```[ \t]*$", re.S | re.M)


def readme_blocks(text: str | None = None) -> list[tuple[str, int, str]]:
    """``(language, first line number, body)`` of every fenced block of the README (or of ``text``), in order."""
    text = README.read_text(encoding="utf-8") if text is None else text
    return [(m.group(1), text.count("\n", 0, m.start()) + 1, m.group(2)) for m in _FENCE.finditer(text)]


def doc_pages() -> list[Path]:
    """The site's pages (``docs/*.md``, the API reference's included)."""
    return sorted(DOCS.rglob("*.md"))


def page_blocks() -> list[tuple[str, str, int, str]]:
    """``(page, language, first line, body)`` of every fenced block of the README and the site's pages."""
    out = [("README.md", *b) for b in readme_blocks()]
    for page in doc_pages():
        out += [(str(page.relative_to(REPO)), *b) for b in readme_blocks(page.read_text(encoding="utf-8"))]
    return out


def is_setup(command: str) -> bool:
    return command.strip().startswith(SETUP_COMMANDS)


def runnable(body: str) -> str:
    """The block without its set-up/test commands (each line split on ``&&``; comments kept)."""
    lines = []
    for line in body.splitlines():
        kept = [part.strip() for part in line.split("&&") if not is_setup(part)]
        if any(kept):
            lines.append(" && ".join(k for k in kept if k))
    return "\n".join(lines)


def setup_commands(body: str) -> list[str]:
    """The lines of a bash block that hold a set-up command (what CI must run verbatim)."""
    return [line.strip() for line in body.splitlines() if any(is_setup(p) for p in line.split("&&"))]


BLOCKS = readme_blocks()
ALL_BLOCKS = page_blocks()


def _runnable_blocks() -> list[tuple[str, str, int, str]]:
    seen: set[tuple[str, str]] = set()
    out = []
    for page, lang, line, body in ALL_BLOCKS:
        code = body if lang == "python" else runnable(body) if lang == "bash" else ""
        if code.strip() and (lang, code) not in seen:
            seen.add((lang, code))
            out.append((page, lang, line, body))
    return out


RUNNABLE = _runnable_blocks()


def test_the_readme_has_runnable_blocks():
    readme = [b for b in RUNNABLE if b[0] == "README.md"]
    assert sum(lang == "bash" for _, lang, _, _ in readme) >= 2  # the main job and the command-line example
    assert sum(lang == "python" for _, lang, _, _ in readme) >= 2


def test_every_block_has_a_language_this_file_knows():
    odd = [(lang, line) for lang, line, _ in BLOCKS if lang not in KNOWN_LANGUAGES]
    assert not odd, f"README blocks with a fence language this test does not run (use bash or python): {odd}"
    odd = [
        (page, lang, line) for page, lang, line, _ in ALL_BLOCKS if page != "README.md" and lang not in DOC_LANGUAGES
    ]
    assert not odd, f"site blocks with a fence language this test does not know: {odd}"


_COMMAND_BLOCKS = [b for b in ALL_BLOCKS if b[1] in ("bash", "python")]


@pytest.mark.parametrize(
    "page,lang,line,body", _COMMAND_BLOCKS, ids=[f"{b[0]}-{b[1]}-line{b[2]}" for b in _COMMAND_BLOCKS]
)
def test_no_placeholders_in_commands(page, lang, line, body):
    code = "\n".join(x.split("#", 1)[0] for x in body.splitlines())  # comments may say anything
    holes = re.findall(r"<[A-Za-z_][\w .-]*>|\.\.\.(?!\w)", code) if lang == "bash" else re.findall(r"<[a-z_]+>", code)
    assert not holes, f"{page} line {line}: placeholder(s) {holes} in a command; use names the commands produce"


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    env.update(OMP_NUM_THREADS="1", MPLBACKEND="Agg", PYTHONDONTWRITEBYTECODE="1")
    env.pop("MSSBCR_RESULTS_DIR", None)
    return env


@pytest.mark.parametrize("page,lang,line,body", RUNNABLE, ids=[f"{b[0]}-{b[1]}-line{b[2]}" for b in RUNNABLE])
def test_readme_block_runs_as_written(page, lang, line, body, tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    (work / "instances").symlink_to(REPO / "instances", target_is_directory=True)
    if lang == "bash":
        script = work / "block.sh"
        script.write_text("set -euo pipefail\n" + runnable(body) + "\n")
        argv = ["bash", str(script)]
    else:
        script = work / "block.py"
        script.write_text(body)
        argv = [sys.executable, str(script)]
    proc = subprocess.run(argv, cwd=work, env=_env(), capture_output=True, text=True, timeout=BLOCK_TIMEOUT)
    where = f"{page} line {line} ({lang} block)"
    assert proc.returncode == 0, f"{where} exits {proc.returncode}:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    assert "Traceback" not in proc.stderr, f"{where} printed a traceback:\n{proc.stderr[-3000:]}"


def test_json_blocks_are_what_the_readers_accept(tmp_path):
    docs = [json.loads(body) for lang, _, body in readme_blocks(FORMATS.read_text(encoding="utf-8")) if lang == "json"]
    kinds = {d.get("format") for d in docs}
    assert {"mssbcr.instance.v1", "mssbcr.solution.v1"} <= kinds
    inst_doc = next(d for d in docs if d["format"] == "mssbcr.instance.v1")
    (tmp_path / "example.json").write_text(json.dumps(inst_doc))
    inst = mssbcr.read_instance(tmp_path / "example.json")
    for doc in docs:
        if doc["format"] == "mssbcr.solution.v1":
            assert doc["instance"] == inst.name
            (tmp_path / "sol.json").write_text(json.dumps(doc))
            mssbcr.evaluate(inst, mssbcr.read_solution(tmp_path / "sol.json"))  # raises if structurally wrong


# ------------------------------------------------------------------------------------- install and CI
def _readme_setup_commands() -> list[str]:
    return [c for lang, _, body in BLOCKS if lang == "bash" for c in setup_commands(body)]


def test_ci_runs_the_readmes_two_setup_commands_verbatim():
    readme = _readme_setup_commands()
    assert len(readme) == 2, f"expected the two set-up commands (install and run; tests), found {readme}"
    ci = [
        line.strip()
        for line in (REPO / ".ci" / "run").read_text().splitlines()
        if line.strip() and not line.lstrip().startswith("#") and any(is_setup(p) for p in line.split("&&"))
    ]
    assert ci == readme, f".ci/run runs {ci}, the README says {readme}"


def test_the_site_shows_the_readmes_setup_commands_verbatim():
    readme = set(_readme_setup_commands())
    shown = [
        (page, c)
        for page, lang, _, body in ALL_BLOCKS
        if page != "README.md" and lang == "bash"
        for c in setup_commands(body)
    ]
    assert shown, "the getting-started page shows the set-up commands"
    odd = [(page, c) for page, c in shown if c not in readme]
    assert not odd, f"site set-up commands that differ from the README's (CI runs the README's): {odd}"


def test_the_test_command_builds_the_site_strictly():
    tests = [c for c in _readme_setup_commands() if "pytest" in c]
    parts = [p.strip() for p in tests[0].split("&&")]
    assert "mkdocs build --strict" in parts, tests[0]
    grouped = next(p for p in parts if p.startswith("pip install ") and "--group test" in p)
    assert "--group docs" in grouped, f"the docs group is not installed before mkdocs runs: {grouped!r}"


def test_torch_is_a_range_in_the_extra_and_pinned_in_the_constraints_file():
    meta = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    torch_specs = [s for s in meta["grip"] if re.match(r"torch\b", s)]
    assert torch_specs and all("==" not in s for s in torch_specs), f"the grip extra pins torch: {torch_specs}"
    pins = [x.split("#", 1)[0].strip() for x in (REPO / "constraints.txt").read_text().splitlines()]
    assert "torch==2.13.0" in pins
    for command in _readme_setup_commands():
        for part in command.split("&&"):
            if part.strip().startswith(("pip install ", "python -m pip install ")):
                assert "-c constraints.txt" in part, f"this install does not use the constraints file: {part!r}"


def test_the_dev_tools_are_a_dependency_group_the_test_command_installs():
    meta = tomllib.loads((REPO / "pyproject.toml").read_text())
    group = meta["dependency-groups"]["test"]
    names = {re.match(r"[A-Za-z0-9_.-]+", s).group(0).lower() for s in group}
    assert {"pytest", "ruff", "mypy", "hypothesis", "nbmake"} <= names, f"the test group holds {group}"
    assert "test" not in meta["project"]["optional-dependencies"], "the dev tools are a group, not an extra"
    tests = [c for c in _readme_setup_commands() if "pytest" in c]
    assert len(tests) == 1, tests
    parts = [p.strip() for p in tests[0].split("&&")]
    upgrade = next(i for i, p in enumerate(parts) if p.startswith("python -m pip install ") and '"pip>=25.1"' in p)
    grouped = next(i for i, p in enumerate(parts) if p.startswith("pip install ") and "--group test" in p)
    assert upgrade < grouped, f"pip >= 25.1 (for --group) must be installed before the group: {tests[0]!r}"
    for check in ("ruff check .", "ruff format --check .", "mypy", "mkdocs build --strict"):
        assert check in parts, f"the test command runs {check!r} (the hygiene CI holds the code to): {tests[0]!r}"


def test_the_method_table_lists_every_registered_method():
    text = README.read_text(encoding="utf-8")
    start = text.index("| method | when to use it | extra |")
    table = text[start : text.index("\n\n", start)]
    listed = {m.group(1): m.group(2) for m in re.finditer(r"^\| `([a-z_]+)` \|.*\| `?([a-z]+)`? \|$", table, re.M)}
    specs = mssbcr.registry.all_specs()
    assert set(listed) == set(specs), f"README method table {sorted(listed)} != registered {sorted(specs)}"
    for name, extra in listed.items():
        want = specs[name].extra or "core"
        assert extra == want, f"README: {name} is in the extra {extra!r}, its spec says {want!r}"


def test_the_results_csv_columns_are_the_ones_written():
    from mssbcr.csvio import FIELDS

    text = FORMATS.read_text(encoding="utf-8")
    part = text[text.index("## Results CSV") :]
    listed = part[part.index("`") + 1 :]
    listed = listed[: listed.index("`")]
    assert [c.strip() for c in listed.split(",")] == list(FIELDS)
