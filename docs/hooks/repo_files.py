"""MkDocs hook: the committed result figures of ``benchmarks/results/`` as site files.

The figures live beside the results they plot, outside ``docs/``; this hook adds each ``*.png`` there to the
site under the same path (``benchmarks/results/<name>.png``), so pages link them like any page file and
``mkdocs build --strict`` fails on a link to a figure that is not committed.
"""

from __future__ import annotations

from pathlib import Path

from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parents[2]
FIGURES = "benchmarks/results"


def on_files(files, config):
    for path in sorted((ROOT / FIGURES).glob("*.png")):
        files.append(File.generated(config, f"{FIGURES}/{path.name}", abs_src_path=str(path)))
    return files
