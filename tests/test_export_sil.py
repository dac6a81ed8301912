"""The sampled loop (a law at a fixed rate, zero-order hold) and software in the loop: the exported C law and
its FMU in place of the Python law, the plant still nhtrack's."""
import csv
import math

import numpy as np
import pytest

from nhtrack import CircleReference, ConstrainedPlant, GeometricController, ReducedPlant, ScipyIntegrator, simulate
from nhtrack.app.cli import main
from nhtrack.errors import ParameterError
from nhtrack.export.binding import CompiledLaw
from nhtrack.export.library import CLaw
from nhtrack.solvers.sampled import SampledLaw
from nhtrack.references.expression import ExpressionReference
from nhtrack.registry import create_controller
from nhtrack.solvers.sampled import SampledIntegrator
from nhtrack.vehicles.auv.params import AUVParams

from .support import one_line

X0 = [0.0] * 5
FORMULA = ExpressionReference("4*sin(t/2)", "3*sin(t)")
#: SIL against the Python sampled loop, 60 s at 100 Hz: max |x_C - x_Py| / max(1, |x_Py|) (measured 1.2e-13)
SIL_TOL = 1e-12
#: the FMU through fmpy (measured 2.5e-14)
FMU_TOL = 1e-10


def law(name, ref=CircleReference()):
    return create_controller(name, "constrained", AUVParams(), reference=ref)


def rel(a, b):
    return float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b))))


def test_the_sampled_law_converges_to_the_continuous_one_at_first_order():
    """The zero-order hold's error against the continuous loop halves with the sample time (10 s of the
    circle, reduced plant): a sampled loop that is the law, held."""
    ctrl, ref = GeometricController(), CircleReference()
    exact = simulate(ReducedPlant(), ctrl, ref, X0, 10.0, dt_out=0.04,
                     integrator=ScipyIntegrator(rtol=1e-11, atol=1e-13))
    errs = []
    for dt in (0.02, 0.01, 0.005):
        res = simulate(ReducedPlant(), ctrl, ref, X0, 10.0, dt_out=0.04, integrator=SampledIntegrator(dt, 4))
        assert res.status.name == "OK" and res.t.size == exact.t.size
        errs.append(float(np.abs(res.q - exact.q).max()))
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    assert all(1.8 < r < 2.2 for r in ratios), (errs, ratios)


def test_a_sampled_run_writes_the_held_command():
    """At each sample the row's command is what the law stepped there (the Python twin, replayed)."""
    ctrl, ref = law("eso"), CircleReference()
    res = simulate(ConstrainedPlant(), ctrl, ref, X0, 1.0, dt_out=0.01, integrator=SampledIntegrator(0.01))
    twin = SampledLaw(ctrl, ref, 0.01)
    m = np.column_stack([res.q, res.v, res.eta2])
    twin.start(0.0, m[0])
    for k in range(res.t.size):
        status, u, _ = twin.step(m[k])
        assert status == 0 and np.allclose(u, res.ubar[k], rtol=1e-13, atol=1e-13)


class _StopsAfter:
    """A sampled law that Ctrl-C interrupts at its fifth step."""

    has_reference, xc, cs = True, (), (0.0, 0.0)

    def __init__(self):
        self.law, self.k = SampledLaw(GeometricController(), CircleReference(), 0.01), 0

    def start(self, t0, m0):
        self.law.start(t0, m0)

    def step(self, m, r=None):
        self.k += 1
        if self.k == 5:
            raise KeyboardInterrupt
        return self.law.step(m, r)


def test_ctrl_c_keeps_the_rows_of_a_sampled_run():
    from nhtrack import SimulationInterrupted
    with pytest.raises(SimulationInterrupted) as e:
        simulate(ReducedPlant(), GeometricController(), CircleReference(), X0, 1.0,
                 integrator=SampledIntegrator(0.01, law=_StopsAfter()))
    assert e.value.result.t.size == 4 and e.value.result.t_stop == pytest.approx(0.03)


def test_sampled_integrator_refuses_bad_input():
    for bad in (0.0, -1.0, math.nan, True, "x"):
        with pytest.raises(ParameterError) as e:
            SampledIntegrator(bad)
        assert "sample_time" in one_line(e)
    for bad in (0, 1001, 2.0, True):
        with pytest.raises(ParameterError, match="substeps"):
            SampledIntegrator(0.01, substeps=bad)
    with pytest.raises(ParameterError, match="multiple of the sample time"):
        simulate(ReducedPlant(), GeometricController(), CircleReference(), X0, 1.0, dt_out=0.015,
                 integrator=SampledIntegrator(0.01))


@pytest.mark.parametrize("ref", [CircleReference(), FORMULA], ids=["circle", "formula"])
def test_sil_the_c_law_in_the_loop_matches_the_python_sampled_loop(ref, tmp_path):
    """60 s at 100 Hz, the constrained plant: the exported C law (ctypes) against the Python law."""
    ctrl = GeometricController()
    grid = dict(dt_out=0.01)
    py = simulate(ConstrainedPlant(), ctrl, ref, X0, 60.0, integrator=SampledIntegrator(0.01), **grid)
    c_law = CompiledLaw(CLaw(ctrl, ref, 0.01), tmp_path)
    cc = simulate(ConstrainedPlant(), ctrl, ref, X0, 60.0, integrator=SampledIntegrator(0.01, law=c_law), **grid)
    assert py.status.name == cc.status.name == "OK" and cc.t.size == 6001
    assert rel(cc.x, py.x) <= SIL_TOL


@pytest.mark.slow
@pytest.mark.parametrize("name", ["robust", "eso", "kanayama"])
def test_sil_laws_with_states(name, tmp_path):
    """The laws with observers: the vehicle's states to 1e-12 (the observers' high-gain states differ more:
    eso's dsigma_hat by 2.5e-11 in the measured run)."""
    ctrl = law(name)
    py = simulate(ConstrainedPlant(), ctrl, CircleReference(), X0, 60.0, integrator=SampledIntegrator(0.01))
    c_law = CompiledLaw(CLaw(ctrl, CircleReference(), 0.01), tmp_path)
    cc = simulate(ConstrainedPlant(), ctrl, CircleReference(), X0, 60.0,
                  integrator=SampledIntegrator(0.01, law=c_law))
    assert rel(cc.x[:, :5], py.x[:, :5]) <= SIL_TOL and rel(cc.x, py.x) <= 1e-10


def test_fmu_validates_and_matches_in_closed_loop(tmp_path):
    """fmpy.validate_fmu reports nothing; the FMU through fmpy, 60 s of the circle at 100 Hz, matches the
    Python sampled loop; a communication step other than the sample time is refused."""
    fmpy = pytest.importorskip("fmpy")
    from fmpy.validation import validate_fmu
    from nhtrack.export.fmu import FMULaw, write_fmu
    ctrl, ref = law("eso"), CircleReference()
    lib = CLaw(ctrl, ref, 0.01)
    path = write_fmu(lib, tmp_path / "eso.fmu")
    assert validate_fmu(str(path)) == []
    md = fmpy.read_model_description(str(path))
    names = {v.name: v.causality for v in md.modelVariables}
    assert names["m.q1"] == "input" and names["ubar1"] == "output" and names["law.gains.k2"] == "parameter"
    fmu_law = FMULaw(path, lib)
    py = simulate(ConstrainedPlant(), ctrl, ref, X0, 60.0, integrator=SampledIntegrator(0.01))
    fm = simulate(ConstrainedPlant(), ctrl, ref, X0, 60.0, integrator=SampledIntegrator(0.01, law=fmu_law))
    assert fm.status.name == "OK" and rel(fm.x[:, :5], py.x[:, :5]) <= FMU_TOL
    with pytest.raises(Exception, match="fmi2DoStep"):
        fmu_law.fmu.doStep(currentCommunicationPoint=fmu_law.t, communicationStepSize=0.02)
    fmu_law.close()


def test_cli_simulate_sampled_and_sil(tmp_path, capsys):
    """--sample-time runs the sampled loop; --sil c puts the exported C law in it: the same rows."""
    outs = {}
    for extra in ([], ["--sil", "c"]):
        out = tmp_path / f"run{len(extra)}.csv"
        assert main(["simulate", "--scenario", "circle", "--plant", "constrained", "--t-final", "5",
                     "--sample-time", "0.01", *extra, "--out", str(out)]) == 0
        with out.open() as fh:
            outs[len(extra)] = np.array([[float(v) for v in row] for row in list(csv.reader(fh))[1:]])
    assert outs[0].shape == outs[2].shape == (501, 18)
    assert rel(outs[2], outs[0]) <= SIL_TOL
    assert "sample_time = 0.01" in (tmp_path / "run0.csv.toml").read_text()


@pytest.mark.parametrize("argv, message", [
    (["--sil", "c"], "--sil belongs to the sampled law"),
    (["--substeps", "3"], "--substeps belongs to the sampled law"),
    (["--sample-time", "0.01", "--integrator", "engine"], "drop --integrator engine"),
    (["--sample-time", "0.01", "--dt-out", "0.015"], "multiple of the sample time"),
    (["--sample-time", "-1"], "--sample-time"),
    (["--sample-time", "0.01", "--sil", "cpp"], "--sil"),
    (["--sample-time", "0.01", "--substeps", "1000000000"], "--substeps"),
    (["--sample-time", "1e-7"], "exceed 20,000,000"),
    (["--sample-time", "1e-300"], "too short"),
    (["--sample-time", "50", "--dt-out", "50"], "longer than the run"),
    (["--sample-time", "0.01", "--rtol", "1e-6"], "--rtol sets the adaptive integrator"),
])
def test_cli_simulate_sampled_bad_input(argv, message, tmp_path, capsys):
    out = tmp_path / "run.csv"
    assert main(["simulate", "--scenario", "circle", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert not out.exists()


def test_cli_export_fmu(tmp_path, capsys):
    pytest.importorskip("fmpy")
    out = tmp_path / "law.fmu"
    assert main(["export-fmu", "--controller", "geometric", "--reference-expr", "4*sin(t/2); 3*sin(t)",
                 "--out", str(out)]) == 0
    assert out.is_file() and "FMI 2.0" in capsys.readouterr().out
    assert main(["export-fmu", "--out", str(tmp_path / "law.zip")]) == 2
    assert "ends in .fmu" in capsys.readouterr().err
    (tmp_path / "mine.fmu").write_text("precious")
    assert main(["export-fmu", "--out", str(tmp_path / "mine.fmu")]) == 2
    assert "is not an FMU" in capsys.readouterr().err and (tmp_path / "mine.fmu").read_text() == "precious"
    assert main(["export-fmu", "--out", str(out)]) == 0                       # an FMU is replaced
