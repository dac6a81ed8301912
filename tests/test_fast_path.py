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
    assert got.status == Status.OK and got.t.size == grid.size and got.outputs_pending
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
