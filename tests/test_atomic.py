"""The one atomic write (mssbcr._atomic): old content or new content, never half; no temporary file left;
a symlink at the target replaced, never written through."""

from __future__ import annotations

import pytest

from mssbcr._atomic import atomic_path, atomic_write_bytes, atomic_write_text, atomic_writer


def _left_over(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def test_text_and_bytes_replace_the_file_and_create_its_folder(tmp_path):
    path = tmp_path / "new" / "deeper" / "a.txt"
    assert atomic_write_text(path, "first\n") == path
    atomic_write_text(path, "second\n")
    assert path.read_text() == "second\n"
    atomic_write_bytes(path, b"\x00\x01")
    assert path.read_bytes() == b"\x00\x01" and _left_over(path.parent) == []


def test_a_failure_inside_the_block_keeps_the_old_content_and_leaves_nothing(tmp_path):
    path = tmp_path / "a.csv"
    path.write_text("old\n")
    with pytest.raises(RuntimeError, match="killed"), atomic_writer(path) as fh:
        fh.write("half of the new")
        raise RuntimeError("killed mid-write")
    assert path.read_text() == "old\n" and _left_over(tmp_path) == []


def test_a_symlink_at_the_target_is_replaced_not_followed(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me\n")
    link = tmp_path / "out.json"
    link.symlink_to(victim)
    atomic_write_text(link, "{}\n")
    assert victim.read_text() == "keep me\n"
    assert not link.is_symlink() and link.read_text() == "{}\n"


def test_atomic_path_serves_a_writer_that_takes_a_path(tmp_path):
    path = tmp_path / "m.bin"
    with atomic_path(path) as tmp:
        assert tmp.parent == tmp_path and tmp.exists() and not path.exists()
        tmp.write_bytes(b"weights")
    assert path.read_bytes() == b"weights"
    with pytest.raises(RuntimeError), atomic_path(path) as tmp:
        tmp.write_bytes(b"half")
        raise RuntimeError("writer failed")
    assert path.read_bytes() == b"weights" and _left_over(tmp_path) == []


def test_text_mode_options_and_a_bad_mode(tmp_path):
    path = tmp_path / "rows.csv"
    with atomic_writer(path, newline="") as fh:
        fh.write("a\r\nb\n")
    assert path.read_bytes() == b"a\r\nb\n"
    with pytest.raises(ValueError, match="atomic_writer mode must be 'w' or 'wb', got 'a'"), atomic_writer(path, "a"):
        pass
    assert path.read_bytes() == b"a\r\nb\n"


def test_a_long_name_still_gets_a_temporary_file(tmp_path):
    path = tmp_path / ("é" * 120 + ".json")  # 240 bytes: the temporary name keeps at most 150 of them
    atomic_write_text(path, "x")
    assert path.read_text() == "x" and _left_over(tmp_path) == []
