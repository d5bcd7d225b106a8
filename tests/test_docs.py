"""The documentation site: its API reference covers the public API, its results tables are the committed results,
its pages are all in the navigation, and the tools that build it are a dependency group.

``mkdocs build --strict`` itself (broken links, unresolved references) runs in CI's test command; the commands on
the pages are run by ``tests/test_readme.py``.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

import mssbcr
from benchmarks import site_tables

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"
API = DOCS / "api"

_DIRECTIVE = re.compile(r"^::: *([\w.]+)[ \t]*$", re.M)
_MEMBERS = re.compile(r"^::: *([\w.]+)[ \t]*\n(?:[ \t]+.*\n)*?[ \t]+members: *\[([^\]]*)\]", re.M)


def documented_names() -> set[str]:
    """Every object the API pages render: the ``:::`` targets and the names of their explicit members lists."""
    names: set[str] = set()
    for page in API.glob("*.md"):
        text = page.read_text(encoding="utf-8")
        names |= set(_DIRECTIVE.findall(text))
        for target, members in _MEMBERS.findall(text):
            names |= {f"{target}.{m.strip()}" for m in members.split(",") if m.strip()}
    return names


def test_every_public_name_is_in_the_api_reference():
    documented = documented_names()
    missing = [n for n in mssbcr.__all__ if f"mssbcr.{n}" not in documented]
    assert not missing, f"names of mssbcr.__all__ missing from docs/api/*.md (add a '::: mssbcr.NAME'): {missing}"


def test_the_api_reference_names_only_what_exists():
    for name in documented_names():
        obj = mssbcr
        for part in name.split(".")[1:]:
            if not hasattr(obj, part):  # a submodule not imported by mssbcr/__init__ (mssbcr.batch)
                import importlib

                obj = importlib.import_module(f"{obj.__name__}.{part}")
            else:
                obj = getattr(obj, part)


def test_the_members_lists_are_read():
    text = "::: mssbcr.batch\n    options:\n      members: [run_batch, make_tasks]\n\n::: mssbcr.solve\n"
    assert set(_DIRECTIVE.findall(text)) == {"mssbcr.batch", "mssbcr.solve"}
    assert _MEMBERS.findall(text) == [("mssbcr.batch", "run_batch, make_tasks")]


# ------------------------------------------------------------------------------------- results tables
def test_the_results_tables_are_what_the_committed_results_give():
    stale = site_tables.stale_pages()
    assert not stale, (
        f"pages whose results tables differ from benchmarks/results/: "
        f"{[str(p.relative_to(REPO)) for p in stale]}; run python -m benchmarks.site_tables"
    )


def test_every_table_is_on_a_page():
    used = set()
    for page in site_tables.pages():
        used |= set(re.findall(r"<!-- table: ([a-z0-9_]+) -->", page.read_text(encoding="utf-8")))
    assert used == set(site_tables.TABLES), f"tables on no page: {set(site_tables.TABLES) - used}"


def test_a_table_edited_by_hand_is_written_back():
    page = DOCS / "paper.md"
    text = page.read_text(encoding="utf-8")
    start = text.index("<!-- table: table1 -->\n") + len("<!-- table: table1 -->\n")
    tampered = text[:start] + "| method | typed by hand |\n" + text[text.index("<!-- /table -->", start) :]
    assert tampered != text
    assert site_tables.render(tampered) == text


def test_an_unknown_table_name_is_refused():
    with pytest.raises(KeyError, match="unknown table 'nope'"):
        site_tables.render("<!-- table: nope -->\n<!-- /table -->")


def test_a_ratio_is_shown_on_the_side_of_the_target_it_is_on():
    assert site_tables._ratio_cell(1.0497, 1.05) == "1.0497"  # 1.050 would read as reaching the target
    assert site_tables._ratio_cell(1.0501, 1.05) == "**1.050**"
    assert site_tables._ratio_cell(0.9, 0.95) == "0.900"


def test_the_chao_ratios_use_the_shipped_best_known_values():
    best = mssbcr.top.read_top_best_known()
    assert best["p6.4.k"].value == 528.0  # the literature's value (Chao's 546 is above the optimum)
    ratios = site_tables.chao_ratios()
    assert 0.9 < ratios["insertion"] < ratios["grip[v2]"] < 1.0


# ------------------------------------------------------------------------------------------ the site
def test_every_page_is_in_the_navigation():
    nav = set(
        re.findall(
            r"^\s*- (?:[^:\n]+: )?\"?([\w/.-]+\.md)\"?\s*$", (REPO / "mkdocs.yml").read_text(encoding="utf-8"), re.M
        )
    )
    pages = {str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md")}
    assert pages == nav, f"pages not in the nav: {pages - nav}; nav entries without a page: {nav - pages}"


def test_the_docs_tools_are_a_dependency_group():
    group = tomllib.loads((REPO / "pyproject.toml").read_text())["dependency-groups"]["docs"]
    names = {re.match(r"[A-Za-z0-9_.-]+", s).group(0).lower() for s in group}
    assert {"mkdocs", "mkdocs-material", "mkdocstrings", "mkdocstrings-python"} <= names, group


def test_the_params_file_example_is_what_load_params_reads(tmp_path):
    text = (DOCS / "formats.md").read_text(encoding="utf-8")
    body = re.search(r"^```toml\n(.*?)^```", text, re.S | re.M).group(1)
    (tmp_path / "p.toml").write_text(body)
    params = mssbcr.params.load_params(tmp_path / "p.toml", "grip")
    assert params == {"samples": 64, "augment": True}
    assert "grip" in mssbcr.registry.all_specs()
