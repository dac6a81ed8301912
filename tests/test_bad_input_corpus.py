"""The bad-input corpus: every entry is an input a user may type, with the exit code and the word the
one-line message must contain (the field it names).

New options join the tables below. For the CLI, an existing file at ``--out`` must survive every
rejected command untouched. For the API, every error is one of our exception classes, which
subclass ``ValueError`` (or ``RuntimeError``), and its message is one line.
"""
import math
import textwrap

import numpy as np
import pytest

from nhtrack import (AUVParams, CallableReference, CircleReference, GeometricController, Gains, NhtrackError,
                     PlantOptions, PointReference, ReducedPlant, ScipyIntegrator, TerminalHold, simulate)
from nhtrack.cli import main
from nhtrack.control.references import SplineReference
from nhtrack.sim.fast import EngineOptions, simulate_batch

SENTINEL = "precious user data\n"

FILES = {
    "mass.toml": "mass = 3\n",
    "mstr.toml": 'm = "3.5"\n',
    "mbool.toml": "m = true\n",
    "izz0.toml": "Izz = 0\n",
    "broken.toml": "m = = 3\n",
    "extra.toml": "[auv]\nm = 3\n[other]\nx = 1\n",
    "drag.toml": 'drag_sign = "weird"\n',
    "binary.toml": b"\xff\xfe\x00garbage".decode("latin-1"),
    "study_bad.toml": '[study]\nname = "x"\nt_final = 5.0\nhorizon = 3\n',
    "study_broken.toml": "[study\n",
    "refs.py": textwrap.dedent("""
        def bad(t):
            return (float('nan'), 0), (1, 0), (0, 0), (0, 0)
        def shape(t):
            return (0, 0), (1, 0)
        def exits(t):
            raise SystemExit(3)
        def raises(t):
            raise RuntimeError("boom")
        notcallable = 3
    """),
    "importfail.py": "raise ImportError('no such thing')\n",
    "importexit.py": "import sys\nsys.exit(5)\n",
}

CIRCLE = ["simulate", "--scenario", "circle"]

# (id, argv without --out (added, pointing at an existing file), exit code, needle in the message)
SIMULATE = [
    ("unknown scenario", ["simulate", "--scenario", "nope"], 2, "invalid choice"),
    ("no reference", ["simulate"], 2, "--scenario"),
    ("gains count", CIRCLE + ["--gains", "1,2,3"], 2, "--gains needs 4"),
    ("gains negative", CIRCLE + ["--gains", "1,-5,25,10"], 2, "Gains.k2"),
    ("gains text", CIRCLE + ["--gains", "a,b,c,d"], 2, "--gains"),
    ("gains nan", CIRCLE + ["--gains", "1,5,25,nan"], 2, "--gains"),
    ("gains k1 zero", CIRCLE + ["--gains", "0,5,25,10"], 2, "Gains.k1"),
    ("x0 text", CIRCLE + ["--x0", "a,b,c,d,e"], 2, "--x0"),
    ("x0 count", CIRCLE + ["--x0", "1,2"], 2, "--x0 needs 5"),
    ("x0 inf", CIRCLE + ["--x0", "-1,inf,0,0,0"], 2, "--x0"),
    ("t-final zero", CIRCLE + ["--t-final", "0"], 2, "--t-final"),
    ("t-final negative", CIRCLE + ["--t-final", "-3"], 2, "--t-final"),
    ("t-final nan", CIRCLE + ["--t-final", "nan"], 2, "--t-final: must be finite"),
    ("t-final text", CIRCLE + ["--t-final", "abc"], 2, "--t-final"),
    ("t-final huge", CIRCLE + ["--t-final", "1e12"], 2, "--max-samples"),
    ("dt-out zero", CIRCLE + ["--dt-out", "0"], 2, "--dt-out"),
    ("dt-out tiny", CIRCLE + ["--dt-out", "1e-7"], 2, "--max-samples"),
    ("max-samples zero", CIRCLE + ["--max-samples", "0"], 2, "--max-samples"),
    ("max-samples fraction", CIRCLE + ["--max-samples", "2.5"], 2, "--max-samples: must be an integer"),
    ("rtol text", CIRCLE + ["--rtol", "abc"], 2, "--rtol"),
    ("rtol below precision", CIRCLE + ["--rtol", "1e-20"], 2, "rtol"),
    ("atol negative", CIRCLE + ["--atol", "-1"], 2, "--atol"),
    ("max-steps zero", CIRCLE + ["--max-steps", "0"], 2, "--max-steps"),
    ("max-steps fraction", CIRCLE + ["--max-steps", "2.5"], 2, "--max-steps"),
    ("tracking-tol zero", CIRCLE + ["--tracking-tol", "0"], 2, "--tracking-tol"),
    ("unknown plant", CIRCLE + ["--plant", "magic"], 2, "invalid choice"),
    ("hold on a circle", CIRCLE + ["--terminal", "hold"], 2, "constant reference"),
    ("terminal-tol alone", CIRCLE + ["--terminal-tol", "0.1"], 2, "--terminal hold"),
    ("terminal-tol negative", ["simulate", "--scenario", "point", "--terminal", "hold", "--terminal-tol", "-1"], 2,
     "--terminal-tol"),
    ("params missing", CIRCLE + ["--params", "/no/such.toml"], 2, "not found"),
    ("params unknown key", CIRCLE + ["--params", "mass.toml"], 2, "'mass'"),
    ("params string", CIRCLE + ["--params", "mstr.toml"], 2, "AUVParams.m"),
    ("params boolean", CIRCLE + ["--params", "mbool.toml"], 2, "AUVParams.m"),
    ("params Izz zero", CIRCLE + ["--params", "izz0.toml"], 2, "AUVParams.Izz"),
    ("params broken TOML", CIRCLE + ["--params", "broken.toml"], 2, "not valid TOML"),
    ("params extra table", CIRCLE + ["--params", "extra.toml"], 2, "'other'"),
    ("params drag sign", CIRCLE + ["--params", "drag.toml"], 2, "drag_sign"),
    ("params directory", CIRCLE + ["--params", "."], 2, "cannot be read"),
    ("params binary", CIRCLE + ["--params", "binary.toml"], 2, "params file"),
    ("reference module", ["simulate", "--reference", "nomodule_xyz:f"], 2, "cannot import"),
    ("reference form", ["simulate", "--reference", "justtext"], 2, "MODULE:CALLABLE"),
    ("reference not callable", ["simulate", "--reference", "refs:notcallable"], 2, "no callable"),
    ("reference missing", ["simulate", "--reference", "refs:nothere"], 2, "no callable"),
    ("reference nan", ["simulate", "--reference", "refs:bad"], 2, "non-finite"),
    ("reference shape", ["simulate", "--reference", "refs:shape"], 2, "four length-2"),
    ("reference exits", ["simulate", "--reference", "refs:exits"], 2, "SystemExit"),
    ("reference raises", ["simulate", "--reference", "refs:raises"], 2, "RuntimeError"),
    ("reference import fails", ["simulate", "--reference", "importfail:f"], 2, "cannot import"),
    ("reference import exits", ["simulate", "--reference", "importexit:f"], 2, "SystemExit"),
    ("u-max negative", CIRCLE + ["--u-max", "-1"], 2, "--u-max"),
    ("u-max zero", CIRCLE + ["--u-max", "0"], 2, "--u-max"),
    ("current count", CIRCLE + ["--current", "1"], 2, "--current"),
    ("current text", CIRCLE + ["--current", "a,b"], 2, "--current"),
    ("noise count", CIRCLE + ["--noise", "0.1,0.1"], 2, "--noise"),
    ("noise negative", CIRCLE + ["--noise", "-0.1,0,0,0"], 2, "noise_q"),
    ("delta-max above pi", CIRCLE + ["--delta-max", "4"], 2, "delta_max"),
    ("tau negative", CIRCLE + ["--tau", "-1"], 2, "--tau"),
    ("noise-dt alone", CIRCLE + ["--noise-dt", "0.1"], 2, "--noise"),
    ("seed alone", CIRCLE + ["--seed", "3"], 2, "--noise"),
    ("seed negative", CIRCLE + ["--noise", "0.1,0,0,0", "--seed", "-1"], 2, "seed"),
    ("seed fraction", CIRCLE + ["--noise", "0.1,0,0,0", "--seed", "2.5"], 2, "--seed"),
    ("seed too big", CIRCLE + ["--noise", "0.1,0,0,0", "--seed", "1e17"], 2, "seed"),
    ("options on the DAE", CIRCLE + ["--plant", "dae", "--tau", "0.1"], 2, "--plant dae"),
    ("start on the target", ["simulate", "--scenario", "point", "--x0", "5,-5,0,0,0"], 2, "--terminal hold"),
    ("start on the target, DAE", ["simulate", "--scenario", "point", "--x0", "5,-5,0,0,0", "--plant", "dae"], 2,
     "--terminal hold"),
]

# commands whose --out (or other path) is itself the bad input; (id, argv, exit code, needle)
PATHS = [
    ("out missing", CIRCLE, 2, "--out"),
    ("out directory missing", CIRCLE + ["--out", "/no/such/dir/x.csv"], 2, "does not exist"),
    ("out is a directory", CIRCLE + ["--out", "."], 2, "is a directory"),
    ("out is a device", CIRCLE + ["--out", "/dev/full"], 2, "not a regular file"),
    ("out in /proc", CIRCLE + ["--out", "/proc/x.csv"], 2, "cannot create files"),
    ("unknown command", ["frobnicate"], 2, "invalid choice"),
    ("unknown option", ["--bogus"], 2, "--bogus"),
    ("study file missing", ["study", "/no/such.toml"], 2, "no such study file"),
    ("study unknown key", ["study", "study_bad.toml"], 2, "'horizon'"),
    ("study broken TOML", ["study", "study_broken.toml"], 2, "not valid TOML"),
    ("study local-cluster zero", ["study", "study_bad.toml", "--local-cluster", "0"], 2, "--local-cluster"),
    ("study local-cluster fraction", ["study", "study_bad.toml", "--local-cluster", "2.5"], 2, "--local-cluster"),
    ("derive unknown system", ["derive", "nope"], 2, "invalid choice"),
    ("reproduce out is a file", ["reproduce", "--out", "mass.toml"], 2, "not a directory"),
    ("reproduce gains", ["reproduce", "--gains", "1,2"], 2, "--gains"),
]


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    for name, text in FILES.items():
        (tmp_path / name).write_text(text)
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


def _one_line_error(rc, err, code, needle):
    assert rc == code, err
    assert err.startswith("nhtrack: error:") and err.count("\n") == 1, err
    assert needle in err, err
    assert "Traceback" not in err


@pytest.mark.parametrize("argv, code, needle", [c[1:] for c in SIMULATE], ids=[c[0] for c in SIMULATE])
def test_simulate_rejects_and_keeps_the_output_file(workdir, capsys, argv, code, needle):
    out = workdir / "out.csv"
    out.write_text(SENTINEL)
    rc = main([*argv, "--out", str(out)])
    _one_line_error(rc, capsys.readouterr().err, code, needle)
    assert out.read_text() == SENTINEL                   # nothing is lost
    assert sorted(p.name for p in workdir.iterdir()) == sorted([*FILES, "out.csv", "__pycache__"]
                                                               if (workdir / "__pycache__").exists()
                                                               else [*FILES, "out.csv"])


@pytest.mark.parametrize("argv, code, needle", [c[1:] for c in PATHS], ids=[c[0] for c in PATHS])
def test_paths_and_commands_rejected(workdir, capsys, argv, code, needle):
    rc = main(argv)
    _one_line_error(rc, capsys.readouterr().err, code, needle)


def test_a_bare_command_prints_the_usage(capsys):
    assert main([]) == 0
    out = capsys.readouterr().out
    assert "simulate" in out and "study" in out and "exit codes" in out


# -- the API: (id, call, exception class, needle) ---------------------------------------------------
def _batch(**kw):
    return lambda: simulate_batch(np.zeros((2, 5)), 1.0, reference=CircleReference(), dt_out=0.5, **kw)


_GOOD_PARAMS = AUVParams().to_array()
_NEG_MASS = _GOOD_PARAMS.copy()
_NEG_MASS[0] = -_NEG_MASS[0]
_GOOD_GAINS = Gains().to_array()
_NEG_GAIN = _GOOD_GAINS.copy()
_NEG_GAIN[5] = -1.0
_ZERO_K1 = _GOOD_GAINS.copy()
_ZERO_K1[[0, 3]] = 0.0


def _sim(**kw):
    args = dict(plant=ReducedPlant(), controller=GeometricController(), reference=CircleReference(),
                x0=[0] * 5, t_final=1.0)
    args.update(kw)
    return lambda: simulate(**args)


API = [
    ("m as text", lambda: AUVParams(m="3.5"), "AUVParams.m"),
    ("m as bool", lambda: AUVParams(m=True), "AUVParams.m"),
    ("m nan", lambda: AUVParams(m=math.nan), "AUVParams.m"),
    ("Izz zero", lambda: AUVParams(Izz=0), "AUVParams.Izz"),
    ("l zero", lambda: AUVParams(l=0.0), "AUVParams.l"),
    ("added mass too big", lambda: AUVParams(X_udot=5.0), "X_udot"),
    ("perturb unknown", lambda: AUVParams().perturbed({"mass": 0.1}), "'mass'"),
    ("k1 negative", lambda: Gains(k1=-1), "Gains.k1"),
    ("k1 as text", lambda: Gains(k1="1"), "Gains.k1"),
    ("k2 zero", lambda: Gains(k2=0), "Gains.k2"),
    ("k3 as bool", lambda: Gains(k3=True), "Gains.k3"),
    ("K1 indefinite", lambda: Gains(k1=[[1, 0], [0, -1]]), "positive definite"),
    ("tau negative", lambda: PlantOptions(tau=-1), "PlantOptions.tau"),
    ("u_max as bool", lambda: PlantOptions(u_max=True), "PlantOptions.u_max"),
    ("seed fraction", lambda: PlantOptions(seed=1.5), "PlantOptions.seed"),
    ("current short", lambda: PlantOptions(current=(1.0,)), "PlantOptions.current"),
    ("current as text", lambda: PlantOptions(current=("0.1", 0)), "PlantOptions.current"),
    ("engine max_steps fraction", lambda: EngineOptions(max_steps=2.5), "EngineOptions.max_steps"),
    ("engine rtol zero", lambda: EngineOptions(rtol=0), "EngineOptions.rtol"),
    ("engine method", lambda: EngineOptions(method="rk9"), "EngineOptions.method"),
    ("scipy method", lambda: ScipyIntegrator(method="Euler"), "ScipyIntegrator.method"),
    ("scipy max_steps fraction", lambda: ScipyIntegrator(max_steps=2.5), "ScipyIntegrator.max_steps"),
    ("scipy rtol as bool", lambda: ScipyIntegrator(rtol=True), "ScipyIntegrator.rtol"),
    ("hold tol zero", lambda: TerminalHold(tol=0), "TerminalHold.tol"),
    ("circle radius", lambda: CircleReference(radius=-1), "CircleReference.radius"),
    ("point short", lambda: PointReference(point=(1,)), "PointReference.point"),
    ("spline short", lambda: SplineReference([0, 1], [[0, 0], [1, 1]]), "SplineReference"),
    ("reference not callable", lambda: CallableReference(3), "callable"),
    ("t_final as text", _sim(t_final="20"), "t_final"),
    ("t_final huge", _sim(t_final=1e12), "max_samples"),
    ("dt_out zero", _sim(dt_out=0.0), "dt_out"),
    ("x0 short", _sim(x0=[0, 0]), "x0"),
    ("x0 text", _sim(x0="abc"), "x0"),
    ("hold on a circle", _sim(controller=GeometricController(terminal=TerminalHold())), "constant reference"),
    ("batch negative mass", _batch(plant_params=_NEG_MASS), "plant_params row 0"),
    ("batch negative model mass", _batch(controller_params=_NEG_MASS), "controller_params row 0"),
    ("batch params columns", _batch(plant_params=_GOOD_PARAMS[:10]), "15 columns"),
    ("batch negative gain", _batch(gains=_NEG_GAIN), "gains row 0"),
    ("batch zero K1", _batch(gains=_ZERO_K1), "K1"),
    ("batch gains as text", _batch(gains="fast"), "gains"),
    ("batch terminal_tol length", _batch(terminal_tol=[0.0, 0.0, 0.0]), "terminal_tol"),
    ("batch terminal_tol text", _batch(terminal_tol="x"), "terminal_tol"),
    ("batch release", _batch(release=0.5), "release"),
    ("batch too big", lambda: simulate_batch(np.zeros((10, 5)), 10.0, reference=CircleReference(), dt_out=0.001,
                                             max_bytes=1000), "GiB"),
    ("batch unknown plant", _batch(plant="dae"), "plant"),
    ("batch t_final text", lambda: simulate_batch(np.zeros((2, 5)), "2", reference=CircleReference()), "t_final"),
]


@pytest.mark.parametrize("call, needle", [c[1:] for c in API], ids=[c[0] for c in API])
def test_api_rejects_in_one_line(call, needle):
    with pytest.raises(NhtrackError) as info:
        call()
    assert isinstance(info.value, (ValueError, RuntimeError))
    msg = str(info.value)
    assert needle in msg and "\n" not in msg, msg


def test_corpus_size():
    """The closing note quotes these counts; keep them honest."""
    assert len(SIMULATE) + len(PATHS) >= 80 and len(API) >= 45
