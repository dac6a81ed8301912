"""The declared interfaces of nhtrack's components (``typing.Protocol``).

A component is a frozen object with *hot functions*: plain Python over floats
and tuples, reading its parameters by name from a struct (:mod:`nhtrack.structs`),
calling only the math names ``sin``, ``cos``, ``sqrt``, ``hypot``, ``atan2`` (...)
and other hot functions. :func:`nhtrack.compose` checks each component against
its protocol (:func:`check`) and binds the hot functions into one closed loop
(:mod:`nhtrack.loop.hot`), which then runs unchanged on the SciPy path, the
compiled engine (single runs and batches) and, rebound to CasADi, the DAE
path. Nothing needs to be registered for a component to run
(:mod:`nhtrack.registry` gives names to the CLI and to study files).

A class may implement a protocol structurally (it has every attribute) or
subclass it, and then inherits the defaults written here (``is_dae = False``,
``compilable = True``, no extra signals, ...).

Conventions: ``t`` time; ``x`` a plant's state and ``y`` the loop's; ``u`` the
plant's inputs (a tuple); ``m`` a measurement (a tuple, named by
``measurement_names``); ``r`` the reference values
``(y1, y2, y1', y2', y1'', y2'', y1''', y2''')``; ``cs`` a controller's
discrete state (a tuple); ``p`` the component's parameters.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from .errors import ParameterError

__all__ = ["Plant", "Controller", "StartsFromMeasurement", "Reference", "TerminalPolicy", "VehicleModel", "Integrator",
           "check",
           "no_signals", "own_inputs"]


def no_signals(diag, u, p):
    """The default :attr:`Controller.hot_signals`: no extra series."""
    return ()


def own_inputs(u):
    """The default :attr:`VehicleModel.hot_physical`: the inputs are the physical actuation."""
    return u


@runtime_checkable
class Plant(Protocol):
    """What the controller drives.

    Hot interface
    -------------
    ``hot_rhs(t, x, u, p) -> tuple``
        ``x'``, one float per state (``state_names``).
    ``hot_measure(x, p) -> tuple``
        What sensors read, in ``measurement_names`` order: the configuration
        (``q_names``), then the speeds (``v_names``). Unicycle-type plants
        (``unicycle = True``) read ``(q1, q2, heading, v1, v2, ...)``.
    ``hot_outputs(x, u, p) -> tuple``
        Named outputs (``output_names``: a constraint error, a reaction force);
        ``constraint_output`` names the one that is the constraint error ("" if none).

    ``measures_sway`` says that the seventh measurement is a sway speed
    (the sensors' noise adds to it); ``is_dae`` that the plant is a DAE (IDAS only).
    """

    name: str
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    measurement_names: tuple[str, ...]
    q_names: tuple[str, ...]
    v_names: tuple[str, ...]
    output_names: tuple[str, ...]
    hot_rhs: Callable[..., tuple]
    hot_measure: Callable[..., tuple]
    hot_outputs: Callable[..., tuple]
    unicycle: ClassVar[bool] = False
    measures_sway: ClassVar[bool] = False
    constraint_output: ClassVar[str] = ""
    is_dae: ClassVar[bool] = False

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

    hot_guard: Callable[..., float]
    hot_jump: Callable[..., tuple]
    requires_constant_reference: ClassVar[bool] = False
    #: it holds the target of a point (a law singular there then runs on: no resolution stop)
    holds_target: ClassVar[bool] = False

    def hot_params(self) -> Any: ...


@runtime_checkable
class VehicleModel(Protocol):
    """A controller's model of the vehicle: the feedback that turns a law's ``uhat`` into the plant's inputs.

    ``hot_feedback(m, uh1, uh2, p) -> u`` reads the measurement names in
    ``requires`` (a prefix of the plant's measurement); ``hot_physical(u) ->
    tuple`` maps the inputs to the physical actuation reported in results
    (the AUV's thrust and angle (8); by default the inputs themselves).
    """

    name: str
    input_names: tuple[str, ...]
    requires: tuple[str, ...]
    hot_feedback: Callable[..., tuple]
    hot_physical: Callable[..., tuple] = staticmethod(own_inputs)

    def hot_params(self) -> Any: ...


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
    ``hot_signals(diag, u, p) -> tuple``
        ``signal_names`` series computed from the diagnostics and the
        commanded inputs, on the stored samples only (never in the
        right-hand side): a Lyapunov function, the physical thrust.

    Every diagnostic and signal is a series of the result by its name;
    ``series`` adds series made of several of them (``{"uhat": ("uhat1",
    "uhat2")}``). ``terminal`` is its :class:`TerminalPolicy`;
    ``requires_unicycle`` that it needs a plant with unicycle kinematics;
    ``compilable`` is False for a law that calls Python objects (NMPC: the
    SciPy path only); ``preview`` is the reference a predictive law plans
    against (None for the others), which must be the loop's.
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
    hot_signals: Callable[..., tuple] = staticmethod(no_signals)
    signal_names: ClassVar[tuple[str, ...]] = ()
    series: ClassVar[Mapping[str, tuple[str, ...]]] = {}
    requires_unicycle: ClassVar[bool] = False
    compilable: ClassVar[bool] = True
    preview: ClassVar[Any] = None
    #: the law has no value at the target of a constant reference (the geometric law's angle(w)): a run there,
    #: under a terminal policy that does not hold the target, ends ``REACHED`` at the solver's resolution
    singular_at_target: ClassVar[bool] = False

    def hot_params(self) -> Any: ...

    def initial_state(self) -> np.ndarray: ...


@runtime_checkable
class StartsFromMeasurement(Protocol):
    """A controller whose states start from the first measurement (an observer's estimate of the position).

    The loop calls ``initial_state_from(m0)`` with the plant's measurement at
    ``x0`` (without noise) instead of :meth:`Controller.initial_state`.
    """

    def initial_state_from(self, m0: tuple) -> np.ndarray: ...


@runtime_checkable
class Reference(Protocol):
    """An output trajectory with three derivatives.

    ``hot_eval(t, p) -> (y1, y2, y1', y2', y1'', y2'', y1''', y2''')``;
    ``compilable`` is False for a Python callable (the SciPy path only).
    """

    name: str
    is_constant: bool
    hot_eval: Callable[..., tuple]
    compilable: ClassVar[bool] = True

    def hot_params(self) -> Any: ...


@runtime_checkable
class Integrator(Protocol):
    """A path that runs a composed loop: SciPy, the compiled engine, IDAS.

    ``integrate(loop, x0, grid, *, divergence_bound, progress, meta)`` returns
    the run's :class:`~nhtrack.results.SimResult` on the output ``grid``;
    ``solves_dae`` says whether it takes DAE plants (and only those).
    """

    solves_dae: ClassVar[bool]

    def integrate(self, loop: Any, x0: Any, grid: np.ndarray, *, divergence_bound: float, progress: bool,
                  meta: dict[str, Any] | None) -> Any: ...


def _members(proto: type) -> list[str]:
    names = [n for n in proto.__dict__.get("__annotations__", {})]
    names += [n for n, v in proto.__dict__.items() if callable(v) and not n.startswith("_")]
    return list(dict.fromkeys(names))


#: members whose default the loop reads itself (``getattr``): a class need not have them
_OPTIONAL = frozenset({"singular_at_target", "holds_target"})
_MEMBERS = {proto: _members(proto) for proto in (Plant, TerminalPolicy, VehicleModel, Controller, Reference,
                                                  Integrator)}


def check(obj: Any, proto: type, what: str) -> None:
    """Raise a one-line :class:`ParameterError` naming what ``obj`` lacks to be a ``proto`` (every declared
    member is looked up, also on a class that subclasses the protocol and so passes ``isinstance``)."""
    if isinstance(obj, type):
        raise ParameterError(f"the {what} {obj.__name__} is a class; pass an instance, {obj.__name__}(...)")
    missing = [n for n in _MEMBERS[proto] if n not in _OPTIONAL and not hasattr(obj, n)]
    if missing:
        raise ParameterError(f"the {what} {type(obj).__name__} does not implement the {what} protocol "
                             f"(missing {', '.join(missing) or 'a member'}); see nhtrack.protocols.{proto.__name__}")
