"""Rebuild the shipped example set: ``python instances/examples/make.py`` (from the repository root).

Writes, as ``mssbcr.instance.v1`` JSON beside this script (byte-identical on every run):

- 8 instances of the paper's uniform distribution, sizes <2,10> .. <5,50>, seed 0;
- 2 Chao (1996) TOP instances converted from ``instances/top/chao1996/`` (distinct start and end depots, and
  set 7's shared depot);
- 2 city instances built from the shipped incident points with the paper's K-Means construction.
"""

from __future__ import annotations

import sys
from pathlib import Path

from mssbcr import generators
from mssbcr.datasets import data_path
from mssbcr.io import write_instance
from mssbcr.top import read_top

UNIFORM_SIZES = [(2, 10), (2, 20), (3, 20), (3, 30), (4, 30), (4, 40), (5, 40), (5, 50)]
TOP_FILES = ["p1.2.h", "p7.2.d"]
CITY_INSTANCES = [("seattle", 3, 30), ("los_angeles", 5, 50)]
SEED = 0


def main(folder: Path) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = generators.write_set(folder, "uniform", UNIFORM_SIZES, count=1, seed=SEED)
    for stem in TOP_FILES:
        inst = read_top(data_path("top", "chao1996", f"{stem}.txt"))
        paths.append(write_instance(inst, folder / f"{inst.name}.json"))
    for city, m, n in CITY_INSTANCES:
        paths += generators.write_set(folder, city, [(m, n)], count=1, seed=SEED)
    return paths


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent
    for p in main(out):
        print(p)
