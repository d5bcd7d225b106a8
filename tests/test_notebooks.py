"""The notebooks in notebooks/ are committed without outputs and run end to end on their small settings.

Each notebook is executed with nbclient on the ``python3`` kernel (the current interpreter's ipykernel) in
a temporary copy of the notebooks folder, so whatever it writes stays out of the repository. The optimality-gap
and paper notebooks get an empty results folder (``MSSBCR_RESULTS_DIR``), so they take their "no results yet"
path and run the studies themselves at a tiny size; the paper notebook also runs once on the repository's
committed results, when there are any.
"""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

REPO = Path(__file__).resolve().parents[1]
NOTEBOOKS = REPO / "notebooks"
NAMES = ["01_quickstart.ipynb", "02_optimality_gap.ipynb", "03_paper_reproduction.ipynb"]
#: Seconds one cell may take before the run fails (the small settings need a few).
CELL_TIMEOUT = 240


def test_the_three_notebooks_are_there():
    assert sorted(p.name for p in NOTEBOOKS.glob("*.ipynb")) == NAMES


@pytest.mark.parametrize("name", NAMES)
def test_notebook_is_committed_without_outputs(name):
    book = nbformat.read(NOTEBOOKS / name, as_version=4)
    nbformat.validate(book)
    code = [c for c in book.cells if c.cell_type == "code"]
    assert code, f"{name} has no code cell"
    for k, cell in enumerate(code):
        assert cell.outputs == [], f"{name}: code cell {k} has outputs (strip them before committing)"
        assert cell.execution_count is None, f"{name}: code cell {k} has an execution count"
    first = code[0].source
    assert 'SMALL = os.environ.get("MSSBCR_NOTEBOOK_FULL") != "1"' in first, (
        f"{name}: the first code cell must be the parameters cell with the SMALL switch"
    )


def _run(name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, results: Path | None) -> nbformat.NotebookNode:
    work = tmp_path / "notebooks"
    shutil.copytree(NOTEBOOKS, work)
    monkeypatch.delenv("MSSBCR_NOTEBOOK_FULL", raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    monkeypatch.delenv("MPLBACKEND", raising=False)  # the kernel's inline backend renders every figure
    if results is None:
        monkeypatch.delenv("MSSBCR_RESULTS_DIR", raising=False)
    else:
        monkeypatch.setenv("MSSBCR_RESULTS_DIR", str(results))
    book = nbformat.read(work / name, as_version=4)
    client = nbclient.NotebookClient(
        book, timeout=CELL_TIMEOUT, kernel_name="python3", resources={"metadata": {"path": str(work)}}
    )
    client.execute()  # raises CellExecutionError naming the cell and its traceback
    return book


def _images(book: nbformat.NotebookNode) -> int:
    return sum("image/png" in o.get("data", {}) for c in book.cells for o in c.get("outputs", []))


def _text(book: nbformat.NotebookNode) -> str:
    out = []
    for cell in book.cells:
        for o in cell.get("outputs", []):
            out.append(o.get("text", ""))
            out.extend(str(v) for k, v in o.get("data", {}).items() if k in ("text/plain", "text/markdown"))
    return "\n".join(out)


def test_quickstart_runs(tmp_path, monkeypatch):
    book = _run("01_quickstart.ipynb", tmp_path, monkeypatch, None)
    text = _text(book)
    assert "greedy+refine" in text
    assert "feasible" in text and "INFEASIBLE" in text  # the over-budget solution is measured, not refused
    assert "a node twice raises" in text
    assert "rerun: 0 row(s) written" in text  # the batch resumes
    assert _images(book) == 2


def test_gap_notebook_runs_its_own_tiny_study(tmp_path, monkeypatch):
    empty = tmp_path / "no_results"
    empty.mkdir()
    book = _run("02_optimality_gap.ipynb", tmp_path, monkeypatch, empty)
    text = _text(book)
    assert "running one into" in text
    assert "instances proven optimal" in text
    assert _images(book) == 3  # gap vs size, gap vs time, time per method
    written = tmp_path / "notebooks" / "notebook_results"
    assert (written / "gap_exact.csv").exists() and (written / "gap_summary.md").exists()
    assert not list(empty.iterdir())  # nothing written into the results folder it only reads


@pytest.mark.skipif(
    not (REPO / "benchmarks" / "results" / "gap_curves.jsonl").exists(),
    reason="no committed gap study in benchmarks/results/",
)
def test_gap_notebook_says_which_curves_are_end_only(tmp_path, monkeypatch):
    book = _run("02_optimality_gap.ipynb", tmp_path, monkeypatch, None)
    text = _text(book)
    assert "running one into" not in text  # it read the committed study
    assert _images(book) == 3
    with open(REPO / "benchmarks" / "results" / "gap_exact.csv", newline="") as fh:
        optima = {r["instance"] for r in csv.DictReader(fh) if r["status"] == "optimal"}
    bare: dict[str, list[int]] = {}
    for line in (REPO / "benchmarks" / "results" / "gap_curves.jsonl").read_text().splitlines():
        c = json.loads(line)
        if c["instance"] in optima and not c.get("error"):
            n_k = bare.setdefault(c["method"], [0, 0])
            n_k[0] += 1
            n_k[1] += not c["incumbents"]
    for m, (n, k) in bare.items():
        said = f"{m}: {k} of {n} curve runs recorded no incumbent"
        assert (said in text) == (k > 0), f"the notebook does not say right whether {m}'s curve is end-only"


def test_paper_notebook_runs_without_results(tmp_path, monkeypatch):
    empty = tmp_path / "no_results"
    empty.mkdir()
    book = _run("03_paper_reproduction.ipynb", tmp_path, monkeypatch, empty)
    text = _text(book)
    assert "no Table 2 results" in text
    assert "Los Angeles" in text


@pytest.mark.skipif(
    not (REPO / "benchmarks" / "results" / "table2_cities.csv").exists(),
    reason="no committed Table 2 results in benchmarks/results/",
)
def test_paper_notebook_reads_the_committed_results(tmp_path, monkeypatch):
    book = _run("03_paper_reproduction.ipynb", tmp_path, monkeypatch, None)
    text = _text(book)
    assert "no Table 2 results" not in text
    assert "Rankings by mean R" in text
    # Table 1 is the documentation's (docs/paper.md): every row of ours there (1000 NT / 50 GT and 20 / 5
    # instances) is recomputed
    assert "instances per size: 1000 NT, 50 GT" in text and "instances per size: 20 NT, 5 GT" in text
    rows = _docs_table1_rows()
    assert len(rows) >= 10
    computed = [_cells(line) for line in text.splitlines() if line.startswith("| ")]
    for label, cells in rows:
        want = [float(c) for c in cells]
        # the docs' tables round means taken from the summaries, the notebook its own means of the same rows: a
        # mean on a rounding boundary may differ by one in the last digit
        found = any(
            len(got) >= 8 and all(abs(g - w) <= 0.0101 for g, w in zip(got[-8:], want, strict=True)) for got in computed
        )
        assert found, f"docs/paper.md Table 1 row {label} ({' | '.join(cells)}) is not what the notebook computes"


def _cells(line: str) -> list[float]:
    """The numeric cells at the end of a markdown table line (``| a | n | 1.0 | 2.0 |`` -> ``[1.0, 2.0]``)."""
    out: list[float] = []
    for cell in reversed(line.strip().strip("|").split("|")):
        try:
            out.append(float(cell.strip().strip("*")))
        except ValueError:
            break
    return out[::-1]


def _docs_table1_rows() -> list[tuple[str, list[str]]]:
    """(label, the 8 mean-R cells) of our rows (labels in backticks) in docs/paper.md's two Table 1 tables."""
    text = (REPO / "docs" / "paper.md").read_text()
    part = text[text.index("## Table 1, uniform instances") : text.index("What this says:")]
    out = []
    for line in part.splitlines():
        if line.startswith("| `"):
            cells = [c.strip().strip("*") for c in line.strip().strip("|").split("|")]
            out.append((cells[0], cells[1:]))
    return out
