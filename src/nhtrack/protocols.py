"""The declared interfaces of nhtrack's components (``typing.Protocol``).

A component is a frozen object with *hot functions*: plain Python over floats
and tuples, reading its parameters by name from a struct (:mod:`nhtrack.structs`),
calling only the math names ``sin``, ``cos``, ``sqrt``, ``atan2`` (...) and
other hot functions. :func:`nhtrack.compose` binds them into one closed loop
(:mod:`nhtrack.loop.hot`), which then runs unchanged on the SciPy path, the
compiled engine (single runs and batches) and, rebound to CasADi, the DAE
path. A class that has these attributes is a component; nothing needs to be
registered for it to run (:mod:`nhtrack.registry` gives names to the CLI and
to study files).

Conventions: ``t`` time; ``x`` a plant's state and ``y`` the loop's; ``u`` the
plant's inputs (a tuple); ``m`` a measurement (a tuple, named by
``measurement_names``); ``r`` the reference values
``(y1, y2, y1', y2', y1'', y2'', y1''', y2''')``; ``cs`` a controller's
discrete state (a tuple); ``p`` the component's parameters.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

__all__ = ["Plant", "Controller", "Reference", "TerminalPolicy", "VehicleModel"]


@runtime_checkable
class Plant(Protocol):
    """What the controller drives.

    Hot interface
    -------------
    ``hot_rhs(t, x, u, p) -> tuple``
        ``x'``, one float per state (``state_names``).
    ``hot_measure(x, p) -> tuple``
        What sensors read, in ``measurement_names`` order. Unicycle-type plants
        (``unicycle = True``) start with ``(q1, q2, heading, v1, v2)``.
    ``hot_outputs(x, u, p) -> tuple``
        Named outputs (``output_names``: a constraint error, a reaction force).
    """

    name: str
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    measurement_names: tuple[str, ...]
    output_names: tuple[str, ...]
    hot_rhs: Callable[..., tuple]
    hot_measure: Callable[..., tuple]
    hot_outputs: Callable[..., tuple]

    def hot_params(self) -> Any:
        """The parameters as a struct instance."""

    def initial_state(self, x0: Any) -> np.ndarray:
        """``x0`` as the plant's state, checked (one-line error)."""


@runtime_checkable
class TerminalPolicy(Protocol):
    """A discrete event of the controller (the terminal hold at a point).

    ``hot_guard(t, m, r, cs, p) -> float``: an event fires where it crosses zero
    from above; ``hot_jump(t, m, r, cs, p) -> cs``: the discrete state after it.
    """

    requires_constant_reference: ClassVar[bool]
    hot_guard: Callable[..., float]
    hot_jump: Callable[..., tuple]

    def hot_params(self) -> Any: ...


@runtime_checkable
class VehicleModel(Protocol):
    """A controller's model of the vehicle: the feedback that turns a law's ``uhat`` into the plant's inputs.

    ``hot_feedback(m, uh1, uh2, p) -> u`` reads the measurement names in
    ``requires`` (a prefix of the plant's measurement); ``physical(u)`` maps
    stored inputs to the physical actuation reported in results.
    """

    name: str
    input_names: tuple[str, ...]
    requires: tuple[str, ...]
    hot_feedback: Callable[..., tuple]

    def hot_params(self) -> Any: ...

    def physical(self, u: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class Controller(Protocol):
    """A control law.

    Hot interface
    -------------
    ``hot_law(t, m, r, xc, cs, p) -> (u, xc', diagnostics)``
        The plant's inputs, the derivative of the controller's ``n_state``
        continuous states ``xc``, and ``diag_names`` diagnostics (tuples).
    ``hot_initial(p) -> cs``
        The initial discrete state (``n_discrete`` floats).

    ``signals(diag, u)`` turns the diagnostics and the commanded inputs of a
    run into named result series; ``terminal`` is its :class:`TerminalPolicy`.
    """

    name: str
    input_names: tuple[str, ...]
    requires: tuple[str, ...]
    diag_names: tuple[str, ...]
    n_state: int
    n_discrete: int
    terminal: Any
    hot_law: Callable[..., tuple]
    hot_initial: Callable[..., tuple]

    def hot_params(self) -> Any: ...

    def initial_state(self) -> np.ndarray: ...

    def signals(self, diag: dict[str, np.ndarray], u: np.ndarray) -> dict[str, np.ndarray]: ...


@runtime_checkable
class Reference(Protocol):
    """An output trajectory with three derivatives.

    ``hot_eval(t, p) -> (y1, y2, y1', y2', y1'', y2'', y1''', y2''')``;
    ``compilable`` is False for a Python callable (the SciPy path only).
    """

    name: str
    is_constant: bool
    hot_eval: Callable[..., tuple]

    def hot_params(self) -> Any: ...
