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
    path.write_text("depth = 3\n[greedy]\nfast = true\n", encoding="utf-8")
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


@pytest.mark.parametrize(
    ("content", "message"),
    [
        # tomllib raised UnicodeDecodeError
        (b"x = '\xe9'\n", "bad.toml: not UTF-8 text (invalid continuation byte at byte 5)"),
        (b"\xa7\x00\xff", "bad.toml: not UTF-8 text"),
        # tomllib raised RecursionError (arrays, inline tables)
        (b"x = " + b"[" * 5000 + b"]" * 5000 + b"\n", "bad.toml, line 1 (key 'x'): a value is nested too deeply"),
        (
            b"[greedy]\ny = " + b"{a = " * 3000 + b"1" + b"}" * 3000 + b"\n",
            "bad.toml, line 2 (key 'y'): a value is nested too deeply",
        ),
        # tomllib raised ValueError: Exceeds the limit (4300 digits) for integer string conversion
        (b"[greedy]\nx = 1" + b"0" * 5000 + b"\n", "bad.toml, line 2 (key 'x'): an integer has too many digits"),
        # a [METHOD] that is not a table was read as a parameter named after the method
        (b"greedy = 3\n", "bad.toml: greedy must be a table of parameters ([greedy]), got int 3"),
        # a sub-table was silently dropped; a date failed later as 'not JSON serializable', naming no file
        (b"[greedy]\n[greedy.sub]\na = 1\n", "bad.toml: greedy.sub is a table, but a parameter must be a value"),
        (b"[greedy]\nwhen = 1979-05-27\n", "bad.toml: greedy.when is a TOML date or time (1979-05-27)"),
        (b"when = [07:32:00]\n", "bad.toml: when is a TOML date or time (07:32:00)"),
    ],
)
def test_hostile_params_files_give_one_sentence(tmp_path, content, message):
    path = tmp_path / "bad.toml"
    path.write_bytes(content)
    with pytest.raises(FormatError) as info:
        load_params(path, "greedy")
    text = str(info.value)
    assert text.startswith(str(tmp_path / message)) and "\n" not in text


def test_params_file_that_is_a_directory(tmp_path):
    with pytest.raises(FormatError, match=r"is a directory, not a file$"):
        load_params(tmp_path)


def test_make_params_names_what_it_builds():
    import dataclasses

    from mssbcr.params import make_params

    @dataclasses.dataclass(frozen=True)
    class P:
        a: int = 1

    assert make_params(P, "m", {"a": 2}).a == 2
    with pytest.raises(InvalidParameterError, match=r"unknown parameter\(s\) for method 'm': b; known: a"):
        make_params(P, "m", {"b": 1})
    with pytest.raises(InvalidParameterError, match=r"unknown model config field\(s\): b$"):
        make_params(P, "grip", {"b": 1}, what="model config")
    with pytest.raises(InvalidParameterError, match="must be a mapping of names, got list"):
        make_params(P, "m", [1])
