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

__all__ = ["Plant", "DAEPlant", "Controller", "StartsFromMeasurement", "Reference", "TerminalPolicy", "VehicleModel",
           "Current", "Integrator", "check", "reference_values", "plant_parameters", "plant_params_with", "no_signals", "own_inputs"]


def no_signals(diag, u, p):
    """The default :attr:`Controller.hot_signals`: no extra series."""
    return ()


def own_inputs(u):
    """The default :attr:`VehicleModel.hot_physical`: the inputs are the physical actuation."""
    return u


@runtime_checkable
class Plant(Protocol):
    """What the controller drives.

    Rules for an implementer:

    1. ``state_names`` name the state ``x``; ``input_names`` the inputs ``u``
       (a controller's ``input_names`` must equal them); ``q_names`` and
       ``v_names`` the configuration and the speeds the sensors read.
    2. ``hot_rhs(t, x, u, p) -> tuple`` is ``x'``, one float per state, a hot
       function (the module docstring) of the struct ``p = hot_params()``.
    3. ``hot_measure(x, p) -> tuple`` is what the sensors read, in
       ``measurement_names`` order: the configuration, then the speeds. A
       unicycle-type plant (``unicycle = True``) reads ``(y1, y2, heading, v1,
       v2, ...)``; ``measures_sway`` says that its sixth measurement is a sway
       speed (the sensors' noise adds to it).
    4. ``hot_outputs(x, u, p) -> tuple`` gives the ``output_names`` series (a
       constraint error, a reaction force); ``constraint_output`` names the one
       that is the constraint error ("" if none).
    5. ``initial_state(x0)`` checks a start and returns it as an array of the
       state's length, with a one-line :class:`~nhtrack.errors.ParameterError`
       for a bad one.
    6. Optional: ``vehicle_model``, the :class:`VehicleModel` a controller of
       this plant uses for its feedback (registered controller factories are
       offered it as ``vehicle``); ``hot_limit(u1, u2, u_max, delta_max) -> u``,
       the actuator limit of a two-input plant that the loop options'
       ``u_max`` and ``delta_max`` set (the AUV's thrust and deflection (8); a
       plant without it takes no limits or lag); ``parameters()``, its named
       numeric parameters as a mapping (what studies perturb by name), with
       ``hot_params_with(values)``, the struct with some of them replaced
       (a one-line :class:`~nhtrack.errors.ParameterError` for values that
       make no vehicle). Without them, the named parameters are the scalar
       fields of ``hot_params()`` (:func:`plant_parameters`).
    7. A DAE plant (``is_dae = True``) runs on IDAS only and implements
       :class:`DAEPlant` besides.
    8. Optional: ``initial_states(X0)``, :meth:`initial_state` of every row of
       a 2-D float array at once (a batch's starts), the same rows and errors;
       without it a batch calls ``initial_state`` row by row.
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
class DAEPlant(Plant, Protocol):
    """A plant whose model is a DAE: ``x' = f(x, z, u)``, ``0 = g(x, z, u)`` with algebraic ``z`` (IDAS).

    Rules for an implementer, besides :class:`Plant`'s:

    1. ``is_dae = True``; ``n_alg`` is the number of algebraic variables
       (the multipliers of the constraints, ``lambda``).
    2. ``casadi_dae(ca, x, z, u, p) -> (ode, alg)`` builds the two residuals
       as CasADi expressions of the symbols ``x``, ``z`` and the inputs ``u``,
       with ``p`` the parameter struct.
    3. ``initial_algebraic(x, u, p) -> array`` is a consistent ``z`` at a state
       and input: IDAS starts from it.
    """

    n_alg: int

    def casadi_dae(self, ca: Any, x: Any, z: Any, u: Any, p: Any) -> tuple[Any, Any]: ...

    def initial_algebraic(self, x: Any, u: Any, p: Any) -> np.ndarray: ...


@runtime_checkable
class TerminalPolicy(Protocol):
    """A discrete event of the controller (the terminal hold at a point).

    Rules for an implementer:

    1. ``hot_guard(t, m, r, cs, p) -> float``: the event fires where it
       crosses zero from above (the loop locates it to the solver's tolerance).
    2. ``hot_jump(t, m, r, cs, p) -> cs``: the controller's discrete state
       after it, a tuple of its ``n_discrete`` floats.
    3. ``requires_constant_reference``: it needs a point reference (compose
       refuses another); ``holds_target`` (optional): it holds the target of a
       point, so a law singular there runs on without a resolution stop.
    4. ``hot_params()`` is its struct (the controller's holds it as ``terminal``).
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

    Rules for an implementer:

    1. ``input_names`` are the plant's inputs it commands.
    2. ``hot_feedback(m, uh1, uh2, p) -> u`` reads the measurement names in
       ``requires``, a prefix of the plant's ``measurement_names``.
    3. ``hot_physical(u) -> tuple`` maps the inputs to the physical actuation
       reported in results (the AUV's thrust and angle (8); by default the
       inputs themselves).
    4. ``hot_params()`` is its struct; a law's struct holds it as ``model``.
    5. Optional: ``hot_limit(u1, u2, u_max, delta_max) -> u``, the actuator
       limit of a two-input vehicle, as :class:`Plant` rule 6 (a magnitude
       ``u_max`` and a deflection ``delta_max`` of the input vector); a law
       that plans within the limits (NMPC) takes them only from a model
       that declares it.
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

    Rules for an implementer (:class:`~nhtrack.control.modelled.ModelledController`
    gives rules 1 and 2 to a law built on a :class:`VehicleModel`):

    1. ``input_names`` are the plant's inputs it commands, in order;
       ``requires`` the measurement names it reads, a prefix of the plant's.
    2. ``hot_law(t, m, r, xc, cs, p) -> (u, xc', diag)``: the inputs, the
       derivative of its ``n_state`` continuous states ``xc`` (a tuple, empty
       for none) and its ``diag_names`` diagnostics, a hot function of the
       struct ``p = hot_params()``.
    3. ``initial_state()`` is ``xc`` at the start (an array of ``n_state``);
       a law that starts from the first measurement implements
       :class:`StartsFromMeasurement` besides.
    4. ``hot_initial(p) -> cs`` is its discrete state at the start, a tuple of
       ``n_discrete`` floats; ``terminal`` is the :class:`TerminalPolicy` that
       changes it (:class:`~nhtrack.control.terminal.NoTerminal` for none), and
       ``p.terminal`` its struct.
    5. ``hot_signals(diag, u, p) -> tuple`` gives the ``signal_names`` series
       from the diagnostics and the commanded inputs, on the stored samples
       only (never in the right-hand side): a Lyapunov function, a thrust.
       Every diagnostic and signal is a series of the result by its name;
       ``series`` groups several under one name (``{"uhat": ("uhat1", "uhat2")}``).
    6. ``requires_unicycle``: it needs unicycle-type kinematics (compose
       refuses another plant). ``compilable = False``: it calls Python objects
       (NMPC), so it runs on the SciPy path only. ``preview``: the reference a
       predictive law plans against (None for the others), which must be the
       loop's.
    7. ``singular_at_target`` (optional): the law has no value at the target
       of a constant reference; a run there under a terminal policy that does
       not hold the target ends ``REACHED`` at the solver's resolution.
    8. ``heading_cosine`` (optional): the diagnostic that is the cosine of the
       heading error (the geometric law's ``cos_th``); the metric ``visited_pi``
       reads it, and is 0 for a law without one.
    9. ``heading_reference`` (optional): the two diagnostics ``(cos, sin)``
       of the heading the law steers a unicycle-type plant to (the geometric
       law's ``("c3r", "s3r")``, q3r of (30)); a study's ``x0.theta0`` sets
       the start heading against it, and is refused for a law without one.
    10. A registered factory (:mod:`nhtrack.registry`) names the keywords it
        takes: ``vehicle`` (the plant's :class:`VehicleModel`), ``model`` (the
        parameters of ``--params``), ``reference``, ``gains``, ``terminal``, and
        its own options (the ``[controller]`` table).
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
    heading_cosine: ClassVar[str] = ""
    heading_reference: ClassVar[tuple[str, ...]] = ()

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

    Rules for an implementer:

    1. ``hot_eval(t, p) -> (y1, y2, y1', y2', y1'', y2'', y1''', y2''')``, a
       hot function of ``p = hot_params()``, each pair the derivative of the
       one before (a law reads up to the third).
    2. ``is_constant``: a fixed point (a terminal policy needs one).
    3. ``compilable = False`` for a Python callable: the SciPy path only.
    4. nhtrack reads its values through :func:`reference_values` and needs
       nothing else.
    """

    name: str
    is_constant: bool
    hot_eval: Callable[..., tuple]
    compilable: ClassVar[bool] = True

    def hot_params(self) -> Any: ...


@runtime_checkable
class Current(Protocol):
    """An ocean current ``c(t, x, y)`` in the inertial frame (:mod:`nhtrack.loop.currents`).

    Rules for an implementer:

    1. ``hot_eval(t, x, y, p) -> (cx, cy)`` [m/s], a hot function of
       ``p = hot_params()`` at time ``t`` and inertial position ``(x, y)``
       (the plant's first two states).
    2. It is irrotational in the plants' sense: it adds to the position's
       rate, and the plant's velocity states stay relative to the water.
    3. It is smooth in ``t``, ``x`` and ``y`` (continuous first derivatives):
       the adaptive steppers and the laws' observers assume it.
    4. ``compilable = False`` for Python code that numba cannot compile (the
       SciPy path only).
    5. Objects that compare equal give the same current (loops are cached by
       their options).
    """

    name: str
    hot_eval: Callable[..., tuple]
    compilable: ClassVar[bool] = True

    def hot_params(self) -> Any: ...


@runtime_checkable
class Integrator(Protocol):
    """A path that runs a composed loop: SciPy, the compiled engine, IDAS.

    Rules for an implementer:

    1. ``integrate(loop, x0, grid, *, divergence_bound, progress, meta)``
       returns the run's :class:`~nhtrack.results.SimResult` on the output
       ``grid``, with the rows it computed.
    2. It never returns NaNs silently: a run that diverges or fails ends with
       a failure status and its time (:class:`~nhtrack.status.Status`).
    3. ``solves_dae`` says whether it takes DAE plants (and only those).
    """

    solves_dae: ClassVar[bool]

    def integrate(self, loop: Any, x0: Any, grid: np.ndarray, *, divergence_bound: float, progress: bool,
                  meta: dict[str, Any] | None) -> Any: ...


def plant_parameters(plant: Plant) -> dict[str, float]:
    """The plant's named numeric parameters (:class:`Plant` rule 6): its ``parameters()``, or else the scalar
    fields of its struct."""
    own = getattr(plant, "parameters", None)
    if own is not None:
        return {k: float(v) for k, v in own().items()}
    p = plant.hot_params()
    return {f: float(v) for f, v in zip(p._fields, p) if isinstance(v, (int, float))}


def plant_params_with(plant: Plant, values: Mapping[str, float]) -> Any:
    """The plant's struct with the named parameters ``values`` (keys of :func:`plant_parameters`)."""
    own = getattr(plant, "hot_params_with", None)
    return own(values) if own is not None else plant.hot_params()._replace(**values)


def reference_values(ref: Reference, t: float) -> tuple[float, ...]:
    """The eight values of ``ref`` at ``t`` (:attr:`Reference.hot_eval` on its parameters), as floats."""
    return tuple(float(v) for v in ref.hot_eval(float(t), ref.hot_params()))


def _members(proto: type) -> list[str]:
    names = [n for n in proto.__dict__.get("__annotations__", {})]
    names += [n for n, v in proto.__dict__.items() if callable(v) and not n.startswith("_")]
    return list(dict.fromkeys(names))


#: members whose default the loop reads itself (``getattr``): a class need not have them
_OPTIONAL = frozenset({"singular_at_target", "holds_target", "heading_cosine", "heading_reference"})
_MEMBERS = {proto: _members(proto) for proto in (Plant, TerminalPolicy, VehicleModel, Controller, Reference,
                                                  Current, Integrator)}
_MEMBERS[DAEPlant] = list(dict.fromkeys(_MEMBERS[Plant] + _members(DAEPlant)))


def check(obj: Any, proto: type, what: str) -> None:
    """Raise a one-line :class:`ParameterError` naming what ``obj`` lacks to be a ``proto`` (every declared
    member is looked up, also on a class that subclasses the protocol and so passes ``isinstance``)."""
    if isinstance(obj, type):
        raise ParameterError(f"the {what} {obj.__name__} is a class; pass an instance, {obj.__name__}(...)")
    missing = [n for n in _MEMBERS[proto] if n not in _OPTIONAL and not hasattr(obj, n)]
    if missing:
        raise ParameterError(f"the {what} {type(obj).__name__} does not implement the {what} protocol "
                             f"(missing {', '.join(missing) or 'a member'}); see nhtrack.protocols.{proto.__name__}")
