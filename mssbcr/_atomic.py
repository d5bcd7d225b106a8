"""One atomic write: a file is either its old content or its new content, never half of one, even after a
``kill -9`` or a power cut.

Every writer takes the same four steps:

1. a temporary file is created in the target's folder (so the rename below stays on one file system), with
   ``O_CREAT | O_EXCL | O_NOFOLLOW``: a name never taken before, never a symlink planted in its place;
2. the content is written, flushed and ``fsync``-ed;
3. ``os.replace`` moves it over the target (atomic on POSIX and Windows; a symlink standing at the target is
   replaced, not written through);
4. the folder is ``fsync``-ed, so that the rename itself survives a power cut (where the platform allows it).

If anything fails before step 3, the temporary file is removed and the target is as it was. The target's
folder is created if missing. Use :func:`atomic_write_text` or :func:`atomic_write_bytes` for content in
hand, :func:`atomic_writer` for a file object to write into (``csv.writer``, ``torch.save``), and
:func:`atomic_path` for a writer that only takes a path.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

#: The temporary file's name keeps at most this many UTF-8 bytes of the target's name (names stay < 255 bytes).
_NAME_BYTES = 150


def _temp_name(target: Path) -> Path:
    """A fresh hidden name beside ``target``: ``.<name>.<pid>.<random>.tmp``."""
    name = target.name.encode("utf-8", errors="surrogatepass")[:_NAME_BYTES].decode("utf-8", errors="ignore")
    return target.with_name(f".{name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")


def _create(tmp: Path) -> int:
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    flags |= getattr(os, "O_BINARY", 0)
    return os.open(tmp, flags, 0o644)


def fsync_folder(folder: str | os.PathLike[str]) -> None:
    """Make a rename inside ``folder`` durable (``fsync`` of the folder); a no-op where folders cannot be
    opened (Windows) or synced (some network file systems)."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        with contextlib.suppress(OSError):
            os.fsync(fd)
    finally:
        os.close(fd)


def _commit(tmp: Path, target: Path) -> None:
    os.replace(tmp, target)
    fsync_folder(target.parent)


@contextlib.contextmanager
def atomic_writer(
    path: str | os.PathLike[str], mode: str = "w", *, encoding: str | None = "utf-8", newline: str | None = None
) -> Iterator[IO[Any]]:
    """A file object whose content replaces ``path`` atomically when the block ends without an exception
    (see the module docstring); ``mode`` is ``"w"`` (text, with ``encoding`` and ``newline``) or ``"wb"``.
    An exception in the block leaves ``path`` as it was and propagates."""
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_writer mode must be 'w' or 'wb', got {mode!r}")
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temp_name(target)
    fd = _create(tmp)
    try:
        try:
            fh: IO[Any] = os.fdopen(fd, "w", encoding=encoding, newline=newline) if mode == "w" else os.fdopen(fd, "wb")
        except BaseException:
            os.close(fd)
            raise
        with fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        _commit(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def atomic_write_text(
    path: str | os.PathLike[str], text: str, *, encoding: str = "utf-8", newline: str | None = None
) -> Path:
    """Replace ``path`` atomically by ``text`` (see the module docstring); returns the path. Raises ``OSError``."""
    with atomic_writer(path, "w", encoding=encoding, newline=newline) as fh:
        fh.write(text)
    return Path(path)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Replace ``path`` atomically by ``data`` (see the module docstring); returns the path. Raises ``OSError``."""
    with atomic_writer(path, "wb") as fh:
        fh.write(data)
    return Path(path)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A fresh temporary path beside ``path`` for a writer that only takes a path (``write_instance``,
    ``torch.save``): when the block ends without an exception, what the writer left there is ``fsync``-ed and
    moved over ``path``; otherwise it is removed and ``path`` is as it was. The temporary file exists (empty,
    created by this call) when the block starts, so no one else can plant a symlink under its name."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temp_name(target)
    os.close(_create(tmp))
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDWR | getattr(os, "O_NOFOLLOW", 0))  # Windows syncs only a writable handle
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        _commit(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


__all__ = ["atomic_path", "atomic_write_bytes", "atomic_write_text", "atomic_writer", "fsync_folder"]
