"""Helpers shared by the test files (not tests themselves)."""
from pathlib import Path

from nhtrack import fileio


def tiny(**over):
    """A three-run grid study over the start heading, with sections replaced or merged by ``over``."""
    d = {"study": {"name": "tiny", "design": "grid", "t_final": 2.0, "dt_out": 0.1, "chunk": 2},
         "scenario": {"reference": "circle"},
         "vary": {"x0.theta0": {"values": [-1.0, 0.0, 1.0]}}}
    for k, v in over.items():
        d[k] = {**d.get(k, {}), **v} if isinstance(v, dict) and k != "vary" else v
    return d


def listing(d: Path) -> list[str]:
    """Every path below ``d``, relative and sorted."""
    return sorted(str(p.relative_to(d)) for p in d.rglob("*"))


def one_line(e) -> str:
    """The message of an exception (or pytest's ExceptionInfo), asserted to be one line."""
    s = str(e.value if hasattr(e, "value") else e)
    assert "\n" not in s, s
    return s


def recording_atomic_write(monkeypatch, *modules, raising=True):
    """Route ``modules``' atomic_write through a recorder; returns the list of (path, mode) written.

    ``raising=False`` also sets it on a module that does not import atomic_write (yet)."""
    seen = []
    real = fileio.atomic_write

    def rec(path, mode="w", **kw):
        seen.append((str(path), mode))
        return real(path, mode, **kw)

    for mod in modules:
        monkeypatch.setattr(mod, "atomic_write", rec, raising=raising)
    return seen
