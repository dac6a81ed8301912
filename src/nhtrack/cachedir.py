"""Where nhtrack keeps generated code: ``$NHTRACK_CACHE_DIR``, else the user cache folder of the platform.

The default is :func:`platformdirs.user_cache_dir` ``("nhtrack")``: ``~/.cache/nhtrack`` on Linux (or
``$XDG_CACHE_HOME/nhtrack``), ``~/Library/Caches/nhtrack`` on macOS, ``%LOCALAPPDATA%\\nhtrack\\Cache``
on Windows. ``NHTRACK_CACHE_DIR`` overrides it: the generated models then sit at its top, the
other generated modules in its sub-folders.

Generated modules (the symbolic toolkit's models, the structs' unpackers) are
written once per content hash and imported from there; numba caches their
machine code beside them.
"""
from __future__ import annotations

import hashlib
import importlib.abc
import importlib.util
import os
import sys
import tempfile
from pathlib import Path
from types import ModuleType

import platformdirs

__all__ = ["cache_dir", "load_generated"]

_MEMO: dict[str, ModuleType] = {}
_PREFIX = "nhtrack_generated_"
_SUBS = ("codegen", "structs")


class _GeneratedFinder(importlib.abc.MetaPathFinder):
    """Finds ``nhtrack_generated_STEM_HASH`` in the cache, so that machine code numba cached in one
    process (which names the generated module) loads in another."""

    def find_spec(self, name, path=None, target=None):
        if not name.startswith(_PREFIX):
            return None
        stem = name[len(_PREFIX):]
        for sub in _SUBS:
            f = cache_dir(sub) / f"{stem}.py"
            if f.is_file():
                return importlib.util.spec_from_file_location(name, f)
        return None


if not any(isinstance(f, _GeneratedFinder) for f in sys.meta_path):
    sys.meta_path.append(_GeneratedFinder())


def cache_dir(sub: str = "codegen") -> Path:
    """The folder ``sub`` of the cache, created if missing (a temporary folder if the home one is read-only)."""
    root = os.path.expanduser(os.environ.get("NHTRACK_CACHE_DIR", ""))
    d = Path(root) / sub if root else Path(platformdirs.user_cache_dir("nhtrack", appauthor=False)) / sub
    if root and sub == "codegen":
        d = Path(root)                     # the documented layout: generated models at the top
    try:
        d.mkdir(parents=True, exist_ok=True)
        return d
    except OSError:
        d = Path(tempfile.gettempdir()) / f"nhtrack-{sub}"
        d.mkdir(parents=True, exist_ok=True)
        return d


def load_generated(source: str, stem: str, sub: str = "codegen") -> ModuleType:
    """Write ``source`` (once per content hash) as ``STEM_HASH.py`` in the cache and import it."""
    key = hashlib.sha256(source.encode()).hexdigest()[:16]
    if key in _MEMO:
        return _MEMO[key]
    path = cache_dir(sub) / f"{stem}_{key}.py"
    if not path.exists() or path.read_text() != source:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(source)
        os.replace(tmp, path)
    name = f"{_PREFIX}{stem}_{key}"
    if name in sys.modules:                        # imported already (by numba loading its cache)
        _MEMO[key] = sys.modules[name]
        return _MEMO[key]
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    sys.modules[spec.name] = mod  # type: ignore[union-attr]
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    _MEMO[key] = mod
    return mod
