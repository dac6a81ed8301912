import math

import numpy as np
import pytest

from nhtrack import AUVParams, ConfigError, Gains, ParameterError
from nhtrack.vehicles.auv.params import load_params_toml


def test_paper_values_and_derived():
    p = AUVParams()
    assert p.m == 3.04 and p.l == 0.5
    assert p.Izz == pytest.approx(3.04 * 0.25 / 12, rel=1e-15)
    assert p.m11 == pytest.approx(3.04 + 0.3852, rel=1e-15)
    assert p.m22 == pytest.approx(3.04 + 2.5166, rel=1e-15)
    assert p.m33 == pytest.approx(3.04 * 0.25 / 12 + 0.0091, rel=1e-15)
    assert p.alpha1 == pytest.approx(1 / 3.4252, rel=1e-14)
    assert p.alpha2 == pytest.approx(1 / 5.5566, rel=1e-14)
    assert p.alpha3 == pytest.approx(0.25 / (3.04 * 0.25 / 12 + 0.0091), rel=1e-14)


def test_drag_sign_readings():
    phys, printed = AUVParams(), AUVParams(drag_sign="printed")
    assert phys.damping() == (0.18, 19.9, 1.8)
    assert printed.damping() == (-0.18, -19.9, -1.8)
    assert AUVParams(sway_coriolis="standard").hot().c_sw == -1.0    # was to_array()[P_CSW = 9]


@pytest.mark.parametrize("kw, field", [
    (dict(m=float("nan")), "AUVParams.m"),
    (dict(l=-1.0), "AUVParams.l"),
    (dict(l=0.0), "AUVParams.l"),
    (dict(m=-3.0), "AUVParams.m"),
    (dict(m=0.3, X_udot=0.5), "AUVParams.m must exceed X_udot"),
    (dict(Y_vdot=3.1), "must exceed Y_vdot"),
    (dict(Izz=0.001, N_rdot=0.01), "AUVParams.Izz must exceed N_rdot"),
    (dict(D_u=float("inf")), "AUVParams.D_u"),
    (dict(drag_sign="wrong"), "AUVParams.drag_sign"),
    (dict(sway_coriolis="x"), "AUVParams.sway_coriolis"),
    (dict(m="abc"), "AUVParams.m must be a real number"),
])
def test_invalid_params_name_the_field(kw, field):
    with pytest.raises(ParameterError) as ei:
        AUVParams(**kw)
    msg = str(ei.value)
    assert field in msg and "\n" not in msg
    assert isinstance(ei.value, ValueError)


def test_frozen():
    with pytest.raises(AttributeError):
        AUVParams().m = 4.0  # type: ignore[misc]


def test_toml_roundtrip(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text('[auv]\nm = 4.0\nIzz = 0.1\ndrag_sign = "printed"\n')
    p = load_params_toml(f)
    assert (p.m, p.Izz, p.drag_sign) == (4.0, 0.1, "printed")
    f.write_text("m = 4.0\n")
    assert AUVParams.from_toml(f).m == 4.0


@pytest.mark.parametrize("text, needle", [
    ("mass = 3\n", "unknown AUV parameter 'mass'"),
    ("m = 3\nl = -0.5\n", "AUVParams.l"),
    ("m = [\n", "not valid TOML"),
    ('[auv]\nm=3\n[other]\nx=1\n', "unexpected top-level key 'other'"),
])
def test_toml_errors(tmp_path, text, needle):
    f = tmp_path / "p.toml"
    f.write_text(text)
    with pytest.raises(ParameterError, match=needle):
        load_params_toml(f)


def test_toml_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_params_toml(tmp_path / "nope.toml")


def test_gains_matrix_and_validation():
    g = Gains(k1=[[2.0, 0.5], [0.0, 1.0]])
    assert g.K1.shape == (2, 2) and not g.K1.flags.writeable
    assert g.outer_rate() == pytest.approx(1.0)
    h = g.hot()                                                         # was to_array(), layout G_K11..G_K4
    assert h._fields == ("k11", "k12", "k21", "k22", "k2", "k3", "k4")
    np.testing.assert_array_equal(h, [2.0, 0.5, 0.0, 1.0, 5.0, 25.0, 10.0])
    with pytest.raises(ParameterError, match="positive definite"):
        Gains(k1=[[1.0, 0.0], [0.0, -1.0]])
    with pytest.raises(ParameterError, match="positive definite"):
        Gains(k1=0.0)
    with pytest.raises(ParameterError, match="2x2"):
        Gains(k1=[1.0, 2.0, 3.0])
    with pytest.raises(ParameterError, match="Gains.k4"):
        Gains(k4=float("nan"))
    assert Gains.parse("1,5,25,10") == Gains()


def test_default_gains_respect_hierarchy():
    g = Gains()
    # heading loop poles -5.5 +- 2.18i, speed loop -5, outer -1
    assert g.inner_rate() == pytest.approx(5.0)
    assert g.inner_rate() >= 5 * g.outer_rate()
    poles = np.roots([1, 1 + g.k4, g.k3 + g.k4])
    assert np.allclose(sorted(poles.imag), [-math.sqrt(19) / 2, math.sqrt(19) / 2])


def test_perturbed():
    p = AUVParams().perturbed({"m": 0.1, "D_v": -0.3})
    assert p.m == pytest.approx(3.344) and p.D_v == pytest.approx(-19.9 * 0.7)
    with pytest.raises(ParameterError, match="no numeric field 'drag_sign'"):
        AUVParams().perturbed({"drag_sign": 0.1})
