"""Where the shipped data lives, and loaders for it.

The data folder is the repository's ``instances/`` (examples, the TOP benchmark, city incident points). It is
found, in this order:

1. ``$MSSBCR_DATA``, if set (it must then be an existing folder; a wrong value is an error, not skipped);
2. the source checkout: ``instances/`` beside the ``mssbcr`` package (editable installs, a plain clone);
3. ``mssbcr/instances/`` inside the installed package (a wheel ships ``instances/`` as the data-only package
   ``mssbcr.instances``).

>>> from mssbcr import datasets
>>> datasets.data_dir()  # doctest: +SKIP
PosixPath('/home/me/mssbcr/instances')
>>> datasets.cities()  # doctest: +SKIP
('denver', 'los_angeles', 'seattle', 'toronto')
"""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path

import numpy as np

from .exceptions import DataNotFoundError, FormatError

#: Environment variable that overrides the data folder.
ENV_VAR = "MSSBCR_DATA"

_CITY_SUFFIX = ".csv.gz"


def _candidates() -> list[tuple[str, Path]]:
    out: list[tuple[str, Path]] = []
    out.append(("source checkout", Path(__file__).resolve().parent.parent / "instances"))
    out.append(("installed package data", Path(__file__).resolve().parent / "instances"))
    return out


def data_dir() -> Path:
    """The folder holding the shipped data (see the module docstring for the search order).

    Raises :class:`~mssbcr.exceptions.DataNotFoundError` (a ``FileNotFoundError``) naming every place tried.
    """
    env = os.environ.get(ENV_VAR)
    if env:
        p = Path(env).expanduser()
        if not p.is_dir():
            raise DataNotFoundError(f"${ENV_VAR} = {env!r} is not an existing folder")
        return p
    tried = []
    for label, p in _candidates():
        if p.is_dir():
            return p
        tried.append(f"{label} {p}")
    raise DataNotFoundError(
        "the mssbcr data folder was not found (tried " + "; ".join(tried) + f"); set ${ENV_VAR} to a copy "
        "of the repository's instances/ folder"
    )


def data_path(*parts: str) -> Path:
    """``data_dir() / parts...``, which must exist (a :class:`DataNotFoundError` names it otherwise)."""
    p = data_dir().joinpath(*parts)
    if not p.exists():
        raise DataNotFoundError(f"{p} does not exist in the mssbcr data folder {data_dir()}")
    return p


def cities() -> tuple[str, ...]:
    """Names of the cities with incident point data (``instances/cities/<name>.csv.gz``), sorted."""
    folder = data_dir() / "cities"
    if not folder.is_dir():
        return ()
    return tuple(sorted(p.name[: -len(_CITY_SUFFIX)] for p in folder.glob("*" + _CITY_SUFFIX)))


def city_points(city: str) -> np.ndarray:
    """``(P, 2)`` read-only float64 ``(lat, lon)`` incident coordinates (WGS84 degrees), in file order.

    The files are ``instances/cities/<city>.csv.gz`` with a ``lat,lon`` header (see that folder's README for
    sources and licences). An unknown city raises :class:`DataNotFoundError` listing the known ones.
    """
    if not isinstance(city, str):
        raise DataNotFoundError(f"city must be a city name (one of {cities()}), got {city!r}")
    path = data_dir() / "cities" / f"{city}{_CITY_SUFFIX}"
    if not path.is_file():
        raise DataNotFoundError(f"no incident data for city {city!r} (known: {', '.join(cities()) or 'none'})")
    return _load_points(str(path.resolve()))


@lru_cache(maxsize=8)
def _load_points(path: str) -> np.ndarray:
    try:
        pts = np.loadtxt(path, delimiter=",", skiprows=1, dtype=np.float64, ndmin=2)
    except (ValueError, OSError, EOFError) as exc:
        raise FormatError(f"{path}: expected 'lat,lon' rows of numbers ({exc})") from None
    if pts.shape[1] != 2:
        raise FormatError(f"{path}: expected 2 columns (lat, lon), got {pts.shape[1]}")
    if pts.shape[0] == 0:
        raise FormatError(f"{path}: holds no points")
    if not np.isfinite(pts).all():
        row = int(np.flatnonzero(~np.isfinite(pts).all(axis=1))[0])
        raise FormatError(f"{path}, line {row + 2}: coordinates must be finite, got {pts[row].tolist()}")
    pts.setflags(write=False)
    return pts


__all__ = ["ENV_VAR", "cities", "city_points", "data_dir", "data_path"]
