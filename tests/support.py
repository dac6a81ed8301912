"""Helpers shared by the test files (not tests themselves)."""
import contextlib
import io
import os
import pickle
import resource
import signal
from pathlib import Path

import pytest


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


#: the memory a corpus entry may add to the test process, and the seconds it may take
CAP_BYTES = 1 << 30
CAP_SECONDS = 60


def _address_space() -> int:
    """This process's virtual size [bytes] (what RLIMIT_AS counts)."""
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")


def capped(call, extra_bytes: int = CAP_BYTES, seconds: int = CAP_SECONDS):
    """Run ``call()`` in a forked child with at most ``extra_bytes`` more address space than this process
    and ``seconds`` of time (``resource.setrlimit``, ``signal.alarm``): a read without a bound fails the
    entry instead of the machine. Returns what ``call`` returned, or raises what it raised (rebuilt: the
    class name, its ``ValueError`` / ``RuntimeError`` nature and the message), or ``CapExceeded``."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:                                              # the child: capped, reports, exits
        os.close(r)
        try:
            limit = _address_space() + extra_bytes
            resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
            signal.alarm(seconds)
            out = ("ok", call())
        except BaseException as exc:                          # noqa: BLE001 - everything goes to the parent
            out = ("raised", type(exc).__name__, str(exc), isinstance(exc, ValueError),
                   isinstance(exc, RuntimeError), [c.__name__ for c in type(exc).__mro__])
        try:
            data = pickle.dumps(out)
        except Exception as exc:                              # noqa: BLE001
            data = pickle.dumps(("raised", "PicklingError", str(exc), False, False, []))
        with os.fdopen(w, "wb") as fh:
            fh.write(data)
        os._exit(0)
    os.close(w)
    with os.fdopen(r, "rb") as fh:
        data = fh.read()
    _, status = os.waitpid(pid, 0)
    if os.WIFSIGNALED(status) or not data:
        sig = os.WTERMSIG(status) if os.WIFSIGNALED(status) else 0
        raise CapExceeded(f"the entry was killed (signal {sig}): over {seconds} s or {extra_bytes >> 20} MiB")
    out = pickle.loads(data)
    if out[0] == "ok":
        return out[1]
    raise Raised(*out[1:])


class CapExceeded(AssertionError):
    """A corpus entry ran out of its memory or time cap."""


class Raised(Exception):
    """What a capped call raised: ``name`` (its class), the message, and whether it was a ValueError or a
    RuntimeError; ``mro`` the names of its classes."""

    def __init__(self, name: str, message: str, value_error: bool, runtime_error: bool, mro: list[str]):
        super().__init__(f"{name}: {message}")
        self.name, self.message, self.value_error, self.runtime_error, self.mro = (
            name, message, value_error, runtime_error, mro)


def _preloaded():
    """The CLI and the modules its commands import when they run, imported here, in the parent: a forked
    entry then starts in milliseconds instead of importing them again (a second each)."""
    import importlib
    for name in ("nhtrack.app.cli", "nhtrack.app.compare", "nhtrack.app.animate", "nhtrack.app.reproduce",
                 "nhtrack.studies.runner", "nhtrack.studies.spec", "nhtrack.vehicles.symbolic.examples",
                 "nhtrack.vehicles.symbolic.reduction", "sympy", "pyarrow.parquet"):
        with contextlib.suppress(ImportError):
            importlib.import_module(name)
    from nhtrack.app.cli import main
    return main


def main_capped(argv: list[str]) -> tuple[int, str, str]:
    """``nhtrack.app.cli.main(argv)`` under :func:`capped`: ``(exit code, stdout, stderr)``."""
    main = _preloaded()

    def run():
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = main(list(argv))
        return rc, out.getvalue(), err.getvalue()
    return capped(run)


def slow(*values):
    """A parametrize case that runs with ``pytest -m slow`` only (the default run keeps the others)."""
    return pytest.param(*values, marks=pytest.mark.slow)
