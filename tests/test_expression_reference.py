"""References as formulas (``ExpressionReference``, ``--reference-expr``): exact derivatives on every path.

The formula ``X = a cos(w t) + t/10``, ``Y = a sin(w t) cos(t/3)`` is checked against the same
reference written by hand with hand-derived derivatives (a :class:`NumbaReference`): its values to
1e-12, and the closed loop on the SciPy path to 1e-12, on the compiled engine (single runs and a
batch whose runs vary ``a``) and on the DAE path to 1e-8.
"""
from __future__ import annotations

import math
from math import cos, sin

import numpy as np
import pytest

from nhtrack import (CallableReference, DAEPlant, EngineOptions, ExpressionReference, GeometricController,
                     NumbaReference, ReducedPlant, TerminalHold, compose, differentiate, simulate, simulate_batch)
from nhtrack.app.cli import main
from nhtrack.backend import rebind
from nhtrack.errors import InvalidReferenceError, ParameterError
from nhtrack.registry import REFERENCES

PARAMS = {"a": 5.0, "w": 0.8}
X0 = [1.0, -1.0, 0.3, 0.0, 0.0]


def by_hand(t, p):
    """X = a cos(wt) + t/10, Y = a sin(wt) cos(t/3), three derivatives each, derived by hand."""
    a, w = p.a, p.w
    S, C, s, c = sin(w * t), cos(w * t), sin(t / 3.0), cos(t / 3.0)
    return (a * C + 0.1 * t, a * S * c,
            -a * w * S + 0.1, a * (w * C * c - S * s / 3.0),
            -a * w * w * C, a * (-(w * w + 1.0 / 9.0) * S * c - 2.0 * w / 3.0 * C * s),
            a * w ** 3 * S, a * (-(w ** 3 + w / 3.0) * C * c + (w * w + 1.0 / 27.0) * S * s))


@pytest.fixture(scope="module")
def pair():
    return (ExpressionReference("a*cos(w*t) + t/10", "a*sin(w*t)*cos(t/3)", PARAMS),
            NumbaReference(by_hand, PARAMS))


def test_the_exact_derivatives_equal_the_hand_derived_ones(pair):
    expr, hand = pair
    for t in np.linspace(0.0, 40.0, 401):
        np.testing.assert_allclose(expr.evaluate(t), hand.evaluate(t), rtol=0, atol=1e-12)


def test_scipy_path_equals_the_hand_written_reference(pair):
    expr, hand = pair
    a = simulate(ReducedPlant(), GeometricController(), expr, X0, 20.0, dt_out=0.05)
    b = simulate(ReducedPlant(), GeometricController(), hand, X0, 20.0, dt_out=0.05)
    assert a.ok and b.ok and a.e1_norm[-1] < 1e-6
    # the references agree to 1e-12 (above); 20 s of closed loop amplify the rounding of the two forms of the
    # derivatives: 3e-13 with SymPy 1.13, 1.4e-11 with SymPy 1.14 and NumPy 2.4 (states of size 5)
    assert np.max(np.abs(a.x - b.x)) <= 1e-10


@pytest.mark.slow        # two loops of their own (35-40 s cold): with -m slow; the formula equals the hand-written
                         # circle on SciPy by default, and the README's --reference-expr block runs on the engine
def test_engine_single_and_batch_equal_the_hand_written_reference(pair):
    """Single runs to 1e-8 against the hand reference; a batch varying ``a`` per run is bitwise its single runs."""
    expr, hand = pair
    eng = EngineOptions()
    a = simulate(ReducedPlant(), GeometricController(), expr, X0, 20.0, dt_out=0.05, integrator=eng)
    b = simulate(ReducedPlant(), GeometricController(), hand, X0, 20.0, dt_out=0.05, integrator=eng)
    assert a.ok and np.max(np.abs(a.x - b.x)) <= 1e-8
    loop = compose(ReducedPlant(), GeometricController(), expr)
    refs = [expr.with_params(a=v) for v in (3.0, 4.0, 6.0)]
    batch = simulate_batch(loop, np.tile(X0, (3, 1)), 20.0, dt_out=0.05,
                           args=[loop.args_for(reference=r) for r in refs], options=eng)
    for i, r in enumerate(refs):
        one = simulate(ReducedPlant(), GeometricController(), r, X0, 20.0, dt_out=0.05, integrator=eng)
        assert np.array_equal(batch.run(i).x, one.x)
    assert not np.array_equal(batch.run(0).x, batch.run(2).x)         # the parameter reached the runs


def test_dae_path_equals_the_hand_written_reference(pair):
    pytest.importorskip("casadi")
    expr, hand = pair
    a = simulate(DAEPlant(), GeometricController(), expr, X0, 8.0, dt_out=0.05)
    b = simulate(DAEPlant(), GeometricController(), hand, X0, 8.0, dt_out=0.05)
    assert a.ok and b.ok
    assert np.max(np.abs(a.x - b.x)) <= 1e-8


def test_every_function_is_the_same_on_math_numpy_and_casadi():
    """asin .. sqrt in one formula: the generated code rebound to NumPy and CasADi gives math's values."""
    ca = pytest.importorskip("casadi")
    ref = ExpressionReference("asin(t/50) + acos(t/60) + atan(t) + sinh(t/9) + cosh(t/8) + tanh(t) + tan(t/40)",
                              "exp(-t/5) + log(t + 2) + sqrt(t + 1) + atan2(t, 3) + e + pi")
    ts = np.linspace(0.0, 20.0, 41)
    want = np.array([ref.evaluate(t) for t in ts])
    got_np = np.array(rebind(ref.hot_eval, "numpy")(ts, ref.hot_params())).T
    tsym = ca.SX.sym("t")
    f = ca.Function("f", [tsym], [ca.vertcat(*rebind(ref.hot_eval, "casadi")(tsym, ref.hot_params()))])
    got_ca = np.array([np.array(f(t)).ravel() for t in ts])
    np.testing.assert_allclose(got_np, want, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(got_ca, want, rtol=1e-13, atol=1e-13)
    assert want[0, 2] == pytest.approx(1 / 50 - 1 / 60 + 1 + 1 / 9 + 1 + 1 / 40, abs=1e-15)   # X'(0)


@pytest.mark.parametrize("text, says", [
    ("4*sin(t/2)", "two formulas separated by ';'"),
    ("t; t; t", "two formulas separated by ';'"),
    ("sin(t; t", "does not parse"),
    ("__import__('os').system('ls'); t", "unknown function"),
    ("os.sep; t", "'os.sep' (an attribute) is not allowed"),
    ("t.real; t", "is not allowed"),
    ("[t][0]; t", "is not allowed"),
    ("'t'; t", "is not allowed"),
    ("lambda: 0; t", "is not allowed"),
    ("t if t else 1; t", "is not allowed"),
    ("foo(t); t", "unknown function 'foo'"),
    ("sin(t, 2); t", "sin takes 1 argument"),
    ("sin(x=t); t", "sin takes no keyword argument"),
    ("sin; t", "sin is a function"),
    ("b*t; t", "unknown name 'b'"),
    ("9**9**9; t", "not a finite real number"),
    ("1e308*10; t", "not a finite real formula"),
    ("log(t); t", "X(t) = 'log(t)': its value is not finite at t = 0"),
    ("t; sqrt(t)", "Y(t) = 'sqrt(t)': its first derivative is not finite at t = 0"),
    ("t; t**2.5", "Y(t) = 't**2.5': its third derivative is not finite at t = 0"),
    ("asin(t + 2); t", "not finite at t = 0"),
    ("t; 1/0", "not a finite real formula"),
    ("(" * 400 + "t" + ")" * 400 + "; t", "reference expression"),
    ("t*" * 1500 + "t; t", "more than 2000"),
    ("sin(" * 21 + "t" + ")" * 21 + "; t", "nests function calls and powers more than 20 deep"),
    ("(" * 21 + "t" + "+1)^0.5" * 21 + "; t", "nests function calls and powers more than 20 deep"),
    ("t; sqrt((t - 1)^2)", "SymPy reads it as 'Abs(t - 1)', which uses Abs"),
    ("t; exp(exp(exp(100)))", "its value is not finite at t = 0"),
    ("t; 1" + "0" * 400, "is not finite as a double"),
    ("t; (t + 2)**100000", "Y(t) = '(t + 2)**100000': its value is not finite at t = 0"),
])
def test_a_bad_formula_is_one_line_naming_it(text, says):
    with pytest.raises(ParameterError) as err:
        ExpressionReference.parse(text)
    msg = str(err.value)
    assert says in msg and "\n" not in msg, msg


@pytest.mark.parametrize("params, says", [
    ({"t": 1.0}, "'t' is taken"), ({"sin": 1.0}, "'sin' is taken"), ({"pi": 3.0}, "'pi' is taken"),
    ({"_a": 1.0}, "must be a name"), ({"lambda": 1.0}, "must be a name"), ({"a b": 1.0}, "must be a name"),
    ({"a": float("nan")}, "ExpressionReference.params.a must be finite"),
    ({"a": "x"}, "ExpressionReference.params.a must be a real number"),
    ({"a": 1.0, "b": 2.0}, "parameter(s) b not used"),
])
def test_bad_parameters_are_named(params, says):
    with pytest.raises(ParameterError, match=None) as err:
        ExpressionReference("a*t", "t", params)
    assert says in str(err.value), err.value


def test_the_power_the_constants_and_a_point():
    ref = ExpressionReference("a*t^2 + pi", "e", {"a": 2.0})
    assert ref.evaluate(3.0)[:3] == pytest.approx((18.0 + math.pi, math.e, 12.0), abs=1e-14)
    assert not ref.is_constant
    point = ExpressionReference("c + 1", "-5", {"c": 4.0})
    assert point.is_constant and point.evaluate(7.0) == (5.0, -5.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    res = simulate(ReducedPlant(), GeometricController(terminal=TerminalHold(tol=1e-2)), point, [0] * 5, 12.0)
    assert res.ok and res.mode[-1] == 1                                   # the terminal hold takes a formula point


def test_equal_formulas_are_equal_and_a_batch_row_must_keep_the_formula(pair):
    expr, _ = pair
    assert expr == ExpressionReference("a*cos(w*t) + t/10", "a*sin(w*t)*cos(t/3)", dict(reversed(PARAMS.items())))
    assert hash(expr) == hash(expr.with_params())
    with pytest.raises(ParameterError, match="has no parameter"):
        expr.with_params(b=1.0)
    loop = compose(ReducedPlant(), GeometricController(), expr)
    other = ExpressionReference("a*cos(w*t)", "a*sin(w*t)", PARAMS)          # same parameters, other formula
    with pytest.raises(ParameterError, match="same kind"):
        loop.args_for(reference=other)


def test_a_callable_of_y_only_is_differentiated_symbolically():
    import numpy
    ref = differentiate(lambda t: (4 * numpy.sin(t / 2), 3 * math.cos(t) + t ** 2))
    assert (ref.x, ref.y) == ("4*sin(t/2)", "t**2 + 3*cos(t)")
    same = ExpressionReference("4*sin(t/2)", "3*cos(t) + t^2")
    for t in (0.0, 0.7, 3.1):
        assert ref.evaluate(t) == same.evaluate(t)
    res = simulate(ReducedPlant(), GeometricController(), ref, X0, 5.0, integrator=EngineOptions(method="rk4", h=0.01))
    assert res.ok                                                         # a traced callable compiles


def test_a_callable_that_cannot_be_traced_says_how():
    def branchy(t):
        return (t if t > 0 else -t, 0.0)
    with pytest.raises(ParameterError, match="cannot be differentiated symbolically.*ExpressionReference"):
        differentiate(branchy)
    with pytest.raises(ParameterError, match="must give two numbers"):
        differentiate(lambda t: (t, t, t))
    with pytest.raises(ParameterError, match=r"traced to \('Abs\(t\)', 't'\), which nhtrack cannot differentiate"):
        differentiate(lambda t: (abs(t), t))
    with pytest.raises(ParameterError, match="gives four values.*without --differentiate"):
        differentiate(lambda t: (t, 0.0, 1.0, 0.0))
    with pytest.raises(InvalidReferenceError, match=r"gives only y.*differentiate"):
        CallableReference(lambda t: (t, 0.0)).evaluate(0.0)


@pytest.mark.slow                           # compiles a loop of its own (20-50 s cold): with -m slow
def test_the_registry_and_a_study_table_build_it(tmp_path):
    ref = REFERENCES.create("expr", expr=["a*cos(w*t) + t/10", "a*sin(w*t)*cos(t/3)"], params=PARAMS)
    assert ref == REFERENCES.create("expr", expr="a*cos(w*t) + t/10; a*sin(w*t)*cos(t/3)", params=PARAMS)
    with pytest.raises(ParameterError, match="two formulas"):
        REFERENCES.create("expr", expr=["t"])
    pytest.importorskip("pyarrow")
    from nhtrack.studies.runner import run_study
    from nhtrack.studies.spec import StudySpec

    def spec(reference):
        return StudySpec.from_mapping({"study": {"name": "f", "design": "grid", "t_final": 12.0, "dt_out": 0.1,
                                                 "t_transient": 6.0},
                                       "scenario": {"reference": reference},
                                       "vary": {"x0.q1": {"range": [-1.0, 1.0], "n": 3}}})
    a = run_study(spec({"expr": ["r*cos(t)", "r*sin(t)"], "params": {"r": 5.0}}), tmp_path / "a.parquet",
                  progress=False)
    b = run_study(spec("circle"), tmp_path / "b.parquet", progress=False)
    for col in ("rms_e1", "final_e1", "control_energy"):
        np.testing.assert_allclose(a[col], b[col], rtol=1e-8, atol=1e-12)


def test_cli_formula_runs_and_bad_input_is_one_line(tmp_path, capsys):
    out = tmp_path / "r.csv"
    assert main(["simulate", "--reference-expr", "a*sin(t/2); 3*sin(t)", "--reference-param", "a=4",
                 "--t-final", "4", "--out", str(out), "--no-progress"]) == 0
    rows = np.genfromtxt(out, delimiter=",", names=True)
    ref = ExpressionReference("4*sin(t/2)", "3*sin(t)")
    yr = np.array([ref.evaluate(t)[:2] for t in rows["t"]])
    assert np.max(np.abs(rows["q1"] - rows["e1x"] - yr[:, 0])) < 1e-12
    capsys.readouterr()
    for argv, says in [
        (["--reference-expr", "a*t; t"], "unknown name 'a'"),
        (["--reference-expr", "t; t", "--reference-param", "a"], "must be NAME=VALUE"),
        (["--reference-expr", "t; t", "--reference-param", "a=x"], "'x' is not a number"),
        (["--reference-expr", "t; t", "--reference-param", "a=inf"], "must be finite"),
        (["--reference-expr", "a*t; t", "--reference-param", "a=1", "--reference-param", "a=2"], "given twice"),
        (["--scenario", "circle", "--reference-param", "a=1"], "give --reference-expr too"),
        (["--scenario", "circle", "--reference-expr", "t; t"], "not allowed with argument"),
        (["--scenario", "circle", "--differentiate"], "give --reference MODULE:CALLABLE"),
        (["--scenario", "circle", "--integrator", "idas"], "give --plant dae"),
        (["--scenario", "circle", "--plant", "dae", "--integrator", "scipy"], "runs on IDAS"),
    ]:
        rc = main(["simulate", *argv, "--out", str(tmp_path / "bad.csv"), "--no-progress"])
        err = capsys.readouterr().err
        assert rc == 2 and says in err and err.count("\n") == 1, (argv, err)
    assert not (tmp_path / "bad.csv").exists()


def test_cli_differentiates_a_callable_on_request(tmp_path, capsys, monkeypatch):
    (tmp_path / "position_only.py").write_text("import numpy as np\n\ndef path(t):\n    return 4 * np.sin(t / 2), 3 * np.sin(t)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    rc = main(["simulate", "--reference", "position_only:path", "--t-final", "2", "--out", str(tmp_path / "a.csv"),
               "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2 and "gives only y" in err and "--differentiate" in err and err.count("\n") == 1, err
    assert main(["simulate", "--reference", "position_only:path", "--differentiate", "--t-final", "2",
                 "--out", str(tmp_path / "a.csv"), "--no-progress"]) == 0
    assert main(["simulate", "--reference-expr", "4*sin(t/2); 3*sin(t)", "--t-final", "2",
                 "--out", str(tmp_path / "b.csv"), "--no-progress"]) == 0
    assert (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text()


@pytest.mark.slow                           # compiles a batch loop of its own (25-45 s cold): with -m slow
def test_a_study_varies_a_formula_parameter_per_run(tmp_path):
    """``"reference.a"`` in [vary]: each run's record carries its a, and its start heading (x0.theta0) is
    taken from its own reference; the study's runs equal single engine runs of ``with_params(a=...)``."""
    pytest.importorskip("pyarrow")
    from nhtrack.studies.runner import run_study
    from nhtrack.studies.spec import StudySpec, run_inputs
    spec = StudySpec.from_mapping({
        "study": {"name": "fa", "design": "grid", "t_final": 10.0, "dt_out": 0.05, "t_transient": 5.0},
        "scenario": {"reference": {"expr": ["a*cos(t/2)", "a*sin(t)"], "params": {"a": 4.0}}},
        "base": {"x0": [1.0, -1.0, 0.0, 0.0, 0.0]},
        "vary": {"reference.a": {"values": [3.0, 5.0]}, "x0.theta0": {"values": [0.2]}}})
    inputs = run_inputs(spec, 0, 2)
    assert inputs["args"]["reference"]["a"].tolist() == [3.0, 5.0]
    res = run_study(spec, tmp_path / "fa.parquet", progress=False)
    for i, a in enumerate((3.0, 5.0)):
        ref = spec.reference.with_params(a=a)
        y1, y2, d1, d2 = ref.evaluate(0.0)[:4]
        q3 = math.atan2(d2 - (-1.0 - y2), d1 - (1.0 - y1)) + 0.2                # (29)-(31) with k1 = 1
        assert inputs["x0"][i, 2] == pytest.approx(q3, abs=1e-15)
        one = simulate(ReducedPlant(), GeometricController(), ref, [1.0, -1.0, q3, 0.0, 0.0], 10.0, dt_out=0.05,
                       integrator=spec.engine)
        assert res["rms_e1"][i] == pytest.approx(one.metrics(5.0, spec.tol)["rms_e1"], rel=1e-12)
    with pytest.raises(ParameterError, match="not finite at t = 0"):
        StudySpec.from_mapping({"study": {"name": "fb", "design": "grid", "t_final": 5.0},
                                "scenario": {"reference": {"expr": ["log(t + a)", "t"], "params": {"a": 1.0}}},
                                "vary": {"reference.a": {"values": [1.0, -2.0]}}})
