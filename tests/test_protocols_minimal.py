"""For each protocol, a class with exactly its declared members, and no nhtrack base class, runs on every path
it claims: a plant, a vehicle model, a reference and a terminal policy written here, with the structural
controller of tests/test_composition.py, on SciPy, the engine (single run and batch) and an integrator of
our own (fixed-step RK4 on the loop's Python functions).

One loop is composed (one compile): the plant is a unicycle with speed and turn-rate drag, the model's
feedback cancels the drag, the reference is a circle of radius 3 at 0.5 rad/s.
"""
from dataclasses import dataclass
from math import cos, sin
from typing import ClassVar

import numpy as np
import pytest

from nhtrack import EngineOptions, ScipyIntegrator, compose, simulate, simulate_batch
from nhtrack.errors import ParameterError
from nhtrack.protocols import Controller, Integrator, Plant, Reference, TerminalPolicy, VehicleModel, check
from nhtrack.status import Status
from nhtrack.structs import struct
from tests.support import one_line
from tests.test_composition import ProportionalController

DragHot = struct("MiniDragHot", ("d_v", "d_w"))
CircleHot = struct("MiniCircleHot", ("radius", "rate"))
NoHot = struct("MiniNoHot", ("unused",))
STATES = ("x", "y", "heading", "speed", "turn")


def mini_rhs(t, x, u, p):
    return (x[3] * cos(x[2]), x[3] * sin(x[2]), x[4], u[0] - p.d_v * x[3], u[1] - p.d_w * x[4])


def mini_measure(x, p):
    return (x[0], x[1], x[2], x[3], x[4])


def mini_outputs(x, u, p):
    return ()


def mini_feedback(m, uh1, uh2, p):
    """The inputs that give speed' = uh1, turn' = uh2 on the plant (drag cancelled)."""
    return (uh1 + p.d_v * m[3], uh2 + p.d_w * m[4])


def mini_physical(u):
    return u


def mini_circle(t, p):
    r, w = p.radius, p.rate
    c, s = cos(w * t), sin(w * t)
    return (r * c, r * s, -r * w * s, r * w * c, -r * w * w * c, -r * w * w * s, r * w ** 3 * s, -r * w ** 3 * c)


def never(t, m, r, cs, p):
    return 1.0


def unchanged(t, m, r, cs, p):
    return cs


@dataclass(frozen=True)
class MiniPlant:
    d_v: float = 0.5
    d_w: float = 0.8
    name: ClassVar[str] = "mini"
    state_names: ClassVar[tuple] = STATES
    input_names: ClassVar[tuple] = ("push", "twist")
    measurement_names: ClassVar[tuple] = STATES
    q_names: ClassVar[tuple] = STATES[:3]
    v_names: ClassVar[tuple] = STATES[3:]
    output_names: ClassVar[tuple] = ()
    hot_rhs = staticmethod(mini_rhs)
    hot_measure = staticmethod(mini_measure)
    hot_outputs = staticmethod(mini_outputs)
    unicycle: ClassVar[bool] = True
    measures_sway: ClassVar[bool] = False
    constraint_output: ClassVar[str] = ""
    is_dae: ClassVar[bool] = False

    def hot_params(self):
        return DragHot(self.d_v, self.d_w)

    def initial_state(self, x0):
        x = np.asarray(x0, dtype=float)
        if x.shape != (5,):
            raise ParameterError("x0 for the mini plant must be 5 numbers")
        return x


@dataclass(frozen=True)
class MiniModel:
    d_v: float = 0.5
    d_w: float = 0.8
    name: ClassVar[str] = "mini"
    input_names: ClassVar[tuple] = ("push", "twist")
    requires: ClassVar[tuple] = STATES
    hot_feedback = staticmethod(mini_feedback)
    hot_physical = staticmethod(mini_physical)

    def hot_params(self):
        return DragHot(self.d_v, self.d_w)


@dataclass(frozen=True)
class MiniCircle:
    radius: float = 3.0
    rate: float = 0.5
    name: ClassVar[str] = "mini circle"
    is_constant: ClassVar[bool] = False
    hot_eval = staticmethod(mini_circle)
    compilable: ClassVar[bool] = True

    def hot_params(self):
        return CircleHot(self.radius, self.rate)


@dataclass(frozen=True)
class MiniTerminal:
    hot_guard = staticmethod(never)
    hot_jump = staticmethod(unchanged)
    requires_constant_reference: ClassVar[bool] = False
    holds_target: ClassVar[bool] = False

    def hot_params(self):
        return NoHot(0.0)


@dataclass(frozen=True)
class MiniRK4:
    """An integrator of our own: fixed-step RK4, 10 steps per output interval, on the loop's Python functions
    (no terminal events: this loop has none)."""

    solves_dae: ClassVar[bool] = False

    def integrate(self, loop, x0, grid, *, divergence_bound, progress, meta):
        fns, a, cs = loop.python_functions(), loop.args, loop.initial_cs()
        f = lambda t, y: np.array(fns.rhs(t, y.tolist(), cs, a))  # noqa: E731
        X = np.empty((grid.size, loop.n_state))
        X[0] = loop.initial_state(x0)
        for k in range(1, grid.size):
            y, t, h = X[k - 1].copy(), grid[k - 1], (grid[k] - grid[k - 1]) / 10
            for _ in range(10):
                k1 = f(t, y)
                k2 = f(t + h / 2, y + h / 2 * k1)
                k3 = f(t + h / 2, y + h / 2 * k2)
                k4 = f(t + h, y + h * k3)
                y, t = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + h
            X[k] = y
        OUT = np.empty((grid.size, len(loop.output_names)))
        row = [0.0] * OUT.shape[1]
        for k in range(grid.size):
            fns.outputs(float(grid[k]), X[k].tolist(), cs, a, row)
            OUT[k] = row
        return loop.result(grid.copy(), X, np.zeros((grid.size, 0)), OUT, status=Status.OK, message="",
                           t_stop=float(grid[-1]), meta=dict(meta or {}, plant=loop.plant.name))


def parts():
    model = MiniModel()
    return MiniPlant(), ProportionalController(model, terminal=MiniTerminal()), MiniCircle()


def test_each_minimal_class_is_its_protocol_and_one_that_lacks_a_member_is_named():
    plant, ctrl, ref = parts()
    for obj, proto in ((plant, Plant), (ctrl.model, VehicleModel), (ctrl, Controller), (ref, Reference),
                       (ctrl.terminal, TerminalPolicy), (MiniRK4(), Integrator)):
        check(obj, proto, proto.__name__.lower())
        assert not any(b.__module__.startswith("nhtrack") for b in type(obj).__mro__[1:])   # structural only
    with pytest.raises(ParameterError) as e:
        check(type("Bare", (), {"name": "bare"})(), Plant, "plant")
    assert "does not implement the plant protocol (missing state_names" in one_line(e)


def test_the_minimal_loop_runs_on_scipy_the_engine_a_batch_and_its_own_integrator():
    plant, ctrl, ref = parts()
    x0 = [0.0, 0.0, 0.0, 0.0, 0.0]
    scipy = simulate(plant, ctrl, ref, x0, 20.0, dt_out=0.1, integrator=ScipyIntegrator(rtol=1e-11, atol=1e-13))
    engine = simulate(plant, ctrl, ref, x0, 20.0, dt_out=0.1, integrator=EngineOptions(rtol=1e-11, atol=1e-13))
    own = simulate(plant, ctrl, ref, x0, 20.0, dt_out=0.1, integrator=MiniRK4())
    assert scipy.ok and engine.ok and own.ok and engine.meta["engine"].startswith("numba")
    assert np.abs(engine.x - scipy.x).max() < 1e-8
    assert np.abs(own.x - scipy.x).max() < 1e-6                 # RK4 at h = 0.01 s
    assert np.abs(own.ubar - scipy.ubar).max() < 1e-5
    e1 = np.hypot(*scipy.e1.T)
    assert e1[0] == 3.0 and e1[-1] < 0.05 * e1[0]               # the law tracks the circle
    assert scipy.state_names == (*STATES, "xc1") and list(scipy.columns())[:6] == ["t", *STATES]   # + the law's state
    loop = compose(plant, ctrl, ref)
    batch = simulate_batch(loop, np.array([x0, [1.0, -1.0, 2.0, 0.0, 0.0]]), 20.0, dt_out=0.1,
                           options=EngineOptions(rtol=1e-11, atol=1e-13))
    assert np.array_equal(batch.X[0], engine.x) and bool(batch.ok.all())
