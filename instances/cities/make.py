"""Rebuild the compressed city point files from the incident CSVs (README: "Real incident point data").

Usage: ``python instances/cities/make.py SOURCE_DIR`` where SOURCE_DIR holds ``denver.csv``,
``los_angeles.csv``, ``seattle.csv`` and ``toronto.csv`` (columns ``lat,lon,category,date|year``).

Each ``<city>.csv.gz`` keeps only the ``lat,lon`` columns, as the exact decimal strings of the source, in the
source's row order (the generator's subsample depends on that order). The gzip header carries no file name
and mtime 0, so a rebuild is byte-identical.
"""

from __future__ import annotations

import csv
import gzip
import hashlib
import sys
from pathlib import Path

CITIES = ("denver", "los_angeles", "seattle", "toronto")


def convert(src: Path, dst: Path) -> int:
    with src.open(newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        header = next(reader)
        if header[:2] != ["lat", "lon"]:
            raise SystemExit(f"{src}: expected the header to start with lat,lon, got {header[:2]}")
        lines = ["lat,lon\n"]
        for lineno, row in enumerate(reader, start=2):
            lat, lon = row[0], row[1]
            float(lat), float(lon)  # fail loudly on a malformed row
            if not lat or not lon:
                raise SystemExit(f"{src}:{lineno}: empty coordinate")
            lines.append(f"{lat},{lon}\n")
    payload = "".join(lines).encode("ascii")
    with (
        dst.open("wb") as raw,
        gzip.GzipFile(filename="", mode="wb", fileobj=raw, compresslevel=9, mtime=0) as gz,
    ):
        gz.write(payload)
    return len(lines) - 1


def main(argv: list[str]) -> None:
    if len(argv) != 1:
        raise SystemExit(__doc__)
    source = Path(argv[0])
    here = Path(__file__).resolve().parent
    for city in CITIES:
        dst = here / f"{city}.csv.gz"
        n = convert(source / f"{city}.csv", dst)
        digest = hashlib.sha256(dst.read_bytes()).hexdigest()
        print(f"{digest}  {dst.name}  ({n} points, {dst.stat().st_size} bytes)")


if __name__ == "__main__":
    main(sys.argv[1:])
