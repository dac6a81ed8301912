"""Files nhtrack reads and writes: checked at the boundary, read within limits, written atomically.

**Reading.** Every file a user hands nhtrack (a params TOML, a run config, a
study file, a run CSV for ``animate``) goes through :func:`read_limited`: it
must be a regular file (not ``/dev/zero``, a FIFO or a folder) and at most the
documented size (:data:`MAX_TOML_BYTES`, :data:`MAX_CSV_BYTES`); it is read
with a bound, so a file that grows while it is read is refused too. Every
refusal is one line naming the file and the limit.

**Writing one file.** :func:`atomic_write` (and :func:`atomic_path`, for
writers that take a file name) writes a temporary file in the same folder,
flushes it to disk and renames it over the target. A reader, or a ``SIGKILL``
mid-write, sees the old file whole or the new one whole. The target must be a
regular file or a new path (a device such as ``/dev/full`` is refused, never
replaced), and an error names the user's path, not the temporary one.

**Writing a set.** :class:`OutputSet` replaces several files together (a CSV
and its sidecar, a comparison's table and figures): each file is staged as a
temporary beside its target (locked while its writer lives), then, with the
folders locked, a journal naming every rename is written into each folder (the
commit point is the last journal), then the renames run and the journals go. A
run killed before its journals are all written leaves the old set (the next
check of that folder rolls the partial journals back and removes their
temporaries); one killed after it is completed by the next check of any of
those folders (:func:`recover`). Either way the set ends all old or all new.

:func:`check_output_path` is called at the boundary, *before* any work, so a
bad ``--out`` fails in one line instead of after a long run.

Examples
--------
>>> import tempfile, pathlib
>>> with tempfile.TemporaryDirectory() as d:
...     p = pathlib.Path(d) / "a.txt"
...     with atomic_write(p) as fh:
...         _ = fh.write("hello")
...     with OutputSet() as outs:
...         for name in ("b.txt", "c.txt"):
...             with outs.open(pathlib.Path(d) / name) as fh:
...                 _ = fh.write(name)
...         outs.commit()
...     p.read_text(), sorted(x.name for x in pathlib.Path(d).iterdir())
('hello', ['a.txt', 'b.txt', 'c.txt'])
>>> check_output_path("/", "--out")
Traceback (most recent call last):
...
nhtrack.errors.ParameterError: --out: '/' is a directory; give a file path
>>> read_limited("/dev/zero", "params file", MAX_TOML_BYTES)
Traceback (most recent call last):
...
nhtrack.errors.ConfigError: params file '/dev/zero' is a character device, not a regular file; pass a file
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import re
import secrets
import signal
import stat
import tempfile
import time
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from .errors import ConfigError, OutputError, ParameterError

__all__ = ["read_toml", "parse_toml", "read_limited", "atomic_write", "atomic_path", "check_output_path", "check_output_dir",
           "output_dir", "fsync_dir", "OutputSet", "recover", "fault_point", "TEMP_PREFIX", "JOURNAL_PREFIX",
           "MAX_TOML_BYTES", "MAX_CSV_BYTES", "STALE_SECONDS"]

#: temporary files start with this (and the target's name), so a cleaner can recognise them
TEMP_PREFIX = ".nhtrack-tmp-"
#: the journal of an :class:`OutputSet` being committed: ``.nhtrack-journal-TOKEN.json``
JOURNAL_PREFIX = ".nhtrack-journal-"
#: the largest TOML file read (params files, run configs, study files): a params file is a few kB
MAX_TOML_BYTES = 1 << 20
#: the largest run CSV read (``nhtrack animate``): a run at the 1,000,000-row limit is about 340 MB
MAX_CSV_BYTES = 512 << 20
#: a temporary of ours that no writer holds (its lock is free) and untouched this long [s] was left by a
#: killed writer, whatever its target (the grace covers the instant between its creation and its lock)
STALE_SECONDS = 60.0
#: temporaries are named after at most this many characters of their target's name (a 255-byte name fits)
_STEM = 200

_RAND = r"[a-z0-9_]{8}"                           # the random part of a tempfile.mkstemp name
_FIRED: set[str] = set()
_JOURNAL_RE = re.compile(rf"{re.escape(JOURNAL_PREFIX)}[0-9a-f]{{16}}\.json")


def fault_point(name: str) -> None:
    """A test seam: where ``NHTRACK_FAULT`` is ``NAME:kill`` (``:interrupt``, ``:enospc``, ``:pause``), act as
    that fault at the point ``NAME``: SIGKILL, Ctrl-C, a full disk, or a line ``nhtrack-fault: paused at NAME``
    on stderr and a minute's sleep (for a signal from outside). tests/test_faults.py stops writers at each of
    their steps this way. A no-op otherwise."""
    spec = os.environ.get("NHTRACK_FAULT")
    if not spec:
        return
    point, _, action = spec.partition(":")
    if point != name or name in _FIRED:
        return
    _FIRED.add(name)                               # once per process: a retry runs on
    if action == "kill":
        os.kill(os.getpid(), signal.SIGKILL)
    elif action == "interrupt":
        raise KeyboardInterrupt
    elif action == "enospc":
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    elif action == "pause":
        os.write(2, f"nhtrack-fault: paused at {name}\n".encode())
        time.sleep(60)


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


# -- reading ---------------------------------------------------------------------------------------------
_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"))


def _kind(mode: int) -> str:
    return next((what for test, what in _KINDS if test(mode)), "not a regular file")


def _size(n: int) -> str:
    """A size in words: ``1 MiB``, ``512 MiB``; bytes, with their digits, where that would round."""
    for unit, scale in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= scale and n % scale == 0:
            return f"{n // scale} {unit}"
    return f"{n:,} bytes"


def read_limited(path: str | Path, what: str, limit: int, error: type[ParameterError] = ConfigError,
                 fix: str = "") -> bytes:
    """The bytes of the regular file ``path``, at most ``limit`` of them, or a one-line ``error`` naming
    ``what`` (``"params file"``, ``"--config"``), the file and, for one too large, the limit; ``fix`` ends
    the message (default: what to pass instead).

    The file is opened without blocking (a FIFO would wait for a writer) and checked on its descriptor,
    then read with a bound: a device, a FIFO, a folder, or a file that is or grows too large, is never
    read whole.
    """
    p = Path(path)
    name = f"{what} {str(p)!r}"

    def unreadable(exc: OSError) -> ParameterError:
        return error(f"{name} cannot be read ({exc.strerror or type(exc).__name__}); {fix or 'pass a readable file'}")

    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError:
        raise error(f"{name} does not exist; {fix or 'pass an existing file'}") from None
    except OSError as exc:
        raise unreadable(exc) from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        raise error(f"{name} is {_kind(mode)}, not a regular file; {fix or 'pass a file'}")
    too_big = f"is larger than the limit of {_size(limit)} for a {what}; {fix or 'pass a smaller file'}"
    with os.fdopen(fd, "rb") as fh:
        size = os.fstat(fd).st_size
        if size > limit:
            raise error(f"{name} ({_size(size)}) {too_big}")
        try:
            data = fh.read(limit + 1)
        except OSError as exc:
            raise unreadable(exc) from None
    if len(data) > limit:                          # it grew while we read it
        raise error(f"{name} {too_big}")
    return data


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """The table of the TOML file ``path`` (at most :data:`MAX_TOML_BYTES`), or a one-line
    :class:`~nhtrack.errors.ConfigError` naming ``what`` (``"params file"``, ``"--config"``) and the file."""
    p = Path(path)
    data = read_limited(p, what, MAX_TOML_BYTES)
    return parse_toml(data, f"{what} {str(p)!r}")


def parse_toml(data: bytes, name: str) -> dict[str, Any]:
    """The table of TOML ``data``, or a one-line :class:`~nhtrack.errors.ConfigError` naming ``name``."""
    try:
        return tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise ConfigError(f"{name} is not UTF-8 text; pass a TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{name} is not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{name} nests its arrays or tables too deeply; pass a TOML file of tables and "
                          "values") from None


# -- writing one file ------------------------------------------------------------------------------------
def _check_target(path: str | Path, what: str) -> Path:
    """``path`` (a symlink's file) if it is a regular file or a new name in an existing folder, else a one-line
    :class:`~nhtrack.errors.ParameterError` naming the user's path."""
    if str(path) == "":
        raise ParameterError(f"{what} is empty; give a file path")
    p = Path(path)
    if p.is_symlink() and p.exists():              # write the file the link names; keep the link
        p = Path(os.path.realpath(p))
    if p.is_dir():
        raise ParameterError(f"{what}: {str(path)!r} is a directory; give a file path")
    if p.name in ("", ".", ".."):
        raise ParameterError(f"{what}: {str(path)!r} is not a file name; give a file path")
    try:
        mode = os.stat(p).st_mode
    except FileNotFoundError:
        mode = None
    except OSError as exc:
        raise ParameterError(f"{what}: {str(path)!r} cannot be reached ({exc.strerror}); choose another "
                             "path") from None
    if mode is not None and not stat.S_ISREG(mode):
        raise ParameterError(f"{what}: {str(path)!r} exists and is {_kind(mode)}, not a regular file; give a "
                             "file path")
    if not p.parent.is_dir():
        raise ParameterError(f"{what}: directory {str(p.parent)!r} does not exist; create it first")
    return p


def _temporary(target: Path, suffix: bool = False) -> tuple[Path, int]:
    """A new temporary file beside ``target`` (named after it; ending in its suffix when asked), and a
    descriptor that holds an exclusive ``flock`` on it for as long as its writer lives: cleaners of stale
    temporaries (:func:`_unlink_if_stale`) leave a locked one alone."""
    fd, tmp = tempfile.mkstemp(prefix=f"{TEMP_PREFIX}{target.name[:_STEM]}.",
                               suffix=target.suffix if suffix else "", dir=target.parent)
    fcntl.flock(fd, fcntl.LOCK_EX)
    return Path(os.path.abspath(tmp)), fd


def _unlink_if_stale(path: Path) -> None:
    """Remove a temporary of ours that no live writer holds (its lock is free); a held one is left."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError:
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        os.unlink(path)
    except OSError:                                   # held by its writer, or gone
        pass
    finally:
        os.close(fd)


def _named(exc: OSError, path: Path, doing: str) -> OutputError:
    """An OS error of a write as one line naming the user's file."""
    why = exc.strerror or str(exc) or type(exc).__name__
    return OutputError(exc.errno or 0, f"cannot {doing} ({why})", str(path))


def _finish(tmp: Path, target: Path) -> None:
    """Flush ``tmp`` and give it the target's permissions (before it is renamed over it)."""
    with open(tmp, "rb") as fh:
        os.fsync(fh.fileno())
    os.chmod(tmp, _target_mode(target))


@contextlib.contextmanager
def atomic_path(path: str | Path, what: str = "output file") -> Iterator[Path]:
    """A temporary path beside ``path``, for a writer that takes a file name (Pillow, ffmpeg): renamed over
    ``path`` when the block succeeds; removed, ``path`` left as it was, on any exception (Ctrl-C too).

    ``path`` must be a regular file or a new name in an existing folder (:class:`ParameterError`
    otherwise); a failed write raises :class:`~nhtrack.errors.OutputError` (an ``OSError``) naming ``path``.
    """
    target = _check_target(path, what)
    try:
        tmp, lock = _temporary(target)
    except OSError as exc:
        raise _named(exc, Path(path), "create a file beside it") from None
    try:
        yield tmp
        _finish(tmp, target)
        fault_point("atomic-rename")
        os.replace(tmp, target)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and not isinstance(exc, OutputError):
            raise _named(exc, Path(path), "write it") from None
        raise
    finally:
        os.close(lock)
    fsync_dir(target.parent)


@contextlib.contextmanager
def atomic_write(path: str | Path, mode: str = "w", **open_kw: Any) -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; on success rename it over ``path`` (:func:`atomic_path`).

    ``mode`` is ``"w"`` (text) or ``"wb"`` (binary); ``open_kw`` goes to
    :func:`open` (``newline``, ``encoding``). On any exception, including
    ``KeyboardInterrupt``, the temporary file is removed and ``path`` is left
    as it was.
    """
    if mode not in ("w", "wb"):
        raise ParameterError(f"atomic_write mode must be 'w' or 'wb' (got {mode!r})")
    with atomic_path(path) as tmp, open(tmp, mode, **open_kw) as fh:
        yield fh


# -- writing a set ---------------------------------------------------------------------------------------
class OutputSet:
    """Files replaced together: after any failure, Ctrl-C or kill, the set is all old or all new.

    :meth:`stage` (or :meth:`open`, :meth:`write`) gives each file a temporary
    beside its target; :meth:`remove` adds an old file that the new set does
    not have; :meth:`commit` makes the set the new one. Used as a context
    manager, a set left without :meth:`commit` (an exception, Ctrl-C) removes
    its temporaries and changes nothing.

    The commit, holding a lock on every folder of the set (``flock`` on the
    folders themselves), writes a journal (absolute paths: the pairs temporary
    -> target, the files to remove) into every folder, then renames and
    removes, then removes the journals. The set is committed once every journal
    is written. A process killed before that leaves partial journals, which
    :func:`recover` rolls back (the old set stands); one killed after it leaves
    journals that :func:`recover` completes (the new set stands). Every check of
    an output path or folder recovers that folder first.
    """

    def __init__(self) -> None:
        self._staged: dict[Path, tuple[Path, int]] = {}
        self._removed: list[Path] = []
        self.committed = False

    def __enter__(self) -> OutputSet:
        return self

    def __exit__(self, *exc: Any) -> None:
        if not self.committed:
            self.discard()
        self._release()

    def stage(self, target: str | Path, what: str = "output file", *, keep_suffix: bool = False) -> Path:
        """A temporary path for ``target`` (checked: a regular file or a new path); ``keep_suffix`` ends it in
        the target's suffix (a writer that picks the format by it). Write it in place: a writer that renames
        a file of its own over it loses the temporary's lock."""
        user = Path(target)
        real = Path(os.path.abspath(_check_target(target, what)))
        if real in self._staged:
            raise ParameterError(f"{what}: {str(user)!r} is already in this set of outputs; give each its own file")
        try:
            fault_point(f"stage-{len(self._staged) + 1}")
            self._staged[real] = _temporary(real, keep_suffix)
        except OSError as exc:
            raise _named(exc, user, "create a file beside it") from None
        return self._staged[real][0]

    @contextlib.contextmanager
    def open(self, target: str | Path, mode: str = "w", what: str = "output file", **open_kw: Any) -> Iterator[IO[Any]]:
        """:meth:`stage` ``target`` and open its temporary (``"w"`` or ``"wb"``); an OS error names ``target``."""
        if mode not in ("w", "wb"):
            raise ParameterError(f"OutputSet.open mode must be 'w' or 'wb' (got {mode!r})")
        tmp = self.stage(target, what)
        try:
            with open(tmp, mode, **open_kw) as fh:
                yield fh
        except OSError as exc:
            if isinstance(exc, OutputError):
                raise
            raise _named(exc, Path(target), "write it") from None

    def write(self, target: str | Path, data: bytes | str, what: str = "output file") -> None:
        """Stage ``target`` with ``data`` (bytes, or UTF-8 text)."""
        raw = data.encode("utf-8") if isinstance(data, str) else data
        with self.open(target, "wb", what) as fh:
            fh.write(raw)

    def unstage(self, target: str | Path) -> None:
        """Leave ``target`` out of the set after all (a drawing that was interrupted): its temporary goes."""
        staged = self._staged.pop(Path(os.path.abspath(_check_target(target, "output file"))), None)
        if staged is not None:
            with contextlib.suppress(OSError):
                os.unlink(staged[0])
            os.close(staged[1])

    def remove(self, target: str | Path) -> None:
        """The commit removes ``target`` (an old file that the new set does not have), if it exists."""
        p = Path(target)
        self._removed.append(Path(os.path.realpath(p) if p.is_symlink() else os.path.abspath(p)))

    def commit(self) -> None:
        """Make the set the new one: journals, renames, journals removed. An OS error names the file."""
        for target, (tmp, _) in self._staged.items():
            try:
                _finish(tmp, target)
            except OSError as exc:
                raise _named(exc, target, "write it") from None
        folders = sorted({str(t.parent) for t in [*self._staged, *self._removed]})
        token = secrets.token_hex(8)
        plan = {"replace": [[str(tmp), str(t)] for t, (tmp, _) in self._staged.items()],
                "remove": [str(p) for p in self._removed],
                "journals": [os.path.join(d, f"{JOURNAL_PREFIX}{token}.json") for d in folders]}
        with _folders_locked(folders):
            try:
                _write_journals(plan)
            except OSError as exc:                 # a full disk: the old set stands; name the set's first file
                first = next(iter(self._staged), Path(folders[0]))
                raise _named(exc, first, "write it with the rest of its set") from None
            self.committed = True                  # every journal written: the new set stands
            try:
                fault_point("journal")
                _apply(plan)
            except KeyboardInterrupt:              # Ctrl-C past the commit point: finish the set, then stop
                _apply(plan)
                raise

    def discard(self) -> None:
        """Remove the temporaries; the old files stay as they were."""
        for tmp, _ in self._staged.values():
            with contextlib.suppress(OSError):
                os.unlink(tmp)

    def _release(self) -> None:
        for _, lock in self._staged.values():
            with contextlib.suppress(OSError):
                os.close(lock)
        self._staged.clear()


@contextlib.contextmanager
def _folders_locked(folders: list[str]) -> Iterator[None]:
    """An exclusive ``flock`` on each folder (in sorted order: no deadlock between two sets), for a commit or
    a recovery; folders that cannot be opened are skipped."""
    fds = []
    try:
        for d in sorted(folders):
            with contextlib.suppress(OSError):
                fd = os.open(d, os.O_RDONLY | os.O_DIRECTORY)
                fds.append(fd)
                fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        for fd in fds:
            os.close(fd)


def _write_journals(plan: dict[str, Any]) -> None:
    """Each journal of ``plan``, atomically; on failure the ones written are removed (the old set stands)."""
    written = []
    try:
        for j in plan["journals"]:
            with atomic_write(j, "w", encoding="utf-8") as fh:
                json.dump(plan, fh)
            written.append(j)
            fault_point(f"journal-{len(written)}")
    except BaseException:
        for j in written:
            with contextlib.suppress(OSError):
                os.unlink(j)
        raise


def _apply(plan: dict[str, Any]) -> None:
    """Carry out a journal: each temporary still there renamed over its target, the removals, then the
    journals removed. Idempotent: a second pass (a concurrent recovery) finds nothing left to do."""
    for i, (tmp, target) in enumerate(plan["replace"]):
        fault_point(f"rename-{i + 1}")
        with contextlib.suppress(FileNotFoundError):
            os.replace(tmp, target)
    for target in plan["remove"]:
        with contextlib.suppress(FileNotFoundError, IsADirectoryError):
            os.unlink(target)
    fault_point("renamed")
    for j in plan["journals"]:
        fsync_dir(Path(j).parent)
    for j in plan["journals"]:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(j)


def _roll_back(plan: dict[str, Any]) -> None:
    """A commit killed while it wrote its journals: its temporaries and journals go, the old set stands."""
    for tmp, _ in plan["replace"]:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
    for j in plan["journals"]:
        with contextlib.suppress(OSError):
            os.unlink(j)


def _trusted_plan(path: Path) -> dict[str, Any] | None:
    """The plan of the journal ``path`` if it is one nhtrack wrote for this user, else None (left alone):
    owned by this user; absolute paths; every target, removal and journal in the folders of the journals,
    this journal among them; every temporary beside its target and named as ours."""
    try:
        if path.stat().st_uid != os.getuid():
            return None
        plan = json.loads(path.read_text(encoding="utf-8"))
        journals = [Path(j) for j in plan["journals"]]
        folders = {j.parent for j in journals}
        pairs = [(Path(tmp), Path(t)) for tmp, t in plan["replace"]]
        removed = [Path(r) for r in plan["remove"]]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    token = path.name[len(JOURNAL_PREFIX):]
    ok = (path.resolve() in {j.resolve() for j in journals}
          and all(j.is_absolute() and j.name == JOURNAL_PREFIX + token for j in journals)
          and all(t.is_absolute() and t.parent in folders and tmp.parent == t.parent
                  and _temporary_pattern(t.name).fullmatch(tmp.name)
                  for tmp, t in pairs)
          and all(r.is_absolute() and r.parent in folders for r in removed))
    return plan if ok else None


def recover(directory: str | Path) -> int:
    """Settle the sets whose commit a killed process left in ``directory``: a complete set of journals is
    carried out (the new set stands), a partial one rolled back (the old set stands); journals that nhtrack
    did not write for this user are left alone. Then our temporaries there that no writer holds and no one
    touched for :data:`STALE_SECONDS` go. Returns the sets completed."""
    d = Path(os.path.abspath(directory))
    done = 0
    try:
        names = [e.name for e in os.scandir(d) if e.name.startswith(".nhtrack-")]
    except OSError:
        return 0
    for name in names:
        if not _JOURNAL_RE.fullmatch(name) or (plan := _trusted_plan(d / name)) is None:
            continue
        with _folders_locked([os.path.dirname(j) for j in plan["journals"]]):
            if not (d / name).exists():             # its writer (or another recovery) settled it meanwhile
                continue
            if all(os.path.exists(j) for j in plan["journals"]):
                _apply(plan)
                done += 1
            else:
                _roll_back(plan)
    now = time.time()
    for name in names:
        if name.startswith(TEMP_PREFIX):
            with contextlib.suppress(OSError):
                if now - (d / name).stat().st_mtime > STALE_SECONDS:
                    _unlink_if_stale(d / name)
    return done


def _temporary_pattern(name: str) -> re.Pattern[str]:
    """The names :func:`_temporary` gives the temporaries of a file ``name``."""
    return re.compile(rf"{re.escape(TEMP_PREFIX + name[:_STEM])}\.{_RAND}(?:{re.escape(Path(name).suffix)})?")


def _remove_stale(parent: Path, name: str) -> None:
    """The temporaries of writers of ``name`` that were killed (not a live writer's, another file's, nor a
    user's)."""
    mine = _temporary_pattern(name)
    for stale in parent.glob(f"{TEMP_PREFIX}{name[:_STEM]}.*"):
        if mine.fullmatch(stale.name):
            _unlink_if_stale(stale)


def check_output_path(path: str | Path, what: str = "output") -> Path:
    """Check that ``path`` can be written, before any work is done; return it as a Path.

    Refuses, in one line naming ``what``: a directory; an existing target that
    is not a regular file (``/dev/full``, a FIFO); a missing parent directory;
    and a parent where no file can be created (it is tried, with a temporary
    file that is removed at once). Completes a set a killed writer committed in
    that folder (:func:`recover`) and removes the temporaries killed writers of
    this file left.
    """
    p = _check_target(path, what)
    parent = p.parent
    recover(parent)
    _remove_stale(parent, p.name)
    try:                                  # the very temporary name atomic_write will use
        tmp, lock = _temporary(p)
    except OSError as exc:
        raise ParameterError(f"{what}: cannot create {p.name!r} in {str(parent)!r} "
                             f"({exc.strerror or type(exc).__name__}); choose another path") from None
    os.unlink(tmp)
    os.close(lock)
    return p


def check_output_dir(path: str | Path, what: str = "output folder") -> Path:
    """Check that ``path`` is, or can be made, a folder where files can be written; create it.

    Refuses in one line: a file in the way, a folder that cannot be created,
    or one where no file can be created (it is tried). Completes a set a killed
    writer committed there (:func:`recover`).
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
    recover(d)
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
