"""Finding the data folder ($MSSBCR_DATA, the source checkout, sys.prefix/share) and loading city points."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from mssbcr import datasets
from mssbcr.exceptions import DataNotFoundError

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(autouse=True)
def _no_env(monkeypatch):
    monkeypatch.delenv(datasets.ENV_VAR, raising=False)


def test_source_checkout_is_found():
    assert datasets.data_dir() == ROOT / "instances"
    assert datasets.data_path("top", "best_known.csv") == ROOT / "instances" / "top" / "best_known.csv"


def test_environment_variable_comes_first(monkeypatch, tmp_path):
    monkeypatch.setenv(datasets.ENV_VAR, str(tmp_path))
    assert datasets.data_dir() == tmp_path
    assert datasets.cities() == ()  # no cities/ folder there


def test_a_wrong_environment_variable_is_an_error(monkeypatch, tmp_path):
    monkeypatch.setenv(datasets.ENV_VAR, str(tmp_path / "missing"))
    with pytest.raises(FileNotFoundError, match=re.escape(f"$MSSBCR_DATA = '{tmp_path / 'missing'}' is not")):
        datasets.data_dir()


def test_the_installed_package_data_is_the_fallback(monkeypatch, tmp_path):
    # a package outside any checkout: the wheel ships instances/ inside it (mssbcr/instances/)
    fake_pkg = tmp_path / "site-packages" / "mssbcr"
    fake_pkg.mkdir(parents=True)
    monkeypatch.setattr(datasets, "__file__", str(fake_pkg / "datasets.py"))
    inside = fake_pkg / "instances"
    with pytest.raises(DataNotFoundError, match="the mssbcr data folder was not found") as err:
        datasets.data_dir()
    for tried in (tmp_path / "site-packages" / "instances", inside):
        assert str(tried) in str(err.value)
    assert isinstance(err.value, FileNotFoundError) and "MSSBCR_DATA" in str(err.value)
    inside.mkdir()
    assert datasets.data_dir() == inside


def test_data_path_names_the_missing_file():
    with pytest.raises(DataNotFoundError, match=re.escape(str(ROOT / "instances" / "nope.csv"))):
        datasets.data_path("nope.csv")


def test_city_points():
    pts = datasets.city_points("seattle")
    assert pts.shape == (200_000, 2) and not pts.flags.writeable
    assert pts[0].tolist() == [47.64939, -122.38597]  # first row of the source file
    lat, lon = pts[:, 0], pts[:, 1]
    # bounding box of the file, instances/cities/README.md
    assert (lat.min(), lat.max(), lon.min(), lon.max()) == (47.48098, 47.73414, -122.43225, -122.23602)
    assert datasets.cities() == ("denver", "los_angeles", "seattle", "toronto")
    assert [datasets.city_points(c).shape[0] for c in datasets.cities()] == [
        171_108,
        27_760,
        200_000,
        198_409,
    ]


def test_unknown_city_lists_the_known_ones():
    with pytest.raises(DataNotFoundError, match="no incident data for city 'paris' \\(known: denver, los_angeles"):
        datasets.city_points("paris")
