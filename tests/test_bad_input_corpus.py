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

from nhtrack import (AUVParams, CallableReference, CircleReference, ConstrainedPlant, DAEPlant, EngineOptions,
                     GeometricController, Gains, NumbaReference, PlantOptions, PointReference,
                     IdasIntegrator, ReducedPlant, ScipyIntegrator, SplineReference, TerminalHold, compose,
                     register_controller, simulate, simulate_batch, simulate_fast)
from nhtrack.app.cli import main
from nhtrack.registry import CONTROLLERS
from tests.support import Raised, capped, main_capped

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
    "study_ctrl.toml": '[study]\nname = "x"\nt_final = 5.0\n[scenario]\ncontroller = "pid"\n',
    "study_ctrl_num.toml": '[study]\nname = "x"\nt_final = 5.0\n[scenario]\ncontroller = 3\n',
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
    "ctl_unknown.toml": "[controller]\nfoo = 1\n",
    "ctl_adapt.toml": "[controller.adaptation]\ngamma_r2 = -1.0\n",
    "ctl_adapt_key.toml": "[controller.adaptation]\ngamma = 1.0\n",
    "ctl_not_table.toml": "controller = 3\n",
    "ctl_eps.toml": "[controller]\neps = 0.0\n",
    "true_with_ctl.toml": "D_r = -2.0\n[controller]\neps = 0.1\n",
    "importexit.py": "import sys\nsys.exit(5)\n",
}

CIRCLE = ["simulate", "--scenario", "circle"]

# (id, argv without --out (added, pointing at an existing file), exit code, needle in the message)
SIMULATE = [
    ("unknown scenario", ["simulate", "--scenario", "nope"], 2, "--scenario: unknown reference 'nope'"),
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
    ("unknown plant", CIRCLE + ["--plant", "magic"], 2, "--plant: unknown plant 'magic'"),
    ("hold on a circle", CIRCLE + ["--terminal", "hold"], 2, "constant reference"),
    ("terminal-tol alone", CIRCLE + ["--terminal-tol", "0.1"], 2, "--terminal hold"),
    ("terminal-tol negative", ["simulate", "--scenario", "point", "--terminal", "hold", "--terminal-tol", "-1"], 2,
     "--terminal-tol"),
    ("params missing", CIRCLE + ["--params", "/no/such.toml"], 2, "does not exist"),
    ("params unknown key", CIRCLE + ["--params", "mass.toml"], 2, "'mass'"),
    ("params string", CIRCLE + ["--params", "mstr.toml"], 2, "AUVParams.m"),
    ("params boolean", CIRCLE + ["--params", "mbool.toml"], 2, "AUVParams.m"),
    ("params Izz zero", CIRCLE + ["--params", "izz0.toml"], 2, "AUVParams.Izz"),
    ("params broken TOML", CIRCLE + ["--params", "broken.toml"], 2, "not valid TOML"),
    ("params extra table", CIRCLE + ["--params", "extra.toml"], 2, "'other'"),
    ("params drag sign", CIRCLE + ["--params", "drag.toml"], 2, "drag_sign"),
    ("params directory", CIRCLE + ["--params", "."], 2, "is a directory"),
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
    ("unknown controller", CIRCLE + ["--controller", "pid"], 2, "--controller: unknown controller 'pid'"),
    ("controller case", CIRCLE + ["--controller", "Geometric"], 2, "--controller: unknown controller 'Geometric'"),
    ("controller empty", CIRCLE + ["--controller", ""], 2, "--controller: unknown controller ''"),
    ("controller without a name", CIRCLE + ["--controller"], 2, "--controller: expected one argument"),
    ("controller twice, one unknown", CIRCLE + ["--controller", "geometric", "--controller", "pid"], 2,
     "unknown controller 'pid'"),
    ("controller table, unknown key", CIRCLE + ["--controller", "robust", "--params", "ctl_unknown.toml"], 2,
     "takes no 'foo'"),
    ("controller table for the geometric law", CIRCLE + ["--params", "ctl_unknown.toml"], 2, "takes no 'foo'"),
    ("adaptation gain negative", CIRCLE + ["--controller", "robust", "--params", "ctl_adapt.toml"], 2,
     "Adaptation.gamma_r2"),
    ("adaptation key unknown", CIRCLE + ["--controller", "robust", "--params", "ctl_adapt_key.toml"], 2,
     "[controller.adaptation] has no 'gamma'"),
    ("controller not a table", CIRCLE + ["--controller", "robust", "--params", "ctl_not_table.toml"], 2,
     "must be a table ([controller])"),
    ("sideslip eps zero", CIRCLE + ["--controller", "sideslip", "--params", "ctl_eps.toml"], 2,
     "SideslipController.eps"),
    ("sideslip with the geometric gains", CIRCLE + ["--controller", "sideslip", "--gains", "2,5,25,10"], 2,
     "--gains"),
    ("plant params missing", CIRCLE + ["--plant-params", "nope.toml"], 2, "does not exist"),
    ("plant params with a controller table", CIRCLE + ["--plant-params", "true_with_ctl.toml"], 2,
     "belongs in --params"),
    ("plant params broken", CIRCLE + ["--plant-params", "broken.toml"], 2, "not valid TOML"),
    ("plant params bad value", CIRCLE + ["--plant-params", "izz0.toml"], 2, "Izz"),
]

# commands whose --out (or other path) is itself the bad input; (id, argv, exit code, needle)
PATHS = [
    ("out missing", CIRCLE, 2, "--out"),
    ("out directory missing", CIRCLE + ["--out", "/no/such/dir/x.csv"], 2, "does not exist"),
    ("out is a directory", CIRCLE + ["--out", "."], 2, "is a directory"),
    ("out is a device", CIRCLE + ["--out", "/dev/full"], 2, "not a regular file"),
    ("out in /proc", CIRCLE + ["--out", "/proc/x.csv"], 2, "cannot create 'x.csv' in '/proc'"),
    ("unknown command", ["frobnicate"], 2, "invalid choice"),
    ("unknown option", ["--bogus"], 2, "--bogus"),
    ("study file missing", ["study", "/no/such.toml"], 2, "does not exist"),
    ("study unknown key", ["study", "study_bad.toml"], 2, "'horizon'"),
    ("study broken TOML", ["study", "study_broken.toml"], 2, "not valid TOML"),
    ("study local-cluster zero", ["study", "study_bad.toml", "--local-cluster", "0"], 2, "--local-cluster"),
    ("study local-cluster fraction", ["study", "study_bad.toml", "--local-cluster", "2.5"], 2, "--local-cluster"),
    ("derive unknown system", ["derive", "nope"], 2, "invalid choice"),
    ("reproduce out is a file", ["reproduce", "--out", "mass.toml"], 2, "not a directory"),
    ("reproduce gains", ["reproduce", "--gains", "1,2"], 2, "--gains"),
    ("study unknown controller", ["study", "study_ctrl.toml"], 2, "[scenario] controller"),
    ("study controller not a name", ["study", "study_ctrl_num.toml"], 2, "[scenario] controller"),
    ("list extra argument", ["list", "controllers"], 2, "unrecognized arguments: controllers"),
    ("list two arguments", ["list", "plants", "references"], 2, "unrecognized arguments: plants references"),
    ("list with an option", ["list", "--out", "x.csv"], 2, "unrecognized arguments: --out x.csv"),
    ("list with a simulate option", ["list", "--controller", "geometric"], 2, "unrecognized arguments"),
    ("compare without out", ["compare"], 2, "--out"),
    ("compare with a controller table", ["compare", "--params", "ctl_eps.toml", "--out", "cmpx"], 2,
     "for nhtrack simulate"),
    ("reproduce with a controller table", ["reproduce", "--params", "ctl_eps.toml", "--out", "figx"], 2,
     "for nhtrack simulate"),
    ("compare unknown controller", ["compare", "--controllers", "pid", "--out", "cmpx"], 2,
     "compare controllers: 'pid'"),
    ("compare unknown scenario", ["compare", "--scenarios", "circle,mars", "--out", "cmpx"], 2,
     "compare scenarios: 'mars'"),
    ("compare repeated controller", ["compare", "--controllers", "dfl,dfl", "--out", "cmpx"], 2, "repeated"),
    ("compare empty controllers", ["compare", "--controllers", ",", "--out", "cmpx"], 2, "--controllers"),
    ("compare unknown mc scenario", ["compare", "--mc-scenarios", "moon", "--out", "cmpx"], 2,
     "compare mc_scenarios: 'moon'"),
    ("compare dae plant", ["compare", "--plant", "dae", "--out", "cmpx"], 2, "compare plant: 'dae'"),
    ("compare unknown plant", ["compare", "--plant", "boat", "--out", "cmpx"], 2, "compare plant: 'boat'"),
    ("compare spread too big", ["compare", "--mc-spread", "1.5", "--out", "cmpx"], 2, "compare mc_spread"),
    ("compare current formula alone", ["compare", "--current-expr", "0.1", "--out", "cmpx"], 2, "two formulas"),
    ("compare current formula unknown name", ["compare", "--current-expr", "a; 0", "--out", "cmpx"], 2,
     "unknown name 'a'"),
    ("simulate current and formula", ["simulate", "--scenario", "circle", "--current", "0.1,0", "--current-expr",
                                      "0.1; 0", "--out", "c.csv"], 2, "give one"),
    ("simulate current param alone", ["simulate", "--scenario", "circle", "--current-param", "w=1", "--out",
                                      "c.csv"], 2, "give --current-expr too"),
    ("simulate current param not a number", ["simulate", "--scenario", "circle", "--current-expr", "w; 0",
                                             "--current-param", "w=x", "--out", "c.csv"], 2, "is not a number"),
    ("simulate current not smooth", ["simulate", "--scenario", "circle", "--current-expr", "sqrt(t**2); 0",
                                     "--out", "c.csv"], 2, "not smooth"),
    ("simulate current not finite at 0", ["simulate", "--scenario", "circle", "--current-expr", "1/t; 0",
                                          "--out", "c.csv"], 2, "t = 0"),
    ("simulate terminal speed without hold", ["simulate", "--scenario", "point", "--terminal-speed", "0.05",
                                              "--out", "c.csv"], 2, "give --terminal hold too"),
    ("simulate terminal speed zero", ["simulate", "--scenario", "point", "--terminal", "hold", "--terminal-speed",
                                      "0", "--out", "c.csv"], 2, "--terminal-speed"),
    ("compare spread negative", ["compare", "--mc-spread", "-0.1", "--out", "cmpx"], 2, "compare mc_spread"),
    ("compare mc runs fraction", ["compare", "--mc-runs", "2.5", "--out", "cmpx"], 2, "--mc-runs"),
    ("compare mc runs negative", ["compare", "--mc-runs", "-3", "--out", "cmpx"], 2, "compare mc_runs"),
    ("compare workers zero", ["compare", "--workers", "0", "--out", "cmpx"], 2, "--workers"),
    ("compare t-final zero", ["compare", "--t-final", "0", "--out", "cmpx"], 2, "--t-final"),
    ("compare sway factor nan", ["compare", "--sway-factor", "nan", "--out", "cmpx"], 2, "--sway-factor"),
    ("compare bad params", ["compare", "--params", "mass.toml", "--out", "cmpx"], 2, "mass"),
    ("compare out is a file", ["compare", "--out", "mass.toml", "--mc-runs", "0"], 2, "not a directory"),
    ("compare gains", ["compare", "--gains", "1,2,3,4", "--out", "cmpx"], 2, "unrecognized arguments"),
    ("compare mc runs huge", ["compare", "--mc-runs", "1e12", "--out", "cmpx"], 2, "compare mc_runs"),
    ("compare workers huge", ["compare", "--workers", "1e6", "--out", "cmpx"], 2, "compare workers"),
    ("compare transient after the horizon", ["compare", "--t-final", "5", "--out", "cmpx"], 2,
     "compare t_transient (10 s) must be below the shortest horizon (5 s)"),
    ("compare mc scenario not compared", ["compare", "--scenarios", "circle", "--mc-scenarios", "point",
                                          "--out", "cmpx"], 2, "not among the scenarios"),
    ("compare current absurd", ["compare", "--current", "1e300", "--out", "cmpx"], 2, "compare current"),
    ("compare horizon absurd", ["compare", "--t-final", "1e9", "--out", "cmpx"], 2, "compare t_final"),
    ("compare sway factor absurd", ["compare", "--sway-factor", "1e300", "--out", "cmpx"], 2, "compare sway_factor"),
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
def test_simulate_rejects_and_keeps_the_output_file(workdir, argv, code, needle):
    out = workdir / "out.csv"
    out.write_text(SENTINEL)
    rc, _, err = main_capped([*argv, "--out", str(out)])
    _one_line_error(rc, err, code, needle)
    assert out.read_text() == SENTINEL                   # nothing is lost
    assert sorted(p.name for p in workdir.iterdir()) == sorted([*FILES, "out.csv", "__pycache__"]
                                                               if (workdir / "__pycache__").exists()
                                                               else [*FILES, "out.csv"])


@pytest.mark.parametrize("argv, code, needle", [c[1:] for c in PATHS], ids=[c[0] for c in PATHS])
def test_paths_and_commands_rejected(workdir, argv, code, needle):
    rc, _, err = main_capped(argv)
    _one_line_error(rc, err, code, needle)
    assert not (workdir / "cmpx").exists()               # a refused compare leaves no folder


def test_a_bare_command_prints_the_usage(capsys):
    assert main([]) == 0
    out = capsys.readouterr().out
    assert "simulate" in out and "study" in out and "exit codes" in out


# -- the API: (id, call, exception class, needle) ---------------------------------------------------
_M = AUVParams().m


def _loop(plant=None, reference=None, options=None, **controller):
    """The batch's closed loop (built when the entry runs: no compile, no file at import)."""
    return compose(plant or ReducedPlant(), GeometricController(**controller), reference or CircleReference(),
                   options)


def _batch(rows=None, loop=_loop, x0=None, t_final=1.0, **kw):
    """A batch of two runs of ``loop()``; ``rows(loop)`` gives its per-run parameters (``args``)."""
    def call():
        lp = loop()
        args = rows(lp) if callable(rows) else rows
        return simulate_batch(lp, np.zeros((2, 5)) if x0 is None else x0, t_final, args=args,
                              **{"dt_out": 0.5, **kw})
    return call


def _edited(field, run, value):
    """``loop.records(n=2)`` with ``args["options"][field][run] = value`` (a record edited field by field)."""
    def rows(lp):
        A = lp.records(n=2)
        A["options"][field][run] = value
        return A
    return rows


def _point_hold_loop():
    return _loop(reference=PointReference(), terminal=TerminalHold())


def _line(t):
    return (t, 1.0), (1.0, 0.0), (0.0, 0.0), (0.0, 0.0)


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
    # a batch's per-run parameters: rows of loop.args_for(plant=..., controller=...) built from checked
    # components, or loop.records(...) (0.1: packed arrays plant_params, controller_params, gains, terminal_tol)
    ("batch negative mass", _batch(lambda lp: [lp.args_for(plant=ReducedPlant(AUVParams(m=-_M))), lp.args]),
     "AUVParams.m"),
    ("batch negative model mass",
     _batch(lambda lp: [lp.args_for(controller=GeometricController(model=AUVParams(m=-_M))), lp.args]),
     "AUVParams.m"),
    ("batch params columns", _batch(lambda lp: _loop(plant=ConstrainedPlant()).records(n=2)),
     "args must be loop.records"),
    ("batch negative gain", _batch(lambda lp: [lp.args_for(controller=GeometricController(Gains(k2=-1))), lp.args]),
     "Gains.k2"),
    ("batch zero K1", _batch(lambda lp: [lp.args_for(controller=GeometricController(Gains(k1=[[0, 0], [0, 0]]))),
                                         lp.args]), "Gains.k1 must be positive definite"),
    ("batch gains as text", _batch("fast"), "args must be loop.records"),
    ("batch terminal_tol length", _batch(lambda lp: lp.records(n=3)), "args has 3 rows for N = 2 runs"),
    ("batch row list length", _batch(lambda lp: [lp.args] * 3), "args has 3 rows for N = 2 runs"),
    ("batch terminal_tol text",
     _batch(lambda lp: [lp.args_for(controller=GeometricController(terminal=TerminalHold(tol="x"))), lp.args],
            loop=_point_hold_loop), "TerminalHold.tol"),
    ("batch release",
     _batch(lambda lp: [lp.args_for(controller=GeometricController(terminal=TerminalHold(release=0.5))), lp.args],
            loop=_point_hold_loop), "TerminalHold.release"),
    ("batch too big", _batch(x0=np.zeros((10, 5)), t_final=10.0, dt_out=0.001, max_bytes=1000), "GiB"),
    ("batch unknown plant", _batch(loop=lambda: _loop(plant=DAEPlant())), "plant 'dae' is a DAE"),
    ("batch t_final text", _batch(t_final="2", dt_out=0.01), "t_final"),
    ("batch without t_final", _batch(t_final=None), "t_final"),
    ("batch row of another plant", _batch(lambda lp: [lp.args_for(plant=ConstrainedPlant()), lp.args]),
     "a batch row's plant must be a ReducedPlant"),
    ("batch row not a component", _batch(lambda lp: [lp.args_for(plant=3), lp.args]), "a batch row's plant"),
    ("batch row options type", _batch(lambda lp: [lp.args_for(options={"tau": 0.1}), lp.args]),
     "options must be a PlantOptions"),
    ("batch row lag on a loop without", _batch(lambda lp: [lp.args_for(options=PlantOptions(tau=0.1)), lp.args]),
     "compose(..., lag=True)"),
    ("batch row limits on a loop without",
     _batch(lambda lp: [lp.args_for(options=PlantOptions(u_max=3.0)), lp.args]), "compose(..., limits=True)"),
    ("batch record u_max negative", _batch(_edited("u_max", 1, -1.0), loop=lambda: _loop(options=PlantOptions(
        u_max=20.0))), "args['options']['u_max'] of run 1"),
    ("batch record seed fraction", _batch(_edited("seed", 0, 1.5), loop=lambda: _loop(options=PlantOptions(
        noise_q=0.01))), "args['options']['seed'] of run 0"),
    ("batch record tau nan", _batch(_edited("tau", 0, math.nan), loop=lambda: _loop(options=PlantOptions(tau=0.1))),
     "args['options']['tau'] of run 0"),
    ("batch of a plant, not a loop",
     lambda: simulate_batch(ReducedPlant(), np.zeros((2, 5)), 1.0), "needs a ClosedLoop"),
    ("batch x0 one row", _batch(x0=np.zeros(5)), "x0 must be a 2-D array"),
    ("batch x0 short rows", _batch(x0=np.zeros((2, 3))), "x0"),
    ("batch x0 text", _batch(x0="abc"), "x0"),
    ("batch of a Python callable", _batch(loop=lambda: _loop(reference=CallableReference(_line))),
     "cannot be compiled"),
    # -- 0.2: composition, components by name, the engine's paths
    ("compose options type", lambda: compose(ReducedPlant(), GeometricController(), CircleReference(), "fast"),
     "options must be a PlantOptions"),
    ("compose not a controller", lambda: compose(ReducedPlant(), 3, CircleReference()), "controller protocol"),
    ("compose not a plant", lambda: compose("auv", GeometricController(), CircleReference()), "plant protocol"),
    ("compose hold on a circle", lambda: compose(ReducedPlant(), GeometricController(terminal=TerminalHold()),
                                                 CircleReference()), "constant reference"),
    ("compose noise on a plant without it", lambda: _loop(options=PlantOptions(noise_q=0.1)).args_for(
        options=PlantOptions(u_max=3.0)), "compose(..., limits=True)"),
    ("controller model type", lambda: GeometricController(model=3), "GeometricController.model"),
    ("registry unknown controller", lambda: CONTROLLERS.create("pid"), "unknown controller 'pid'"),
    ("register a name with a space", lambda: register_controller("my law", lambda **kw: None),
     "a controller name must be a word"),
    ("register a taken name", lambda: register_controller("geometric", lambda **kw: None), "registered already"),
    ("register a non-callable", lambda: register_controller("not_callable_xyz", 3), "callable factory"),
    ("numba reference not a function", lambda: NumbaReference(3, ()), "NumbaReference"),
    ("engine h negative", lambda: EngineOptions(h=-1), "EngineOptions.h"),
    ("engine h infinite", lambda: EngineOptions(h=math.inf), "EngineOptions.h"),
    ("engine on a Python callable",
     lambda: simulate_fast(ReducedPlant(), GeometricController(), CallableReference(_line), [0] * 5, 1.0),
     "cannot be compiled"),
    ("engine on a DAE plant", lambda: simulate_fast(DAEPlant(), GeometricController(), CircleReference(), [0] * 5,
                                                    1.0), "is a DAE"),
    ("DAE plant with EngineOptions", _sim(plant=DAEPlant(), integrator=EngineOptions()), "IdasIntegrator"),
    ("ODE plant with IDAS", _sim(integrator=IdasIntegrator()), "ScipyIntegrator or EngineOptions"),
]


@pytest.mark.parametrize("call, needle", [c[1:] for c in API], ids=[c[0] for c in API])
def test_api_rejects_in_one_line(call, needle):
    with pytest.raises(Raised) as info:
        capped(call)
    e = info.value
    assert "NhtrackError" in e.mro and (e.value_error or e.runtime_error), e
    assert needle in e.message and "\n" not in e.message, e.message


def test_corpus_size():
    """The closing note quotes these counts; keep them honest."""
    assert len(SIMULATE) + len(PATHS) >= 80 and len(API) >= 45
