"""Per-run metrics: the engine's kernel, its Python twin :meth:`SimResult.metrics`, and the integrals
IAE, ISE, ITAE, control energy and total variation of the command (issue 12, item 2)."""
import math

import numpy as np
import pytest

from nhtrack import (CircleReference, EngineOptions, GeometricController, ParameterError, PlantOptions,
                     PointReference, ReducedPlant, SimResult, TerminalHold, compose, simulate, simulate_batch)
from nhtrack.solvers.engine import METRIC_COLUMNS
from nhtrack.studies.spec import StudySpec

from .support import one_line

ENGINE = EngineOptions(rtol=1e-10, atol=1e-12)
NEAR_PI = np.pi / 4 + np.pi - 1e-3                 # a start heading whose error is within 0.1 rad of pi
INTEGRALS = ("iae", "ise", "itae", "control_energy", "tv_u")

#: (name, controller, reference, x0, t_final, options): the circle, a start near theta = pi, a thrust
#: limit that saturates, and the point held by the terminal hold
CASES = [
    ("circle", GeometricController(), CircleReference(), [0] * 5, 20.0, None),
    ("circle near pi", GeometricController(), CircleReference(), [0, 0, NEAR_PI, 0, 0], 20.0, None),
    ("circle saturated", GeometricController(), CircleReference(), [0] * 5, 20.0, PlantOptions(u_max=15.0)),
    # a loop of its own (15-20 s cold): with -m slow; the hold's runs are checked against SciPy by default
    # (tests/test_engine.py), its metrics by the study tests
    pytest.param("point hold", GeometricController(terminal=TerminalHold(tol=1e-3)), PointReference((5, -5)),
                 [0] * 5, 40.0, None, marks=pytest.mark.slow, id="point hold"),
]


def same(a: float, b: float) -> bool:
    """Bitwise equal, nan equal to nan."""
    return (math.isnan(a) and math.isnan(b)) or a == b


def batch_row(m: dict, i: int) -> dict[str, float]:
    return {k: float(m[k][i]) for k in METRIC_COLUMNS}


def test_the_new_columns_follow_the_old_ones():
    assert METRIC_COLUMNS == ("final_e1", "rms_e1", "max_e1", "max_u1", "max_u1_cmd", "sat_fraction", "visited_pi",
                              "settling_time", "converged") + INTEGRALS


@pytest.mark.parametrize("name, ctrl, ref, x0, t_final, po", CASES,
                         ids=[getattr(c, "id", None) or c[0] for c in CASES])
def test_engine_metrics_equal_the_python_twin_on_the_engine_path(name, ctrl, ref, x0, t_final, po):
    """(a) The kernel's row and SimResult.metrics of the same engine run agree to <= 1e-12 relative."""
    res = simulate(ReducedPlant(), ctrl, ref, x0, t_final, dt_out=0.01, integrator=ENGINE, plant_options=po)
    loop = compose(ReducedPlant(), ctrl, ref, po)
    b = simulate_batch(loop, np.asarray([x0], dtype=float), t_final, dt_out=0.01, options=ENGINE)
    assert np.array_equal(b.run(0).x, res.x)                     # the same run
    engine = batch_row(b.metrics(10.0, 1e-3), 0)
    twin = res.metrics(10.0, 1e-3, u_max=po.u_max if po else None)
    assert list(twin) == list(METRIC_COLUMNS)
    for k in METRIC_COLUMNS:
        assert math.isnan(twin[k]) == math.isnan(engine[k]), k
        if not math.isnan(engine[k]):
            assert abs(twin[k] - engine[k]) <= 1e-12 * abs(engine[k]), (k, twin[k], engine[k])
    assert res.ok and twin["iae"] > 0
    if name == "circle saturated":                                # 15 N cannot hold the circle: lost
        assert twin["sat_fraction"] > 0.5 and twin["converged"] == 0.0 and math.isnan(twin["settling_time"])
    else:
        assert twin["sat_fraction"] == 0.0 and twin["converged"] == 1.0
        assert twin["visited_pi"] == (1.0 if name == "circle near pi" else 0.0)
    if name == "point hold":
        assert res.mode[-1] == 1                                  # the hold switched


def test_batch_metrics_are_each_single_runs_bitwise():
    """(b) A 3-run batch (rows differing in start and thrust limit) gives each single run's metrics, bitwise."""
    loop = compose(ReducedPlant(), GeometricController(), CircleReference(), limits=True)
    x0 = np.zeros((3, 5))
    x0[1, 2] = NEAR_PI
    options = [PlantOptions(), PlantOptions(), PlantOptions(u_max=15.0)]
    b = simulate_batch(loop, x0, 20.0, args=[loop.args_for(options=o) for o in options], dt_out=0.05)
    m = b.metrics(10.0, 1e-3)
    assert m["visited_pi"].tolist()[:2] == [False, True] and m["sat_fraction"].tolist()[:2] == [0.0, 0.0]
    assert m["sat_fraction"][2] > 0 and m["converged"].tolist() == [True, True, False]
    for i, po in enumerate(options):
        single = simulate(ReducedPlant(), GeometricController(), CircleReference(), x0[i], 20.0, dt_out=0.05,
                          integrator=EngineOptions(), plant_options=po)
        from_run = b.run(i).metrics(10.0, 1e-3)                   # the row's thrust limit from meta["u_max"]
        from_single = single.metrics(10.0, 1e-3, u_max=po.u_max)
        for k in METRIC_COLUMNS:
            assert same(float(m[k][i]), from_run[k]) and same(from_run[k], from_single[k]), (i, k)


def test_the_integrals_equal_independent_sums_over_the_series():
    """(c) On a real run: numpy.trapezoid and explicit sums over e1_norm and ubar give the same values."""
    res = simulate(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, 20.0, dt_out=0.01,
                   integrator=ENGINE)
    m = res.metrics()
    t, e, u = res.t, res.e1_norm, res.ubar
    assert np.array_equal(u[:, 0], res.signals["out:ubar1_cmd"])               # ubar: the commanded input
    want = {"iae": np.trapezoid(e, t), "ise": np.trapezoid(e ** 2, t), "itae": np.trapezoid(t * e, t),
            "control_energy": np.trapezoid(np.sum(u ** 2, axis=1), t),
            "tv_u": np.linalg.norm(np.diff(u, axis=0), axis=1).sum()}
    for k, v in want.items():
        assert m[k] == pytest.approx(v, rel=1e-12, abs=0), k            # summation order only
    assert m["rms_e1"] == pytest.approx(math.sqrt(np.mean(e[t >= 10.0] ** 2)), rel=1e-12)
    # Cauchy-Schwarz on [0, T]: IAE^2 <= T ISE (trapezoid sums obey it too: weights are positive)
    assert m["iae"] ** 2 <= t[-1] * m["ise"]
    print(f"circle from rest, 20 s: IAE {m['iae']:.6f} m s, ISE {m['ise']:.6f} m^2 s, ITAE {m['itae']:.6f} m s^2, "
          f"energy {m['control_energy']:.4f} N^2 s, TV {m['tv_u']:.4f} N")


def test_the_integrals_of_a_hand_built_result_have_their_closed_form():
    """(c) |e1| = 5 t and ubar = (cos t, sin t) on a uniform grid: the trapezoid sums in closed form."""
    T, n = 2.0, 41
    t = np.linspace(0.0, T, n)
    h = T / (n - 1)
    u = np.column_stack([np.cos(t), np.sin(t)])
    res = SimResult(t, np.zeros((n, 0)), {"e1": np.column_stack([3 * t, 4 * t]), "ubar": u})
    m = res.metrics(t_transient=1.0, tol=0.1)
    exact = {"iae": 5 * T ** 2 / 2,                                # linear: the trapezoid rule is exact
             "ise": 25 * T ** 3 / 3 + h ** 2 / 12 * 50 * T,        # quadratic: Euler-Maclaurin ends at h^2
             "itae": 5 * T ** 3 / 3 + h ** 2 / 12 * 10 * T,
             "control_energy": T,                                  # |ubar| = 1
             "tv_u": (n - 1) * 2 * math.sin(h / 2)}                 # chords of the unit circle
    for k, v in exact.items():
        assert m[k] == pytest.approx(v, rel=1e-14), k
    assert m["final_e1"] == pytest.approx(10.0, rel=1e-15) and m["max_e1"] == pytest.approx(10.0, rel=1e-15)
    assert m["rms_e1"] == pytest.approx(math.sqrt(np.mean((5 * t[t >= 1.0]) ** 2)), rel=1e-14)
    assert m["max_u1"] == m["max_u1_cmd"] == pytest.approx(1.0, rel=1e-15)
    assert m["sat_fraction"] == 0.0 and m["visited_pi"] == 0.0
    assert math.isnan(m["settling_time"]) and m["converged"] == 0.0
    assert res.metrics(u_max=0.5)["sat_fraction"] == 1.0
    one = SimResult(t[:1], np.zeros((1, 0)), {"e1": np.zeros((1, 2)), "ubar": u[:1]}).metrics()
    assert all(one[k] == 0.0 for k in INTEGRALS) and one["settling_time"] == 0.0 and one["converged"] == 1.0


def test_iae_and_itae_converge_at_the_trapezoid_rules_order():
    """(c) dt_out 0.01 vs 0.001 on one run (the adaptive steps do not depend on the output grid).

    Euler-Maclaurin: T_h - I = h^2/12 (f'(T) - f'(0)) + O(h^4). For f = t |e1|, f'(0) = |e1(0)| = 5 m
    (the circle starts 5 m away) and f'(T) ~ 0 (converged), so the ITAE difference is -(h1^2 - h2^2)/12 * 5.
    For f = |e1|, f'(0) = 0 (the error is perpendicular to its rate at the start) and f'(T) ~ 0: the h^2
    term vanishes and the IAE difference is O(h^4), 16 times smaller per halving.
    """
    runs = {dt: simulate(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, 15.0, dt_out=dt,
                         integrator=EngineOptions(rtol=1e-11, atol=1e-13)).metrics()
            for dt in (0.01, 0.005, 0.001)}
    d_itae = runs[0.01]["itae"] - runs[0.001]["itae"]
    predicted = -(0.01 ** 2 - 0.001 ** 2) / 12 * 5.0
    assert d_itae == pytest.approx(predicted, rel=1e-3)                  # measured 3e-5
    d_iae = runs[0.01]["iae"] - runs[0.001]["iae"]
    d_iae_half = runs[0.005]["iae"] - runs[0.001]["iae"]
    assert abs(d_iae) <= 1e-8                                            # measured 2.8e-9 m s
    assert 12 < d_iae / d_iae_half < 20                                  # fourth order: ~16 (measured 16.2)
    print(f"IAE {runs[0.001]['iae']:.12f} m s; dt 0.01 vs 0.001: {d_iae:.3e}; ITAE {d_itae:.6e} "
          f"(predicted {predicted:.6e})")


def test_bad_arguments_are_one_line_errors():
    res = SimResult(np.array([0.0, 1.0]), np.zeros((2, 0)), {"e1": np.ones((2, 2)), "ubar": np.ones((2, 2)),
                                                             "ubar_applied": np.ones((2, 2))})
    bad = (({"tol": 0.0}, "tol must be > 0"), ({"tol": -1e-3}, "tol must be > 0"),
           ({"tol": math.nan}, "tol must be finite"), ({"t_transient": math.inf}, "t_transient must be finite"),
           ({"t_transient": "10"}, "t_transient must be a real number"), ({"u_max": 0.0}, "u_max must be"),
           ({"u_max": math.nan}, "u_max must be"), ({}, "pass u_max="))          # {}: a limited run, no meta
    for kw, what in bad:
        with pytest.raises(ParameterError, match=what) as e:
            res.metrics(**kw)
        assert isinstance(e.value, ValueError) and "SimResult.metrics" in one_line(e)
    assert res.metrics(u_max=math.inf)["sat_fraction"] == 0.0
    b = simulate_batch(compose(ReducedPlant(), GeometricController(), CircleReference()), np.zeros((1, 5)), 0.1)
    with pytest.raises(ParameterError, match="BatchResult.metrics.tol must be > 0"):
        b.metrics(tol=0.0)


def test_a_study_can_plot_the_new_metrics():
    spec = StudySpec.from_mapping({"study": {"name": "m", "t_final": 2.0, "dt_out": 0.1},
                                   "scenario": {"reference": "circle"},
                                   "vary": {"x0.q3": {"values": [0.0, 1.0]}},
                                   "plot": [{"type": "histogram", "metric": k} for k in INTEGRALS]})
    assert [p["metric"] for p in spec.plots] == list(INTEGRALS)
