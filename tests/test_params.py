"""mssbcr.params: one way to build a backend's parameters, from keywords or TOML."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from mssbcr.exceptions import FormatError, InvalidParameterError
from mssbcr.params import load_params, make_params


@dataclass(frozen=True)
class _Params:
    depth: int = 2
    fast: bool = False


def test_make_params_builds_and_names_unknown_keywords():
    assert make_params(_Params, "demo", {"depth": 5}) == _Params(depth=5)
    with pytest.raises(InvalidParameterError, match=r"unknown parameter\(s\) for method 'demo': deep, speed; known"):
        make_params(_Params, "demo", {"deep": 1, "speed": 2})


def test_load_params_top_level_and_per_method(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text('depth = 3\n[greedy]\nfast = true\n', encoding="utf-8")
    assert load_params(path) == {"depth": 3}
    assert load_params(path, "greedy") == {"fast": True}
    assert load_params(path, "other") == {"depth": 3}  # no [other] table: the top level applies


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("depth = ", r"malformed TOML"),  # a key without a value
    ],
)
def test_load_params_bad_files(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(FormatError, match=message):
        load_params(path)
    with pytest.raises(FormatError, match="no such file"):
        load_params(tmp_path / "missing.toml")
