"""The single run's fast path: lazy outputs (bitwise the eager ones), the Runner, a batch's starts at once."""
import pickle

import numpy as np
import pytest

from nhtrack import (CircleReference, ConstrainedPlant, EngineOptions, Gains, GeometricController, PointReference,
                     ReducedPlant, Runner, TerminalHold, compose, simulate, simulate_batch, simulate_fast)
from nhtrack.errors import ParameterError
from nhtrack.solvers.compiled import _initial_states, run_compiled
from nhtrack.solvers.grid import output_grid
from nhtrack.status import Status

CASES = [
    (ReducedPlant(), GeometricController(), CircleReference(), [0.0] * 5, 10.0),
    (ConstrainedPlant(), GeometricController(), CircleReference(radius=3.0), [1.0, -1.0, 2.0, 0.0, 0.0], 8.0),
    (ReducedPlant(), GeometricController(terminal=TerminalHold(0.05)), PointReference((3.0, -2.0)), [0.0] * 5,
     15.0),
]


def _same(a, b) -> None:
    assert a.status == b.status and a.t_stop == b.t_stop and a.n_rhs == b.n_rhs
    assert np.array_equal(a.t, b.t) and np.array_equal(a.x, b.x)
    assert sorted(a.signals) == sorted(b.signals)
    for k in b.signals:
        assert np.array_equal(a.signals[k], b.signals[k]), k


@pytest.mark.parametrize("case", range(len(CASES)))
def test_lazy_outputs_are_the_eager_ones_bitwise(case):
    plant, ctrl, ref, x0, T = CASES[case]
    lazy = simulate_fast(plant, ctrl, ref, x0, T, dt_out=0.05)
    eager = simulate(plant, ctrl, ref, x0, T, dt_out=0.05, integrator=EngineOptions())
    assert lazy.outputs_pending and not eager.outputs_pending
    assert lazy.x.shape == eager.x.shape and lazy.outputs_pending        # the states do not compute them
    _same(lazy, eager)
    assert not lazy.outputs_pending


def test_a_runner_is_simulate_fast_bitwise_and_takes_a_row_of_parameters():
    loop = compose(ReducedPlant(), GeometricController(), CircleReference())
    run = Runner(loop, 12.0, dt_out=0.1, options=EngineOptions("tsit5", rtol=1e-7, atol=1e-9))
    for h in (0.0, 1.0, -2.5):
        _same(run([0, 0, h, 0, 0]), simulate_fast(ReducedPlant(), GeometricController(), CircleReference(),
                                                  [0, 0, h, 0, 0], 12.0, dt_out=0.1,
                                                  options=EngineOptions("tsit5", rtol=1e-7, atol=1e-9)))
    stiff = GeometricController(Gains(k1=1.0, k2=9.0, k3=25.0, k4=10.0))
    a = run([0.0] * 5, args=loop.args_for(controller=stiff))
    b = simulate_fast(ReducedPlant(), stiff, CircleReference(), [0.0] * 5, 12.0, dt_out=0.1,
                      options=EngineOptions("tsit5", rtol=1e-7, atol=1e-9))
    _same(a, b)


@pytest.mark.parametrize("make, says", [
    (lambda loop: Runner("loop", 1.0), "needs a ClosedLoop"),
    (lambda loop: Runner(loop), "needs t_final"),
    (lambda loop: Runner(loop, 1.0, options="dp5"), "must be EngineOptions"),
    (lambda loop: Runner(loop, -1.0), "t_final"),
])
def test_a_runner_refuses_bad_input_in_one_line(make, says):
    loop = compose(ReducedPlant(), GeometricController(), CircleReference())
    with pytest.raises(ParameterError) as e:
        make(loop)
    assert says in str(e.value) and "\n" not in str(e.value)


def test_lazy_outputs_that_are_not_finite_cut_the_result_as_the_eager_scan_does():
    """A law singular exactly at an output sample: the rows computed late carry a NaN at sample 7."""
    loop = compose(ReducedPlant(), GeometricController(), CircleReference())
    grid = output_grid(2.0, 0.1)
    eager = run_compiled(loop, [0.0] * 5, grid)
    rows = eager.signals.rows().copy()
    rows[7, loop.output_names.index("uhat2")] = np.nan
    common = dict(status=Status.OK, message="", t_stop=2.0, n_steps=eager.n_steps, n_rhs=eager.n_rhs)
    want = loop.result(eager.t, eager.x, np.zeros((grid.size, 2)), rows, **common)
    got = loop.result(eager.t, eager.x, np.zeros((grid.size, 2)), None, fill=lambda: rows, **common)
    assert got.x.shape[0] == grid.size and got.outputs_pending
    assert got.signals["uhat"].shape == (7, 2)                         # the first read: computed, cut
    assert got.status == want.status == Status.SINGULAR and got.message == want.message
    assert got.t.size == want.t.size == 7 and got.x.shape[0] == 7 and got.t_stop == want.t_stop
    _same(got, want)


def test_a_lazy_result_pickles_with_its_outputs():
    res = simulate_fast(ReducedPlant(), GeometricController(), CircleReference(), [0.0] * 5, 3.0)
    back = pickle.loads(pickle.dumps(res))
    assert not back.outputs_pending
    _same(back, simulate(ReducedPlant(), GeometricController(), CircleReference(), [0.0] * 5, 3.0,
                         integrator=EngineOptions()))


@pytest.mark.parametrize("plant, ncol", [(ReducedPlant(), 5), (ConstrainedPlant(), 5), (ConstrainedPlant(), 6)])
def test_a_batchs_starts_are_built_at_once_and_equal_the_rows(plant, ncol):
    loop = compose(plant, GeometricController(), CircleReference())
    X0 = np.random.default_rng(3).normal(size=(50, ncol))
    assert np.array_equal(_initial_states(loop, X0), np.array([loop.initial_state(r) for r in X0]))


def test_a_batchs_starts_from_the_measurement_go_row_by_row():
    from nhtrack.control.eso import ESOController
    loop = compose(ConstrainedPlant(), ESOController(), CircleReference())
    X0 = np.random.default_rng(4).normal(size=(6, 6))
    assert np.array_equal(_initial_states(loop, X0), np.array([loop.initial_state(r) for r in X0]))


@pytest.mark.parametrize("X0, says", [(np.zeros((3, 4)), "needs 5 numbers per run (got 4)"),
                                      (np.array([[0.0] * 5, [0, 0, np.inf, 0, 0]]), "run 1 must be finite")])
def test_a_batchs_bad_start_is_named_by_its_run(X0, says):
    loop = compose(ReducedPlant(), GeometricController(), CircleReference())
    with pytest.raises(ParameterError) as e:
        simulate_batch(loop, X0, 1.0)
    assert says in str(e.value) and "\n" not in str(e.value)


def test_editing_x_before_the_outputs_are_read_does_not_change_them():
    args = (ReducedPlant(), GeometricController(), CircleReference(), [0.0] * 5, 3.0)
    lazy = simulate_fast(*args, dt_out=0.1)
    lazy.x[:, 0] += 1.0
    lazy.x[:, 3] = 100.0
    eager = simulate(*args, dt_out=0.1, integrator=EngineOptions())
    for k in ("e1", "uhat", "q", "theta"):
        assert np.array_equal(lazy.signals[k], eager.signals[k]), k


def _singular_at_sample_7(loop):
    grid = output_grid(2.0, 0.1)
    eager = run_compiled(loop, [0.0] * 5, grid)
    rows = eager.signals.rows().copy()
    rows[7, loop.output_names.index("uhat2")] = np.nan
    common = dict(status=Status.OK, message="", t_stop=2.0, n_steps=eager.n_steps, n_rhs=eager.n_rhs)
    return grid, eager, rows, common


@pytest.mark.parametrize("first_read", ["t", "status", "ok", "message", "metrics", "pickle"])
def test_a_lazy_result_is_cut_before_anything_a_cut_changes_is_read(first_read):
    loop = compose(ReducedPlant(), GeometricController(), CircleReference())
    grid, eager, rows, common = _singular_at_sample_7(loop)
    got = loop.result(eager.t, eager.x, np.zeros((grid.size, 2)), None, fill=lambda: rows, **common)
    assert got.x.shape[0] == grid.size and got.outputs_pending         # x does not wait
    if first_read == "metrics":
        got.metrics()
    elif first_read == "pickle":
        got = pickle.loads(pickle.dumps(got))
    else:
        getattr(got, first_read)
    assert not got.outputs_pending
    assert got.status == Status.SINGULAR and not got.ok and got.t.size == 7 and got.x.shape[0] == 7
    assert all(v.shape[0] == 7 for v in got.signals.values())


def test_editing_a_batchs_t_does_not_reach_the_cached_grid():
    loop = compose(ReducedPlant(), GeometricController(), CircleReference())
    b = simulate_batch(loop, np.zeros((2, 5)), 2.0, dt_out=0.5)
    b.t[:] = b.t * 2
    r = simulate_fast(ReducedPlant(), GeometricController(), CircleReference(), [0.0] * 5, 2.0, dt_out=0.5)
    assert r.t.tolist() == [0.0, 0.5, 1.0, 1.5, 2.0]


def test_a_runner_copies_its_grid():
    loop = compose(ReducedPlant(), GeometricController(), CircleReference())
    t_eval = np.linspace(0.0, 2.0, 5)
    run = Runner(loop, t_eval=t_eval)
    t_eval[:] = t_eval[::-1]
    assert run([0.0] * 5).t.tolist() == [0.0, 0.5, 1.0, 1.5, 2.0]


@pytest.mark.parametrize("args, says", [
    (3, "args must be a row of loop.args_for"),
    ({"a": 1}, "args must be a row of loop.args_for"),
    ("x", "args must be a row of loop.args_for"),
    ("records2", "args must be a row of loop.args_for"),
    ("point", "args must be a row of loop.args_for"),
    ("limits", "asks for limits, which the loop is not built with"),
])
def test_a_runner_refuses_args_that_are_not_a_row_of_its_loop(args, says):
    from nhtrack import PlantOptions
    loop = compose(ReducedPlant(), GeometricController(), CircleReference())
    named = {"records2": lambda: loop.records(n=2),
             "point": lambda: compose(ReducedPlant(), GeometricController(), PointReference((1.0, 1.0))).args_for(),
             "limits": lambda: compose(ReducedPlant(), GeometricController(), CircleReference(),
                                       PlantOptions(u_max=1.0)).args_for()}
    if isinstance(args, str) and args in named:
        args = named[args]()
    with pytest.raises(ParameterError) as e:
        Runner(loop, 1.0)([0.0] * 5, args=args)
    assert says in str(e.value) and "\n" not in str(e.value)


def test_a_runner_takes_a_one_row_record_array_as_its_row():
    loop = compose(ReducedPlant(), GeometricController(), CircleReference())
    A = loop.records(n=1)
    A["controller"]["gains"]["k3"] = 30.0
    run = Runner(loop, 2.0)
    row = loop.args_for(controller=GeometricController(Gains(k1=1.0, k2=5.0, k3=30.0, k4=10.0)))
    _same(run([0.0] * 5, args=A), run([0.0] * 5, args=row))


@pytest.mark.parametrize("call", ["simulate_fast", "simulate_batch"])
def test_options_of_the_wrong_type_are_named(call):
    loop = compose(ReducedPlant(), GeometricController(), CircleReference())
    with pytest.raises(ParameterError) as e:
        if call == "simulate_fast":
            simulate_fast(ReducedPlant(), GeometricController(), CircleReference(), [0.0] * 5, 1.0, options="dp5")
        else:
            simulate_batch(loop, np.zeros((2, 5)), 1.0, options="vern7")
    assert "options must be EngineOptions(...)" in str(e.value) and "\n" not in str(e.value)


def test_a_batchs_args_list_names_the_row_that_is_not_one():
    loop = compose(ReducedPlant(), GeometricController(), CircleReference())
    with pytest.raises(ParameterError, match=r"args\[1\] must be a row of loop.args_for"):
        simulate_batch(loop, np.zeros((2, 5)), 1.0, args=[loop.args_for(), "x"])


@pytest.mark.parametrize("x0", [["0"] * 5, [True] * 5, [1j] * 5, [None] * 5])
def test_a_start_must_be_real_numbers(x0):
    loop = compose(ReducedPlant(), GeometricController(), CircleReference())
    for call in (lambda: simulate_fast(ReducedPlant(), GeometricController(), CircleReference(), x0, 1.0),
                 lambda: simulate_batch(loop, [x0, x0], 1.0), lambda: Runner(loop, 1.0)(x0)):
        with pytest.raises(ParameterError) as e:
            call()
        assert "must be real numbers" in str(e.value) and "\n" not in str(e.value)
