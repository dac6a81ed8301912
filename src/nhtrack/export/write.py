"""Writing an exported library into a folder: built and checked first, then put in place whole.

:func:`write_library` writes the files into a fresh folder beside the target,
compiles them there with the library's warning flags in double and in float
(so a library that does not build is never delivered), runs the golden check
if asked, and only then moves the folder into place. The target must be new,
empty, or a folder an earlier export wrote (it holds :data:`MARKER`); anything
else is refused before any work, and a failure leaves nothing behind.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

from ..errors import OutputError, ParameterError
from .binding import compile_shared, compiler
from .golden import golden_text
from .library import CLaw
from .templates import CFLAGS

__all__ = ["write_library", "check_target", "MARKER", "build_checks"]

#: the file that makes a folder an export's (it lists the files written)
MARKER = ".nhtrack-export.json"


def check_target(out: str | Path, what: str = "--out") -> Path:
    """``out`` as a folder an export may write: new (in an existing folder), empty, or an earlier export's."""
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise ParameterError(f"{what} {str(path)!r} is a file, not a folder; give a new folder for the library")
    if path.is_dir():
        entries = [p.name for p in path.iterdir()]
        if entries and MARKER not in entries:
            raise ParameterError(f"{what} {str(path)!r} exists and was not written by nhtrack export (no "
                                 f"{MARKER}); give a new or an empty folder")
        foreign = sorted(set(entries) - _ours(path))
        if entries and foreign:
            raise ParameterError(f"{what} {str(path)!r} holds files nhtrack export did not write ({', '.join(foreign[:3])}"
                                 f"{', ...' if len(foreign) > 3 else ''}), which replacing it would delete: move them, "
                                 "or give another folder")
    elif not path.parent.is_dir():
        raise ParameterError(f"{what} {str(path)!r}: the folder {str(path.parent)!r} does not exist")
    parent = path.resolve().parent
    if not (os.access(parent, os.W_OK) and (not path.is_dir() or os.access(path, os.W_OK))):
        raise ParameterError(f"{what} {str(path)!r}: {str(parent)!r} is not writable (the library is built beside "
                             "the folder and moved into place)")
    return path


#: what ``make`` and the benchmark build beside an export's files
_BUILT = re.compile(r"(.*\.o|lib.*\.(a|so)|test_golden|\.real-.*)\Z")


def _ours(path: Path) -> set[str]:
    """The names in an export's folder that it wrote (its marker's list) or that its Makefile builds."""
    try:
        listed = set(json.loads((path / MARKER).read_text()).get("files", []))
    except (OSError, ValueError, AttributeError):
        listed = set()
    return listed | {MARKER} | {p.name for p in path.iterdir() if _BUILT.match(p.name)}


def build_checks(folder: Path, lib: CLaw, golden: bool) -> list[str]:
    """Compile the library in double and float with the warning flags, and run the golden check on
    ``golden.txt``: one line per check done (a one-line error for the first that fails)."""
    done = []
    src = folder / f"{lib.prefix}.c"
    with tempfile.TemporaryDirectory(prefix="nhtrack-build-") as tmp:
        for real in ("double", "float"):
            compile_shared([src], Path(tmp) / f"lib_{real}.so", real)
            done.append(f"compiled with {CFLAGS} -DNHTRACK_REAL={real}")
        if golden:
            exe = compile_shared([folder / "test_golden.c", src], Path(tmp) / "test_golden", shared=False)
            ran = subprocess.run([str(exe), str(folder / "golden.txt")], capture_output=True, text=True)
            if ran.returncode:
                raise ParameterError(f"the golden check failed: {ran.stdout.strip() or ran.stderr.strip()}")
            done.append(ran.stdout.strip().splitlines()[0])
    return done


def write_library(lib: CLaw, out: str | Path, golden: int = 0, build: bool = True, seed: int = 0) -> list[str]:
    """Write ``lib`` into the folder ``out`` (see the module docstring); the checks done, one line each."""
    target = check_target(out)
    if build:
        compiler()                                   # a missing compiler: refused before any work
    files = lib.files()
    if golden:
        files["golden.txt"] = golden_text(lib, golden, seed)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    try:
        os.chmod(tmp, 0o777 & ~_umask())                # a folder as mkdir makes it, not mkdtemp's 0700
        for name, text in files.items():
            (tmp / name).write_text(text)
        (tmp / MARKER).write_text(json.dumps({"files": sorted(files), "by": lib.provenance()}, indent=1) + "\n")
        done = build_checks(tmp, lib, bool(golden)) if build else []
        _put_in_place(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return done


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _put_in_place(tmp: Path, target: Path) -> None:
    """Replace ``target`` (absent, empty, or an earlier export) by the folder ``tmp``."""
    old = None
    try:
        if target.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old.", dir=target.parent))
            os.rename(target, old / "lib")
        os.rename(tmp, target)
    except OSError as exc:
        if old is not None and not target.exists():
            os.rename(old / "lib", target)
        raise OutputError(f"cannot write the library to {str(target)!r}: {exc.strerror or exc}") from None
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
