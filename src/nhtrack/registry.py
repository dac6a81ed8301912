"""Components by name: the plants, controllers and references of the CLI, run configs, studies and compare.

A registry maps a name to a factory, a one-line summary and its origin. User
code adds to it (:func:`register_plant`, :func:`register_controller`,
:func:`register_reference`), directly or in a plugin (:mod:`nhtrack.plugins`:
an entry point, ``--plugin MODULE``, ``plugins = [...]`` in a file,
``NHTRACK_PLUGINS``), and the name then works in ``nhtrack simulate
--controller NAME``, ``nhtrack list``, ``compare --controllers`` and a study's
``controller = "NAME"``. A reference that builds with no field is a scenario
too (``--scenario NAME``), over the ``t_final`` it was registered with.

The keyword contract of a factory. It is called with the keywords it names
(all of them if it takes ``**kwargs``):

* a plant: ``factory(params=AUVParams)`` (the ``--params`` parameters);
* a controller: ``vehicle`` (the plant's :class:`~nhtrack.protocols.VehicleModel`,
  built from the controller's parameters), ``model`` (those parameters, an
  :class:`~nhtrack.AUVParams` for the built-in plants), ``reference``,
  ``gains`` and ``terminal`` (``--gains``, ``--terminal``: given to a factory
  that does not name them, they are refused in one line), and its own options
  (a ``[controller]`` table), which it must name;
* a reference: ``factory(**fields)``, the fields of its study table.

Of the context keywords (``offered``), a factory gets those it names, so one
written for fewer keeps working; a keyword it requires and is not given, or
a ``TypeError`` it raises on its keywords, is a one-line
:class:`~nhtrack.errors.ParameterError`.

Examples
--------
>>> CONTROLLERS.create("geometric").name
'geometric'
>>> sorted(PLANTS)
['constrained', 'dae', 'reduced', 'unconstrained']
>>> CONTROLLERS.create("pid")
Traceback (most recent call last):
...
nhtrack.errors.ParameterError: unknown controller 'pid'; registered: backstepping, dfl, eso, geometric, kanayama, nmpc, robust, samson, sideslip, sideslip_eso (nhtrack list)
"""
from __future__ import annotations

import dataclasses
import functools
import inspect
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

from .control.baselines import BacksteppingController, DFLController, KanayamaController, SamsonController
from .control.gains import DEFAULT_GAINS
from .control.geometric import GeometricController
from .control.current import CurrentObserver, CurrentRateObserver
from .control.eso import ChannelObservers, ESOController
from .control.nmpc import NMPCController
from .control.robust import Adaptation, RobustController
from .control.sideslip import SideslipController, SideslipESOController
from .control.terminal import NoTerminal
from . import plugins
from .errors import ParameterError
from .references.expression import ExpressionReference
from .references.families import CircleReference, LemniscateReference, PointReference, SquareReference
from .vehicles.auv.plants import ConstrainedPlant, DAEPlant, ReducedPlant, UnconstrainedPlant

__all__ = ["Registry", "PLANTS", "CONTROLLERS", "REFERENCES", "register_plant", "register_controller",
           "register_reference", "create_controller"]


@dataclass(frozen=True)
class Entry:
    """One registered component: its factory, a one-line summary and where it comes from."""

    name: str
    factory: Callable[..., Any]
    summary: str
    #: the plugin that registered it (:func:`nhtrack.plugins.origin`), else its factory's top-level package
    origin: str = "nhtrack"
    #: a reference's horizon as a scenario (``--scenario NAME``) [s]
    t_final: float = 20.0


class Registry(Mapping[str, Entry]):
    """Names of one kind of component (plant, controller, reference) and their factories."""

    def __init__(self, kind: str, offered: frozenset[str] = frozenset()) -> None:
        self.kind = kind
        #: keywords callers offer every factory of this kind; a factory that does not name one is not given it
        self.offered = offered
        self._entries: dict[str, Entry] = {}

    def register(self, name: str, factory: Callable[..., Any], summary: str = "", *, replace: bool = False,
                 t_final: float = 20.0) -> None:
        """Add ``name``; an existing name needs ``replace=True``."""
        if not (isinstance(name, str) and name.replace("-", "_").isidentifier()):
            raise ParameterError(f"a {self.kind} name must be a word such as 'my_law' (got {name!r})")
        if not callable(factory):
            raise ParameterError(f"the {self.kind} {name!r} needs a callable factory (got {type(factory).__name__})")
        if name in self._entries and not replace:
            raise ParameterError(f"the {self.kind} {name!r} is registered already; pass replace=True to replace it")
        if not (isinstance(t_final, (int, float)) and 0 < t_final < float("inf")):
            raise ParameterError(f"the {self.kind} {name!r}: t_final must be a number > 0 (got {t_final!r})")
        line = summary or (factory.__doc__ or "").strip().split("\n")[0]
        origin = plugins.origin() or (getattr(factory, "__module__", None) or "__main__").split(".")[0]
        self._entries[name] = Entry(name, factory, line.rstrip("."), origin, float(t_final))

    def create(self, name: str, **kwargs: Any) -> Any:
        """Build the component ``name``. Of the keywords callers offer every factory (:attr:`offered`), a
        factory gets those it names (all with ``**kwargs``), so one written for fewer keeps working; any
        other keyword goes to it as given (a misspelt field still fails)."""
        factory = self.entry(name).factory
        given = _accepted(f"{self.kind} {name!r}", factory, kwargs, self.offered)
        try:
            return factory(**given)
        except TypeError as exc:          # a factory that passes its keywords on (``**fields``) to one that refuses
            raise ParameterError(f"the {self.kind} {name!r} refused its keywords "
                                 f"({', '.join(given) or 'none'}): {' '.join(str(exc).split())}") from None

    def entry(self, name: str) -> Entry:
        """The entry ``name``, or a one-line :class:`~nhtrack.errors.ParameterError` listing the names."""
        if not isinstance(name, str) or name not in self:
            raise ParameterError(f"unknown {self.kind} {name!r}; registered: {', '.join(sorted(self))} "
                                 "(nhtrack list)")
        return self._entries[name]

    def takes(self, name: str, keyword: str) -> bool:
        """Whether the factory of ``name`` names ``keyword`` (or takes ``**kwargs``)."""
        names = self.keywords(name)
        return names is None or keyword in names

    def keywords(self, name: str) -> tuple[str, ...] | None:
        """The keywords the factory of ``name`` names (None: any, it takes ``**kwargs``)."""
        params = _parameters(self.entry(name).factory)
        if params is None or any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
            return None
        return tuple(n for n, p in params.items() if p.kind is not inspect.Parameter.VAR_POSITIONAL)

    def builds_bare(self, name: str) -> bool:
        """Whether the factory of ``name`` needs no keyword (every parameter has a default)."""
        params = _parameters(self.entry(name).factory)
        return params is None or all(p.default is not inspect.Parameter.empty or
                                     p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD) for p in params.values())

    def __getitem__(self, name: str) -> Entry:
        plugins.discover()
        return self._entries[name]

    def __contains__(self, name: object) -> bool:
        plugins.discover()
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        plugins.discover()
        return iter(self._entries)

    def __len__(self) -> int:
        plugins.discover()
        return len(self._entries)


_SIGNATURES: dict[Any, Mapping[str, inspect.Parameter] | None] = {}


def _parameters(factory: Callable[..., Any]) -> Mapping[str, inspect.Parameter] | None:
    """The factory's parameters, or None for a builtin without a signature (read once per factory: a study
    builds a controller per run)."""
    try:
        return _SIGNATURES[factory]
    except (KeyError, TypeError):
        pass
    try:
        params: Mapping[str, inspect.Parameter] | None = inspect.signature(factory).parameters
    except (TypeError, ValueError):
        params = None
    try:
        _SIGNATURES[factory] = params
    except TypeError:                              # an unhashable callable: read each time
        pass
    return params


def _accepted(what: str, factory: Callable[..., Any], kwargs: dict[str, Any], offered: frozenset[str]) -> dict[str, Any]:
    """The keywords ``factory`` gets: the offered ones it names, and every other one, which it must name; a
    keyword it requires and is not given is named too."""
    params = _parameters(factory)
    if params is None:                             # a builtin without a signature: give it everything
        return kwargs
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return kwargs
    unknown = sorted(k for k in kwargs if k not in params and k not in offered)
    if unknown:
        raise ParameterError(f"the {what} takes no {', '.join(map(repr, unknown))}; it takes "
                             f"{', '.join(p for p in params if p not in offered) or 'nothing else'}")
    out = {k: v for k, v in kwargs.items() if k in params}
    missing = [n for n, p in params.items() if p.default is inspect.Parameter.empty and n not in out
               and p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)]
    if missing:
        raise ParameterError(f"the {what} needs {', '.join(map(repr, missing))}")
    return out


PLANTS = Registry("plant", frozenset({"params"}))
CONTROLLERS = Registry("controller", frozenset({"gains", "model", "terminal", "reference", "vehicle"}))
REFERENCES = Registry("reference")


def create_controller(name: str, plant: str, model: Any, **kwargs: Any) -> Any:
    """The controller ``name`` for the plant ``plant``: offered ``model`` (the controller's parameters) and,
    if the plant declares one, its ``vehicle_model`` built from those parameters, as ``vehicle``."""
    return controller_factory(name, plant, model, **kwargs)()


def controller_factory(name: str, plant: str, model: Any, **kwargs: Any) -> Callable[..., Any]:
    """``make(**more)``: :func:`create_controller` with these arguments and ``more`` (a study's per-run gains),
    the plant's vehicle model built once."""
    vehicle = getattr(PLANTS.create(plant, params=model), "vehicle_model", None)
    context = {"vehicle": vehicle} if vehicle is not None else {}
    return functools.partial(CONTROLLERS.create, name, model=model, **context, **kwargs)


def register_plant(name: str, factory: Callable[..., Any], summary: str = "", *, replace: bool = False) -> None:
    """Register a plant factory ``factory(params=AUVParams)``."""
    PLANTS.register(name, factory, summary, replace=replace)


def register_controller(name: str, factory: Callable[..., Any], summary: str = "", *,
                        replace: bool = False) -> None:
    """Register a controller factory ``factory(gains=..., model=..., terminal=...)``."""
    CONTROLLERS.register(name, factory, summary, replace=replace)


def register_reference(name: str, factory: Callable[..., Any], summary: str = "", *,
                       replace: bool = False, t_final: float = 20.0) -> None:
    """Register a reference factory ``factory(**fields)``. One that builds with no fields is a scenario too
    (``--scenario NAME``, ``compare --scenarios``), from rest over ``t_final`` seconds."""
    REFERENCES.register(name, factory, summary, replace=replace, t_final=t_final)


def _plant(cls):
    def factory(params=None):
        return cls() if params is None else cls(params)
    factory.__doc__ = (cls.__doc__ or "").strip().split("\n")[0]
    return factory


def _geometric(gains=None, model=None, terminal=None):
    """The paper's hierarchical geometric law (27)-(37), with the feedback (22)."""
    kw = {k: v for k, v in (("gains", gains), ("model", model), ("terminal", terminal)) if v is not None}
    return GeometricController(**kw)


def _refuse_geometric_options(cls, gains, terminal) -> None:
    """The geometric law's gains and terminal policy mean nothing to another law: say so, not ignore them."""
    if gains is not None and gains != DEFAULT_GAINS:
        raise ParameterError(f"--gains / gains are the geometric law's (k1, k2, k3, k4); the {cls.name} "
                             f"controller has its own gains: build {cls.__name__}(...) in Python")
    if terminal is not None and not isinstance(terminal, NoTerminal):
        raise ParameterError(f"the {cls.name} controller has no terminal policy; drop --terminal / terminal")


def _baseline(cls):
    def factory(gains=None, model=None, terminal=None, reference=None, vehicle=None, **fields):
        _refuse_geometric_options(cls, gains, terminal)
        _known_fields(cls, fields, cls.gain_names())
        return cls(**fields) if model is None else cls(model=model, **fields)
    factory.__doc__ = (cls.__doc__ or "").strip().split("\n")[0]
    return factory


def _known_fields(cls, given, names) -> None:
    """Refuse, in one line, a keyword (a ``[controller]`` key) that ``cls`` does not take."""
    unknown = sorted(k for k in given if k not in names)
    if unknown:
        raise ParameterError(f"the {cls.name} controller takes no {', '.join(map(repr, unknown))}; its options "
                             f"([controller] keys) are {', '.join(names)}")


def _part(cls, value, what: str):
    """An options object (``CurrentObserver``, ``Adaptation``) from itself or from a table of its fields."""
    if value is None or isinstance(value, cls):
        return cls() if value is None else value
    if not isinstance(value, Mapping):
        raise ParameterError(f"{what} must be a table of {cls.__name__} fields (got {type(value).__name__})")
    names = tuple(f.name for f in dataclasses.fields(cls))
    unknown = sorted(k for k in value if k not in names)
    if unknown:
        raise ParameterError(f"{what} has no {', '.join(map(repr, unknown))}; its keys are {', '.join(names)}")
    return cls(**value)


def _robust(gains=None, model=None, terminal=None, observer=None, adaptation=None, c0=(0.0, 0.0)):
    """The paper's law with a current observer and adaptive drags (docs/robust.md)."""
    kw = {k: v for k, v in (("gains", gains), ("model", model), ("terminal", terminal)) if v is not None}
    return RobustController(observer=_part(CurrentObserver, observer, "[controller.observer]"),
                            adaptation=_part(Adaptation, adaptation, "[controller.adaptation]"), c0=c0, **kw)


def _eso(gains=None, model=None, terminal=None, observer=None, channels=None, c0=(0.0, 0.0)):
    """The paper's law with a current-and-rate observer and channel disturbance observers (docs/robust.md)."""
    kw = {k: v for k, v in (("gains", gains), ("model", model), ("terminal", terminal)) if v is not None}
    return ESOController(observer=_part(CurrentRateObserver, observer, "[controller.observer]"),
                         channels=_part(ChannelObservers, channels, "[controller.channels]"), c0=c0, **kw)


def _sideslip(gains=None, model=None, terminal=None, reference=None, vehicle=None, observer=None, **fields):
    """Hand-position feedback linearization of the AUV with sway (docs/robust.md)."""
    _refuse_geometric_options(SideslipController, gains, terminal)
    _known_fields(SideslipController, fields, ("eps", "p1", "p2", "observer"))
    obs = _part(CurrentObserver, observer, "[controller.observer]")
    return SideslipController(observer=obs, **fields) if model is None else SideslipController(
        observer=obs, model=model, **fields)


def _sideslip_eso(gains=None, model=None, terminal=None, reference=None, vehicle=None, observer=None,
                  channels=None, **fields):
    """The hand-position law with disturbance observers on its channels: sway-model error (docs/robust.md)."""
    _refuse_geometric_options(SideslipESOController, gains, terminal)
    _known_fields(SideslipESOController, fields, ("eps", "p1", "p2", "observer", "channels"))
    kw = dict(observer=_part(CurrentRateObserver, observer, "[controller.observer]"), **fields)
    if channels is not None:
        kw["channels"] = _part(ChannelObservers, channels, "[controller.channels]")
    return SideslipESOController(**kw) if model is None else SideslipESOController(model=model, **kw)


def _expression(expr, params=None):
    """Two formulas X(t), Y(t), differentiated exactly (``expr = ["X", "Y"]`` or ``"X; Y"``)."""
    if isinstance(expr, str):
        return ExpressionReference.parse(expr, params)
    if not (isinstance(expr, (list, tuple)) and len(expr) == 2):
        raise ParameterError(f"a formula reference's expr must be two formulas [\"X(t)\", \"Y(t)\"] or "
                             f"\"X(t); Y(t)\" (got {expr!r})")
    return ExpressionReference(expr[0], expr[1], params)


#: the NMPC options a [controller] table may set (every field but the reference and the model)
NMPC_OPTIONS = tuple(f.name for f in dataclasses.fields(NMPCController) if f.name not in ("reference", "model"))


def _nmpc(gains=None, model=None, terminal=None, reference=None, vehicle=None, **fields):
    """NMPC on the reduced model (CasADi Opti + IPOPT; the SciPy path)."""
    if reference is None:
        raise ParameterError("the nmpc controller plans against the loop's reference: pass reference=...")
    _refuse_geometric_options(NMPCController, gains, terminal)
    _known_fields(NMPCController, fields, NMPC_OPTIONS)
    return NMPCController(reference, **fields) if model is None else NMPCController(reference, model=model, **fields)


_nmpc.compilable = False      # what it builds calls Python objects (exporters read it before building)


register_plant("reduced", _plant(ReducedPlant), "the reduced model (18), (20): (24)-(25) under (22)")
register_plant("constrained", _plant(ConstrainedPlant), "the constrained model (6) as an ODE, lambda eliminated")
register_plant("unconstrained", _plant(UnconstrainedPlant), "the AUV without the constraint: sway only damped")
register_plant("dae", _plant(DAEPlant), "the DAE (6) with lambda algebraic, by IDAS (needs nhtrack[dae])")
register_controller("geometric", _geometric)
register_controller("kanayama", _baseline(KanayamaController), "Kanayama et al. 1990, lifted to v' = uhat")
register_controller("samson", _baseline(SamsonController), "Samson's law with De Luca-Oriolo-Samson's schedule")
register_controller("dfl", _baseline(DFLController), "dynamic feedback linearization (Oriolo et al. 2002)")
register_controller("nmpc", _nmpc, "NMPC: CasADi Opti + IPOPT on the RK4 reduced model (SciPy path; "
                    "needs nhtrack[dae])")
register_controller("backstepping", _baseline(BacksteppingController), "backstepping (Jiang & Nijmeijer 1997)")
register_controller("robust", _robust)
register_controller("eso", _eso)
register_controller("sideslip", _sideslip)
register_controller("sideslip_eso", _sideslip_eso)
register_reference("point", PointReference, "a constant point, the paper's (5, -5)")
register_reference("circle", CircleReference, "a circle, the paper's (5 cos t, 5 sin t)")
register_reference("lemniscate", LemniscateReference, "a figure-eight (lemniscate of Gerono)", t_final=40.0)
register_reference("square", SquareReference, "a square with rounded corners (four odd harmonics)", t_final=40.0)
register_reference("expr", _expression, "two formulas X(t), Y(t) in t, differentiated exactly (--reference-expr)")
