"""The ``nhtrack`` console script. It is a module of its own, outside the package, so that a Ctrl-C while
the library loads (numpy, numba, SymPy: a second or two) ends in one line and exit 130, not a traceback."""
import os
import signal

__all__ = ["program"]


def _interrupted_while_loading(signum, frame) -> None:
    os.write(2, b"nhtrack: interrupted\n")
    os._exit(130)


def program() -> int:
    """Load the CLI with Ctrl-C handled, then run it (:func:`nhtrack.app.cli.program`)."""
    previous = signal.signal(signal.SIGINT, _interrupted_while_loading)
    from nhtrack.app.cli import program as run
    signal.signal(signal.SIGINT, previous)         # from here on main() answers Ctrl-C in one line
    return run()
