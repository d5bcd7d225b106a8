"""The GRIP paper's published numbers (Tables 1-3), read from ``data/paper_results.json`` -- their one home.

Keys are ``(M, N)`` tuples, values as printed: ``(R, RPCB, VLP)`` for Tables 1 and 2, ``R`` for Table 3.
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path

from benchmarks._common import parse_size

PATH = Path(__file__).resolve().parent / "data" / "paper_results.json"


@cache
def _load() -> dict:
    return json.loads(PATH.read_text())


def _sized(d: dict) -> dict:
    return {parse_size(k): (tuple(v) if isinstance(v, list) else v) for k, v in d.items()}


def table1() -> dict[str, dict[tuple[int, int], tuple[float, float, float]]]:
    """Table 1 (uniform): method ("EL", "Greedy", "GRIP") -> (M, N) -> (R, RPCB, VLP)."""
    return {m: _sized(d) for m, d in _load()["table1"]["rows"].items()}


def table2() -> dict[str, dict[str, dict[tuple[int, int], tuple[float, float, float]]]]:
    """Table 2 (cities): city -> method -> (M, N) -> (R, RPCB, VLP)."""
    return {c: {m: _sized(d) for m, d in cd.items()} for c, cd in _load()["table2"]["rows"].items()}


def table3() -> dict[str, dict[tuple[int, int], float]]:
    """Table 3 (ablation): variant ("GRIP-S3", ..., "GRIP-Full") -> (M, N) -> R."""
    return {m: _sized(d) for m, d in _load()["table3"]["rows"].items()}
