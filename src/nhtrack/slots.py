"""Names a hot function reads that a composition binds: declared where they are read.

The engine's kernels read the loop's sizes and tableau (``NY``, ``STAGES``, ...)
and the loop's hot functions (``loop_rhs``, ...); the closed loop reads its
components' (``plant_rhs``, ``controller_law``, ...); a law built on a vehicle
model reads the model's (``model_feedback``). :func:`nhtrack.backend.bind`
gives each a value in a copy of the function, per composition
(:meth:`nhtrack.loop.compose.ClosedLoop.kernels`). Each module declares the names
it reads as a :class:`Slot`, with a line on what binds it, so that a reader and
a linter can follow every name; a function used unbound fails at the slot, by
its name.
"""
from __future__ import annotations

from typing import Any, NoReturn

__all__ = ["Slot"]


class Slot:
    """A declared name that :func:`nhtrack.backend.bind` replaces in the copy it makes."""

    __slots__ = ("name",)

    def __init__(self, name: str) -> None:
        self.name = name

    def __repr__(self) -> str:
        return f"Slot({self.name!r})"

    def __call__(self, *args: Any, **kwargs: Any) -> NoReturn:
        raise RuntimeError(f"{self.name} is bound per composition (nhtrack.compose binds it); this function was "
                           "called unbound")
