"""Currents that vary in time and space (nhtrack.loop.currents), on every path.

* the engine against SciPy, both at rtol 1e-10 with DOP853, a formula current (6 s) and a current of time and
  position (a FunctionCurrent, 10 s): states within 1e-8 (measured 6.4e-14 and 8.9e-14);
* a batch whose runs differ in the current's parameters: each row bitwise its single run (-m slow: the
  FunctionCurrent's loop compiles apart; the default run has it on SciPy);
* the DAE plant on IDAS against the constrained ODE plant on SciPy, a formula current: 1e-6 (measured 2.0e-9);
* a study that varies a formula current's parameter, and the one-line refusals of bad currents.
"""
from __future__ import annotations

from math import exp, sin

import numpy as np
import pytest

from nhtrack import (CircleReference, ConstrainedPlant, EngineOptions, GeometricController, ReducedPlant,
                     ScipyIntegrator, compose, simulate)
from nhtrack.errors import ParameterError
from nhtrack.loop.currents import ExpressionCurrent, FunctionCurrent
from nhtrack.loop.options import PlantOptions
from nhtrack.solvers.compiled import simulate_batch
from nhtrack.studies import StudySpec, run_study


def jet(t, x, y, p):
    """A cross jet of width w that breathes in time: strongest on the line y = 0."""
    return p.a * sin(p.w * t), p.c * exp(-(y / p.width) ** 2)


JET = FunctionCurrent(jet, {"a": 0.1, "w": 0.3, "c": 0.25, "width": 4.0})


#: the formula current of the engine test and of the study below (one loop, one compile)
FORMULA = ExpressionCurrent("a*sin(w*t)", "c", {"a": 0.1, "w": 0.3, "c": 0.25})
DOP853 = EngineOptions(method="dop853", rtol=1e-10, atol=1e-12)


def test_the_engine_matches_scipy_with_a_current_that_varies():
    args = dict(plant_options=PlantOptions(current=FORMULA), dt_out=0.1)
    x0 = (1.0, -1.0, 0.5, 0.0, 0.0)
    ref = simulate(ReducedPlant(), GeometricController(), CircleReference(), x0, 6.0,
                   integrator=ScipyIntegrator(rtol=1e-10, atol=1e-12), **args)
    eng = simulate(ReducedPlant(), GeometricController(), CircleReference(), x0, 6.0, integrator=DOP853, **args)
    still = simulate(ReducedPlant(), GeometricController(), CircleReference(), x0, 6.0,
                     integrator=ScipyIntegrator(rtol=1e-10, atol=1e-12), dt_out=0.1)
    assert ref.ok and eng.ok
    assert np.max(np.abs(ref.x - eng.x)) < 1e-8
    assert np.max(np.abs(ref.x - still.x)) > 0.1            # the current does act


def test_a_function_of_time_and_position_on_scipy():
    """The FunctionCurrent on the SciPy path (the engine and a batch: the -m slow test below): the jet moves
    the vehicle off its still-water path by more than 0.1 m."""
    x0 = (1.0, -1.0, 0.5, 0.0, 0.0)
    scipy = ScipyIntegrator(rtol=1e-10, atol=1e-12)
    jet_run = simulate(ReducedPlant(), GeometricController(), CircleReference(), x0, 10.0, dt_out=0.1,
                       plant_options=PlantOptions(current=JET), integrator=scipy)
    still = simulate(ReducedPlant(), GeometricController(), CircleReference(), x0, 10.0, dt_out=0.1, integrator=scipy)
    assert jet_run.ok and np.max(np.abs(jet_run.x - still.x)) > 0.1
    assert JET.evaluate(2.0, 0.0, 0.0) == pytest.approx((0.1 * np.sin(0.6), 0.25), rel=1e-15)


@pytest.mark.slow                                # compiles a loop of its own (20 s cold): with -m slow
def test_a_batch_varies_the_current_and_each_row_is_its_single_run():
    loop = compose(ReducedPlant(), GeometricController(), CircleReference(), PlantOptions(current=JET))
    currents = [JET.with_params(c=c) for c in (0.0, 0.25, -0.4)]
    rows = [loop.args_for(options=PlantOptions(current=cur)) for cur in currents]
    x0 = np.tile([1.0, -1.0, 0.5, 0.0, 0.0], (3, 1))
    opts = EngineOptions(method="dop853", rtol=1e-10, atol=1e-12)
    b = simulate_batch(loop, x0, 10.0, args=loop.records(rows), dt_out=0.1, options=opts)
    for i, cur in enumerate(currents):
        one = simulate(ReducedPlant(), GeometricController(), CircleReference(), x0[i], 10.0, dt_out=0.1,
                       plant_options=PlantOptions(current=cur), integrator=opts)
        assert np.array_equal(one.x, b.X[i])
    ref = simulate(ReducedPlant(), GeometricController(), CircleReference(), x0[1], 10.0, dt_out=0.1,
                   plant_options=PlantOptions(current=currents[1]), integrator=ScipyIntegrator(rtol=1e-10, atol=1e-12))
    assert np.max(np.abs(ref.x - b.X[1])) < 1e-8             # the function of t and position, compiled
    assert np.max(np.abs(b.X[0] - b.X[2])) > 0.1
    with pytest.raises(ParameterError, match="same kind of plant, controller, reference and current"):
        loop.args_for(options=PlantOptions(current=(0.1, 0.0)))


def test_the_dae_plant_takes_a_formula_current():
    pytest.importorskip("casadi")
    from nhtrack import DAEPlant, IdasIntegrator
    cur = ExpressionCurrent.parse("0.2*sin(w*t); -0.1 + 0.05*cos(w*t)", {"w": 0.5})
    opts = PlantOptions(current=cur)
    x0 = (0.0, 0.0, 0.0, 0.0, 0.0)
    dae = simulate(DAEPlant(), GeometricController(), CircleReference(), x0, 3.0, dt_out=0.05, plant_options=opts,
                   integrator=IdasIntegrator(rtol=1e-10, atol=1e-12))
    ode = simulate(ConstrainedPlant(), GeometricController(), CircleReference(), x0, 3.0, dt_out=0.05,
                   plant_options=opts, integrator=ScipyIntegrator(rtol=1e-11, atol=1e-13))
    assert dae.ok and ode.ok
    assert np.max(np.abs(dae.q - ode.q)) < 1e-6
    with pytest.raises(ParameterError, match="cannot trace FunctionCurrent 'jet'; give it as formulas"):
        simulate(DAEPlant(), GeometricController(), CircleReference(), x0, 1.0, plant_options=PlantOptions(current=JET),
                 integrator=IdasIntegrator())
    with pytest.raises(ParameterError, match="limits, lag, noise"):
        simulate(DAEPlant(), GeometricController(), CircleReference(), x0, 1.0,
                 plant_options=PlantOptions(current=cur, u_max=50.0), integrator=IdasIntegrator())


STUDY = """
[study]
name = "formula_current"
design = "grid"
t_final = 6.0
dt_out = 0.1
t_transient = 3.0
[scenario]
reference = "circle"
plant = "reduced"
[engine]
method = "dop853"
rtol = 1e-10
atol = 1e-12
[base]
x0 = [1.0, -1.0, 0.5, 0.0, 0.0]
options = { current = { expr = ["a*sin(w*t)", "c"], params = { a = 0.1, w = 0.3, c = 0.25 } } }
[vary]
"current.c" = { values = [0.0, 0.25] }
"""


def test_a_study_varies_a_formula_current(tmp_path):
    import tomllib
    spec = StudySpec.from_mapping(tomllib.loads(STUDY))
    df = run_study(spec, tmp_path / "s.parquet").table
    assert list(df["current.c"]) == [0.0, 0.25]
    for c, rms in zip((0.0, 0.25), df["rms_e1"]):
        one = simulate(ReducedPlant(), GeometricController(), CircleReference(), (1.0, -1.0, 0.5, 0.0, 0.0), 6.0,
                       dt_out=0.1, plant_options=PlantOptions(current=FORMULA.with_params(c=c)), integrator=DOP853)
        e = np.hypot(*one.e1.T)[one.t >= 3.0]
        assert rms == pytest.approx(np.sqrt(np.mean(e ** 2)), rel=1e-9)
    with pytest.raises(ParameterError, match="unknown field 'k'"):
        StudySpec.from_mapping(tomllib.loads(STUDY.replace('"current.c"', '"current.k"')))
    with pytest.raises(ParameterError, match=r"options.current.expr.*two formulas"):
        StudySpec.from_mapping(tomllib.loads(STUDY.replace('expr = ["a*sin(w*t)", "c"]', 'expr = "a"')))
    with pytest.raises(ParameterError, match=r"no formula current with parameters; give one in \[base\] options"):
        StudySpec.from_mapping(tomllib.loads(STUDY.replace("options = { current", "# options = { current")))
    with pytest.raises(ParameterError, match=r"unknown name 'k'.*\[base\] options.current.params k=VALUE"):
        StudySpec.from_mapping(tomllib.loads(STUDY.replace('"c"]', '"k"]')))
    with pytest.raises(ParameterError, match=r"terminal_speed.*give terminal_tol > 0 too"):
        StudySpec.from_mapping(tomllib.loads(STUDY.replace('plant = "reduced"', 'plant = "reduced"\nterminal_speed = 0.05')))


@pytest.mark.parametrize("make, match", [
    (lambda: ExpressionCurrent.parse("log(t); 0"), r"no finite value at t = 0"),
    (lambda: ExpressionCurrent.parse("1/t; 0"), r"not finite at t = 0|no finite value"),
    (lambda: ExpressionCurrent.parse("sqrt(t); 0"), r"CX\(t\) = 'sqrt\(t\)': its rate is not finite at t = 0"),
    (lambda: ExpressionCurrent.parse("sqrt(t**2); 0"), r"uses Abs: not smooth"),
    (lambda: ExpressionCurrent.parse("0.1"), r"two formulas separated by ';'"),
    (lambda: ExpressionCurrent.parse("0.1*sin(w*t); 0"), r"unknown name 'w'.*--current-param w=VALUE"),
    (lambda: ExpressionCurrent.parse("0.1; 0", {"w": 1.0}), r"current parameter\(s\) w not used"),
    (lambda: ExpressionCurrent.parse("0.1; 0", {"w": float("nan")}), r"ExpressionCurrent.params.w must be finite"),
    (lambda: ExpressionCurrent.parse("__import__('os'); 0"), r"current expression .*unknown function '__import__'"),
    (lambda: FunctionCurrent(lambda t, p: (0.0, 0.0)), r"must take \(t, x, y, p\)"),
    (lambda: FunctionCurrent(lambda t, x, y, p: (0.0, 0.0, 1.0)), r"must return two numbers"),
    (lambda: FunctionCurrent(lambda t, x, y, p: (float("inf"), 0.0)), r"is not finite at t = 0"),
    (lambda: PlantOptions(current=(0.1,)), r"PlantOptions.current must be two finite numbers"),
    (lambda: PlantOptions(current=CircleReference()), r"CircleReference is not a current: its hot_eval must be"),
    (lambda: FunctionCurrent(jet, "abc"), r"params must be a mapping"),
    (lambda: FunctionCurrent(jet, {"class": 1.0}), r"current parameter 'class' must be a name"),
    (lambda: FunctionCurrent(lambda t, x, y, p: (undefined_name, 0.0)), r"fails at t = 0.*NameError"),  # noqa: F821
    (lambda: ExpressionCurrent.parse("0.1*sin(a*t); 0", {"a": 1.0}).with_params(a=1e6), r"its rate is 1e\+05"),
    (lambda: PlantOptions(current=object()), r"PlantOptions.current must be two finite numbers"),
])
def test_a_bad_current_is_refused_in_one_line(make, match):
    with pytest.raises(ParameterError, match=match) as info:
        make()
    assert "\n" not in str(info.value)


def test_a_formula_current_has_its_rate_bound():
    cur = ExpressionCurrent.parse("0.2 + 0.1*sin(0.1*t); 0.1*cos(0.1*t)")
    assert cur.max_rate == pytest.approx(0.01, rel=1e-9)
    assert cur.evaluate(0.0) == (0.2, 0.1)
