"""Plugins: a user's plants, controllers and references, by name on every surface.

A plugin is a Python module that registers components when it is imported
(:func:`nhtrack.register_controller`, :func:`~nhtrack.register_plant`,
:func:`~nhtrack.register_reference`). nhtrack imports plugins from four places:

1. the entry points of the group ``nhtrack.plugins`` of the installed
   distributions, as a package declares them in its ``pyproject.toml``::

       [project.entry-points."nhtrack.plugins"]
       mylaws = "mylaws"                 # a module: importing it registers
       robots = "myrobots.nh:register"   # or a callable, called once with no argument

2. the modules named in the environment variable ``NHTRACK_PLUGINS``
   (comma-separated, ``MODULE`` or ``MODULE:CALLABLE``);
3. ``--plugin MODULE`` on the command line (repeatable, after any command);
4. ``plugins = ["MODULE", ...]`` in a run configuration or a study file.

The first two are found on the first lookup of a name (:func:`discover`, called
by every registry); the last two are loaded by the command that reads them
(:func:`load`). Rules for a plugin:

1. Importing it registers its components and does nothing else that takes
   time or writes files: it runs in every worker process too.
2. A name it registers must be new; ``replace=True`` replaces a built-in on
   purpose.
3. It must be importable by the worker processes of ``compare`` and of
   studies: an installed distribution, a module on ``PYTHONPATH``, or a module
   in the current folder (``--plugin``, as ``--reference MODULE:CALLABLE``) or
   beside the configuration that names it. Local workers are given the same
   plugins and folders (:func:`loaded`); a remote Dask cluster needs the module
   installed on its workers.
4. A plugin that fails to import costs only itself: from the entry points or
   ``NHTRACK_PLUGINS``, a one-line :class:`PluginWarning`; named on the command
   line or in a file, a one-line :class:`PluginError` (the run needs it).

Every registered component records its origin (:func:`origin`): the plugin that
registered it, else the top-level package of its factory (``nhtrack`` for the
built-ins); ``nhtrack list`` shows it.
"""
from __future__ import annotations

import contextlib
import importlib
import importlib.metadata
import os
import sys
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path

from .errors import NhtrackError

__all__ = ["GROUP", "ENV", "PluginError", "PluginWarning", "load", "load_all", "discover", "loaded", "origin"]

#: the entry-point group nhtrack reads
GROUP = "nhtrack.plugins"
#: the environment variable of plugin modules (comma-separated)
ENV = "NHTRACK_PLUGINS"


class PluginError(NhtrackError):
    """A plugin named on the command line or in a file could not be imported or run."""


class PluginWarning(UserWarning):
    """A plugin found by its entry point or in ``NHTRACK_PLUGINS`` could not be imported: it is skipped."""


#: the plugins loaded in this process: spec -> (origin, folders it was looked for in)
_LOADED: dict[str, tuple[str, tuple[str, ...]]] = {}
_STATE = {"discovered": False, "origin": None}


def origin() -> str | None:
    """The plugin being loaded now (a registry records it as the origin of what it registers), or None."""
    return _STATE["origin"]


@contextlib.contextmanager
def _loading(label: str) -> Iterator[None]:
    previous = _STATE["origin"]
    _STATE["origin"] = label
    try:
        yield
    finally:
        _STATE["origin"] = previous


def _check_spec(spec: object, where: str) -> str:
    if not isinstance(spec, str) or not all(p.isidentifier() for p in spec.partition(":")[0].split(".")) \
            or spec.count(":") > 1 or (":" in spec and not spec.partition(":")[2].isidentifier()):
        raise PluginError(f"{where}: a plugin is a module name such as 'mylaws' or 'mylaws:register' (got {spec!r})")
    return spec


def _import(spec: str, folders: Sequence[str]) -> None:
    """Import ``MODULE`` (and call ``CALLABLE`` of ``MODULE:CALLABLE``), looking in ``folders`` too."""
    for folder in folders:
        if folder not in sys.path:
            sys.path.append(folder)
    module_name, _, attr = spec.partition(":")
    module = importlib.import_module(module_name)
    if attr:
        register = getattr(module, attr, None)
        if not callable(register):
            raise AttributeError(f"module {module_name!r} has no callable {attr!r}")
        register()


def _reason(exc: BaseException) -> str:
    if isinstance(exc, SyntaxError):
        return f"SyntaxError: {exc.msg} ({exc.filename}, line {exc.lineno})"
    return " ".join(f"{type(exc).__name__}: {exc}".split())


def load(spec: str, folders: Sequence[str | Path] = (), *, where: str = "--plugin") -> None:
    """Import the plugin ``spec`` (``MODULE`` or ``MODULE:CALLABLE``) once, looking in the current folder and
    ``folders`` besides ``sys.path``; a failure is a one-line :class:`PluginError` that names it and ``where``
    it was asked for."""
    spec = _check_spec(spec, where)
    if spec in _LOADED:
        return
    discover()                           # the installed ones first: a plugin may build on another
    paths = tuple(dict.fromkeys([os.getcwd(), *(str(Path(f).resolve()) for f in folders)]))
    try:
        with _loading(spec):
            _import(spec, paths)
    except (Exception, SystemExit) as exc:      # user code may raise anything while importing, even exit
        raise PluginError(f"{where}: plugin {spec!r} failed to load: {_reason(exc)}") from None
    _LOADED[spec] = (spec, paths)


def load_all(specs: Sequence[tuple[str, Sequence[str]]]) -> None:
    """Load plugins as :func:`loaded` lists them: what a worker process calls to see what its parent sees."""
    for spec, folders in specs:
        load(spec, folders, where="worker")


def loaded() -> tuple[tuple[str, tuple[str, ...]], ...]:
    """The plugins this process loaded by name (``--plugin``, files), with their folders, for workers."""
    return tuple((spec, paths) for spec, (_, paths) in _LOADED.items())


def _entry_points() -> list[tuple[str, str]]:
    eps = importlib.metadata.entry_points(group=GROUP)
    return [(f"{ep.dist.name if ep.dist else ep.name}", ep.value) for ep in sorted(eps, key=lambda e: e.name)]


def _env_specs() -> list[str]:
    return [s.strip() for s in os.environ.get(ENV, "").split(",") if s.strip()]


def discover() -> tuple[str, ...]:
    """Load, once per process, the entry points of :data:`GROUP` and the modules of :data:`ENV`; the one-line
    messages of those that failed (each also a :class:`PluginWarning`), which are skipped."""
    package = sys.modules.get(__package__)
    if _STATE["discovered"] or getattr(getattr(package, "__spec__", None), "_initializing", False):
        return ()                        # once; and not while nhtrack itself is importing (a plugin imports it)
    _STATE["discovered"] = True
    failed = []
    found = [(dist, value, f"entry point {dist!r}") for dist, value in _entry_points()]
    found += [(spec, spec, ENV) for spec in _env_specs()]
    for label, spec, where in found:
        try:
            with _loading(label):
                _import(_check_spec(spec, where), (os.getcwd(),) if where == ENV else ())
        except (Exception, SystemExit) as exc:
            failed.append(f"plugin {spec!r} ({where}) skipped: {_reason(exc)}")
    for message in failed:
        warnings.warn(message, PluginWarning, stacklevel=2)
    return tuple(failed)
