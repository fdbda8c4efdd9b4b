"""Reading a user's text file, and writing every file iso writes: the one place for each.

Every reader (project CSVs and TOML, calibration.json, DEM grids, importers) calls :func:`read_text`, so a missing
file, a directory, an unreadable file or text that is not UTF-8 is the same :class:`InputError` everywhere, naming
the file (and, for bad bytes, the line).

Every writer (project folders, results, truth, importers) goes through :func:`atomic_output` (or its shorthands
:func:`atomic_write_text`, :func:`atomic_write_bytes`): the data go to a temporary file in the target's folder
(``.<name>.<random>.tmp``), which is flushed, fsync'ed and then renamed over the target with :func:`os.replace`;
a new folder that must appear whole (an imported project) is built the same way by :func:`atomic_folder`.
So a reader sees either the earlier file, whole, or the new one, whole -- never a half-written file: an exception
while writing removes the temporary file and leaves the earlier file as it was, and a process killed mid-write
(SIGKILL, power loss) leaves the earlier file intact (only a stray ``.<name>.*.tmp`` may remain, which nothing
reads). The new file gets the permissions a plain ``open(path, "w")`` would give it (an existing file's mode, else
0o666 less the umask).
"""

from __future__ import annotations

import codecs
import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from iso.errors import InputError

#: Prefix and suffix of the temporary file :func:`atomic_output` writes next to its target.
TEMP_PREFIX = "."
TEMP_SUFFIX = ".tmp"


def read_text(path: str | Path) -> str:
    """The whole file decoded as UTF-8, without a leading byte-order mark, newlines untouched. Opened read-only:
    inputs are never modified.

    Errors (:class:`InputError` naming the file): missing, a directory, unreadable; UTF-16 or UTF-32 text (by
    its byte-order mark); a NUL byte (no text file has one: a binary file, or UTF-16 without a mark), at its line;
    bytes that are not UTF-8 (e.g. Latin-1), at their line.
    """
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except FileNotFoundError:
        raise InputError("file is missing", file=path) from None
    except IsADirectoryError:
        raise InputError("expected a file, found a directory", file=path) from None
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", file=path) from None
    skip = len(codecs.BOM_UTF8) if data.startswith(codecs.BOM_UTF8) else 0  # offsets below count it
    data = data[skip:]
    if data.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE, codecs.BOM_UTF32_BE)):
        raise InputError("the file is UTF-16 or UTF-32 text (by its byte-order mark); save it as UTF-8",
                         file=path, line=1)
    nul = data.find(b"\x00")
    if nul >= 0:
        raise InputError(f"a NUL byte at offset {nul + skip}: not a text file (or UTF-16 text: save it as UTF-8)",
                         file=path, line=data.count(b"\n", 0, nul) + 1)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise InputError(f"not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start + skip}; Latin-1 or "
                         f"another encoding? save it as UTF-8)", file=path, line=line) from None


def _umask() -> int:
    """The process umask, without changing it where the system can tell (Linux); else by setting it back."""
    try:
        with open("/proc/self/status", encoding="ascii", errors="replace") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _fsync_folder(folder: Path) -> None:
    """Make the rename durable (best effort: not every system can open a folder)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_output(path: str | Path, mode: str = "w", *, encoding: str | None = "utf-8",
                  newline: str | None = None) -> Iterator[IO]:
    """Open ``path`` for writing, atomically: ``with atomic_output(path) as fh: fh.write(...)``.

    ``mode`` is ``"w"`` (text, with ``encoding`` and ``newline`` as :func:`open` takes them) or ``"wb"``. What is
    written goes to a temporary file in the same folder; when the block ends without an exception it is flushed,
    fsync'ed and renamed over ``path`` (:func:`os.replace`), else it is removed and ``path`` is untouched. A
    symbolic link at ``path`` is written through (its target is replaced), as :func:`open` would.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_output writes whole files: mode 'w' or 'wb', not {mode!r}")
    path = Path(path)
    if path.is_symlink():
        path = Path(os.path.realpath(path))
    folder = path.parent
    try:
        mode_bits = path.stat().st_mode & 0o7777
    except OSError:
        mode_bits = 0o666 & ~_umask()
    fd, tmp = tempfile.mkstemp(prefix=f"{TEMP_PREFIX}{path.name}.", suffix=TEMP_SUFFIX, dir=folder)
    try:
        try:
            os.fchmod(fd, mode_bits)
        except (AttributeError, OSError):  # pragma: no cover  (no fchmod: Windows)
            pass
        try:
            fh = open(fd, "wb") if mode == "wb" else open(fd, "w", encoding=encoding, newline=newline)
        except BaseException:
            os.close(fd)
            raise
        with fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    _fsync_folder(folder)


def atomic_write_text(path: str | Path, text: str, *, encoding: str = "utf-8", newline: str | None = "\n") -> Path:
    """Write ``text`` to ``path`` atomically (:func:`atomic_output`), with ``"\\n"`` line ends by default.
    Returns the path."""
    with atomic_output(path, "w", encoding=encoding, newline=newline) as fh:
        fh.write(text)
    return Path(path)


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_output`). Returns the path."""
    with atomic_output(path, "wb", encoding=None) as fh:
        fh.write(data)
    return Path(path)


@contextlib.contextmanager
def atomic_folder(path: str | Path) -> Iterator[Path]:
    """Create the folder ``path`` whole or not at all: ``with atomic_folder(out) as tmp:`` write into ``tmp``.

    ``tmp`` is a new folder beside ``path`` (``.<name>.<random>.tmp``, its parents created); when the block ends
    without an exception it is renamed to ``path``, else it is removed with everything in it. ``path`` must not
    exist (InputError, also when it appears meanwhile): a folder is never merged into or replaced.
    """
    path = Path(path)
    if path.exists():
        raise InputError("already exists (iso never overwrites it)", file=path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f"{TEMP_PREFIX}{path.name}.", suffix=TEMP_SUFFIX, dir=path.parent))
    try:
        os.chmod(tmp, 0o777 & ~_umask())
        yield tmp
        try:
            os.rename(tmp, path)  # atomic; fails if path appeared meanwhile (a non-empty folder, or a file)
        except OSError:
            if path.exists():
                raise InputError("already exists (iso never overwrites it)", file=path) from None
            raise
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _fsync_folder(path.parent)
