"""Studies in the loop's own names: any plant's states and parameters, any controller's struct, the law's heading.

Nothing here runs a simulation: :func:`run_inputs` gives the batch's inputs, which are checked against
what each run must be (independent formulas, or the components built one by one).
"""
import importlib.util
import math
import sys

import numpy as np
import pytest

from nhtrack import registry
from nhtrack.control.gains import Gains
from nhtrack.control.geometric import GeometricController
from nhtrack.control.robust import RobustController
from nhtrack.errors import ConfigError
from nhtrack.studies.spec import StudySpec, run_inputs
from nhtrack.structs import records
from nhtrack.vehicles.auv.params import AUVParams
from tests.support import one_line
from tests.test_plugins import PLUGIN


def study(vary, scenario=None, base=None, design="grid", n=None):
    st = {"name": "names", "design": design, "t_final": 2.0, "dt_out": 0.1, "chunk": 64}
    if n:
        st["n"] = n
    return StudySpec.from_mapping({"study": st, "scenario": {"reference": "circle", **(scenario or {})},
                                   "base": base or {}, "vary": vary})


@pytest.fixture
def robot(monkeypatch):
    """The plugin example's diff-drive robot, pursuit law and wave, registered for this test only."""
    for reg in (registry.PLANTS, registry.CONTROLLERS, registry.REFERENCES):
        monkeypatch.setattr(reg, "_entries", dict(reg._entries))
    spec = importlib.util.spec_from_file_location("pursuit_for_names", PLUGIN / "nhtrack_pursuit.py")
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, module)            # (dataclasses look their module up)
    spec.loader.exec_module(module)
    return module


def test_x0_theta0_is_the_heading_error_against_the_laws_own_heading_29_30():
    """q3 = angle(y_r' - K1 (y - y_r)) + theta0 at t = 0, by (29)-(30) written here in NumPy, for each run's
    position and gain k1 (the study calls the law's code; this is the independent formula)."""
    s = study({"x0.theta0": {"range": [-3.0, 3.0]}, "x0.q1": {"range": [-4.0, 4.0]},
               "x0.q2": {"range": [-4.0, 4.0]}, "gains.k1": {"range": [0.2, 3.0]}}, design="random", n=50)
    kw = run_inputs(s, 0, 50)
    X0, k1 = kw["x0"], kw["args"]["controller"]["gains"]["k11"]
    from nhtrack.studies.spec import design
    D = design(s, 0, 50)
    w = np.array([0.0, 5.0]) - k1[:, None] * (X0[:, :2] - np.array([5.0, 0.0]))   # circle: y_r(0), y_r'(0)
    np.testing.assert_allclose(X0[:, 2], np.arctan2(w[:, 1], w[:, 0]) + D["x0.theta0"], rtol=0, atol=1e-15)   # ulps: the law divides w by |w|
    np.testing.assert_array_equal(X0[:, 0], D["x0.q1"])


def test_gains_are_built_by_the_laws_factory_for_every_law_that_takes_them():
    """Each run's controller struct is the law's own for its gains: the geometric law's and the robust law's
    (whose struct holds more than the gains), equal to the controller built alone."""
    for name, cls in (("geometric", GeometricController), ("robust", RobustController)):
        s = study({"gains.k2": {"values": [2.0, 7.0]}, "gains.k4": {"values": [3.0]}}, scenario={"controller": name})
        got = run_inputs(s, 0, 2)["args"]["controller"]
        for i, k2 in enumerate((2.0, 7.0)):
            c = cls(gains=Gains(1.0, k2, 25.0, 3.0))
            assert got[i].tobytes() == records([c.hot_params()], type(c.hot_params()))[0].tobytes(), (name, i)


def test_a_controller_field_is_varied_by_its_path_in_the_laws_struct():
    s = study({"controller.gains.k3": {"values": [10.0, 40.0]}, "controller.model.m11": {"values": [3.5]}})
    C = run_inputs(s, 0, 2)["args"]["controller"]
    assert C["gains"]["k3"].tolist() == [10.0, 40.0] and C["model"]["m11"].tolist() == [3.5, 3.5]
    assert C["gains"]["k4"].tolist() == [10.0, 10.0]                     # the rest as the law built it
    with pytest.raises(ConfigError) as e:
        study({"controller.gains.k9": {"values": [1.0]}})
    assert "[vary] key 'controller.gains.k9': unknown field 'gains.k9'; choose one of gains.k11" in one_line(e)


def test_the_three_plant_groups_on_the_auv_relative_factor_absolute():
    s = study({"plant.m": {"values": [0.1]}, "plant_scale.D_u": {"values": [2.0]},
               "plant_value.Izz": {"values": [1.5]}}, base={"plant_scale": {"D_r": 3.0}}, scenario={"plant": "reduced"})
    P = run_inputs(s, 0, 1)["args"]["plant"]
    want = AUVParams().replace(m=AUVParams().m * 1.1, D_u=AUVParams().D_u * 2.0, Izz=1.5, D_r=AUVParams().D_r * 3.0)
    assert P[0].tobytes() == records([want.hot()], type(want.hot()))[0].tobytes()


def test_any_vehicle_varies_by_its_own_names(robot):
    """The diff-drive robot: its start by x, y, theta, its parameters m, J, ... in all three groups, the
    pursuit law's struct by path; theta0 and gains, which the pursuit law does not have, are refused."""
    scen = {"reference": "wave", "plant": "diffdrive", "controller": "pursuit"}
    s = study({"x0.theta": {"values": [-1.0, 1.0]}, "plant_scale.m": {"values": [1.2]},
               "plant.J": {"values": [-0.5]}, "controller.gains.kh": {"values": [5.0]}},
              scenario=scen, base={"plant_value": {"d_v": 3.0}, "x0": [0.0, 1.0, 0.0, 0.0, 0.0]})
    kw = run_inputs(s, 0, 2)
    assert s.x0_names == ("x", "y", "theta", "v1", "v2")           # the toolkit names the speeds v1, v2
    assert kw["x0"][:, 2].tolist() == [-1.0, 1.0] and kw["x0"][:, 1].tolist() == [1.0, 1.0]
    P = kw["args"]["plant"]
    assert P["m"].tolist() == [12.0, 12.0] and P["J"].tolist() == [0.25, 0.25] and P["d_v"].tolist() == [3.0, 3.0]
    assert kw["args"]["controller"]["gains"]["kh"].tolist() == [5.0, 5.0]
    for vary, says in (({"x0.theta0": {"values": [0.0]}}, "no heading reference (Controller.heading_reference); "
                                                          "vary the heading itself, x0.theta"),
                       ({"gains.k1": {"values": [2.0]}}, "has its own (vary them as controller.<field>"),
                       ({"plant.D_u": {"values": [0.1]}}, "unknown field 'D_u'; choose one of J, b, d_v, d_w, m, r"),
                       ({"x0.q1": {"values": [0.1]}}, "unknown field 'q1'; choose one of x, y, theta, v1, v2")):
        with pytest.raises(ConfigError) as e:
            study(vary, scenario=scen)
        assert says in one_line(e), (vary, str(e.value))


def test_a_plant_value_that_makes_no_vehicle_is_refused_by_its_key():
    with pytest.raises(ConfigError) as e:
        study({"plant_value.m": {"values": [3.0, -1.0]}})
    msg = one_line(e)
    assert "[vary] key 'plant_value.m'" in msg and "invalid plant" in msg and "m = -1" in msg
    assert math.isfinite(AUVParams().m)


def test_theta0_and_the_heading_it_sets_are_not_varied_together():
    with pytest.raises(ConfigError) as e:
        study({"x0.theta0": {"values": [0.1]}, "x0.q3": {"values": [0.1]}})
    assert "[vary] key 'x0.theta0': sets x0.q3 from the law's heading; vary one of x0.theta0 and x0.q3" in one_line(e)


def test_a_robot_parameter_declared_positive_is_refused_at_zero_or_below(robot):
    """The toolkit's symbols declared positive (the robot's mass, inertia, ...) refuse values <= 0, by key."""
    scen = {"reference": "wave", "plant": "diffdrive", "controller": "pursuit"}
    for vary in ({"plant_value.m": {"values": [3.0, -1.0]}}, {"plant_scale.J": {"values": [0.0]}}):
        with pytest.raises(ConfigError) as e:
            study(vary, scenario=scen)
        key = next(iter(vary))
        assert f"[vary] key '{key}'" in one_line(e) and "must be > 0, its symbol is declared positive" in str(e.value)


def test_cli_refuses_auv_plant_params_for_a_robot_and_a_plugin_option_before_the_command(robot, tmp_path, capsys):
    from nhtrack.app.cli import main
    (tmp_path / "p.toml").write_text("m = 20.0\n")
    rc = main(["simulate", "--controller", "pursuit", "--plant", "diffdrive", "--scenario", "wave", "--t-final", "1",
               "--plant-params", str(tmp_path / "p.toml"), "--out", str(tmp_path / "x.csv")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and not (tmp_path / "x.csv").exists(), err
    assert "--plant-params: plant 'diffdrive' is not built from AUV parameters (its own: J, b, d_v, d_w, m, r)" in err
    assert main(["--plugin", "mylaws", "list"]) == 2
    assert "--plugin goes after the command: nhtrack COMMAND --plugin MODULE" in capsys.readouterr().err
