"""Files nhtrack writes: checked before a run, written atomically.

Every output file (CSV results, figures, summaries, study tables) goes
through :func:`atomic_write`: the data is written to a temporary file in the
same directory, flushed to disk, and renamed over the target. A reader (or a
``SIGKILL`` mid-write) therefore sees either the old file whole or the new file
whole, never a truncated one. A failed or interrupted write removes its
temporary file.

:func:`check_output_path` is called at the boundary, *before* any work, so a
bad ``--out`` fails in one line instead of after a long run.

Examples
--------
>>> import tempfile, pathlib
>>> with tempfile.TemporaryDirectory() as d:
...     p = pathlib.Path(d) / "a.txt"
...     with atomic_write(p) as fh:
...         _ = fh.write("hello")
...     p.read_text(), sorted(x.name for x in pathlib.Path(d).iterdir())
('hello', ['a.txt'])
>>> check_output_path("/", "--out")
Traceback (most recent call last):
...
nhtrack.errors.ParameterError: --out: '/' is a directory; give a file path
"""
from __future__ import annotations

import contextlib
import os
import re
import tempfile
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from .errors import ConfigError, ParameterError

__all__ = ["read_toml", "atomic_write", "atomic_path", "check_output_path", "check_output_dir", "output_dir", "fsync_dir", "TEMP_PREFIX"]

#: temporary files start with this (and the target's name), so a cleaner can recognise them
TEMP_PREFIX = ".nhtrack-tmp-"


def fsync_dir(directory: Path) -> None:
    """Flush a directory entry (after a rename) to disk; a no-op where unsupported."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def _target_mode(path: Path) -> int:
    """Permission bits for the new file: the old file's, or 0o666 minus the umask."""
    try:
        return path.stat().st_mode & 0o7777
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """The table of the TOML file ``path``, or a one-line :class:`~nhtrack.errors.ConfigError` naming ``what``
    (``"params file"``, ``"--config"``) and the file."""
    p = Path(path)
    try:
        return tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{what} {str(p)!r} not found; pass an existing TOML file") from None
    except (OSError, UnicodeDecodeError) as exc:
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else type(exc).__name__
        raise ConfigError(f"{what} {str(p)!r} cannot be read ({why}); pass a TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{what} {str(p)!r} is not valid TOML: {exc}") from None


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path``, for a writer that takes a file name (Pillow, ffmpeg): renamed over
    ``path`` when the block succeeds; removed, ``path`` left as it was, on any exception (Ctrl-C too)."""
    path = Path(path)
    if path.is_symlink():                 # write the file the link names; keep the link
        path = Path(os.path.realpath(path))
    fd, tmp = tempfile.mkstemp(prefix=f"{TEMP_PREFIX}{path.name}.", dir=path.parent or Path("."))
    os.close(fd)
    try:
        yield Path(tmp)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, _target_mode(path))
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    fsync_dir(path.parent)


@contextlib.contextmanager
def atomic_write(path: str | Path, mode: str = "w", **open_kw: Any) -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; on success rename it over ``path`` (:func:`atomic_path`).

    ``mode`` is ``"w"`` (text) or ``"wb"`` (binary); ``open_kw`` goes to
    :func:`open` (``newline``, ``encoding``). On any exception, including
    ``KeyboardInterrupt``, the temporary file is removed and ``path`` is left
    as it was.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_write mode must be 'w' or 'wb' (got {mode!r})")
    with atomic_path(path) as tmp, open(tmp, mode, **open_kw) as fh:
        yield fh


def check_output_path(path: str | Path, what: str = "output") -> Path:
    """Check that ``path`` can be written, before any work is done; return it as a Path.

    Refuses, in one line naming ``what``: a directory; an existing target that
    is not a regular file (``/dev/full``, a FIFO); a missing parent directory;
    and a parent where no file can be created (it is tried, with a temporary
    file that is removed at once).
    """
    if str(path) == "":
        raise ParameterError(f"{what} is empty; give a file path")
    p = Path(path)
    if p.is_symlink() and p.exists():
        p = Path(os.path.realpath(p))
    if p.is_dir():
        raise ParameterError(f"{what}: {str(p)!r} is a directory; give a file path")
    if p.name in ("", ".", ".."):
        raise ParameterError(f"{what}: {str(path)!r} is not a file name; give a file path")
    if p.exists() and not p.is_file():
        raise ParameterError(f"{what}: {str(p)!r} exists and is not a regular file; give a file path")
    parent = p.parent
    if not parent.is_dir():
        raise ParameterError(f"{what}: directory {str(parent)!r} does not exist; create it first")
    mine = re.compile(rf"{re.escape(TEMP_PREFIX + p.name)}\.[a-z0-9_]{{8}}")    # mkstemp's 8 random characters
    for stale in parent.glob(f"{TEMP_PREFIX}{p.name}.*"):   # left by a writer of this file that was killed
        if mine.fullmatch(stale.name):                      # not another file's (NAME.x) nor a user's
            with contextlib.suppress(OSError):
                stale.unlink()
    try:                                  # the very temporary name atomic_write will use
        fd, tmp = tempfile.mkstemp(prefix=f"{TEMP_PREFIX}{p.name}.", dir=parent)
    except OSError as exc:
        raise ParameterError(f"{what}: cannot create {p.name!r} in {str(parent)!r} "
                             f"({exc.strerror or type(exc).__name__}); choose another path") from None
    os.close(fd)
    os.unlink(tmp)
    return p


def check_output_dir(path: str | Path, what: str = "output folder") -> Path:
    """Check that ``path`` is, or can be made, a folder where files can be written; create it.

    Refuses in one line: a file in the way, a folder that cannot be created,
    or one where no file can be created (it is tried).
    """
    if str(path) == "":
        raise ParameterError(f"{what} is empty; give a folder")
    d = Path(path)
    if d.exists() and not d.is_dir():
        raise ParameterError(f"{what}: {str(d)!r} exists and is not a directory; give a folder")
    try:
        d.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=TEMP_PREFIX, dir=d)
    except OSError as exc:
        raise ParameterError(f"{what}: cannot write in {str(d)!r} ({exc.strerror or type(exc).__name__}); "
                             "choose another folder") from None
    os.close(fd)
    os.unlink(tmp)
    return d


@contextlib.contextmanager
def output_dir(path: str | Path, what: str = "output folder") -> Iterator[Path]:
    """:func:`check_output_dir`, for a block that writes into it: a folder made here is removed again if the
    block fails before writing anything (a refused or interrupted command leaves nothing behind)."""
    existed = Path(path).exists()
    d = check_output_dir(path, what)
    try:
        yield d
    except BaseException:
        if not existed:
            with contextlib.suppress(OSError):        # not empty: what was written stays
                d.rmdir()
        raise
