"""The bad-input corpus, second part: the surfaces added since issue 10 (``compare``, ``animate``,
``--config``, ``[controller]`` tables, formulas and their parameters, study files, params files) and the
files a user may hand nhtrack that are not what they seem (devices, FIFOs, huge or growing files).

Every entry runs in a child process with a memory cap (1 GiB above the test process) and a time cap
(:func:`tests.support.capped`), so that a read without a bound fails the entry instead of the machine. It
checks the exit code, one line on stderr, no traceback, the field named, and that an existing output
file is byte-for-byte intact (and no new file appeared).
"""
import os

import numpy as np
import pytest

from nhtrack import (AUVParams, CircleReference, ExpressionReference, GeometricController, Gains, PlantOptions,
                     PointReference, ReducedPlant, ScipyIntegrator, TerminalHold, compose, differentiate, simulate)
from nhtrack.protocols import Controller, Reference
from tests.support import Raised, capped, main_capped

SENTINEL = b"precious user data\n"
RUN_CSV = "t,q1,q2,q3,e1x,e1y,ubar1,ubar2\n0,0,0,0,-5,0,1,0\n0.1,0.1,0,0,-4.9,0.1,1,0\n0.2,0.2,0,0.1,-4.8,0.2,1,0\n"

#: files the entries name (text, or bytes)
FILES = {
    "run.csv": RUN_CSV,
    "one_row.csv": "t,q1,q2,q3,e1x,e1y\n0,0,0,0,1,1\n",
    "nan.csv": "t,q1,q2,q3,e1x,e1y\n0,0,0,0,1,1\n0.1,nan,0,0,1,1\n",
    "back.csv": "t,q1,q2,q3,e1x,e1y\n0,0,0,0,1,1\n-0.1,0,0,0,1,1\n",
    "cols.csv": "t,x,y\n0,0,0\n1,1,1\n",
    "ragged.csv": "t,q1,q2,q3,e1x,e1y\n0,0,0,0,1,1\n0.1,0,0\n",
    "words.csv": "t,q1,q2,q3,e1x,e1y\n0,0,0,0,1,1\n0.1,zero,0,0,1,1\n",
    "empty.csv": "",
    "binary.csv": b"\x89PNG\r\n\x1a\n\x00\xff\xfe",
    "empty.toml": "",
    "binary.toml": b"\xff\xfe\x00\x01",
    "broken.toml": "t_final = = 3\n",
    "ok_params.toml": "m = 3.0\n",
    "params_ctl.toml": "[controller]\neps = 0.2\n",
}
for field in ("m", "l", "Izz", "X_udot", "N_rdot", "D_u", "D_r"):
    # zero is a legal added mass or drag; a mass, a length and an inertia must be positive
    bad = (("zero", "0.0"),) if field in ("m", "l", "Izz") else (("neg_huge", "-1e300"),)
    for tag, value in (*bad, ("text", '"3"'), ("bool", "true"), ("nan", "nan"), ("inf", "inf")):
        FILES[f"p_{field}_{tag}.toml"] = f"{field} = {value}\n"
FILES["p_unknown.toml"] = "mass = 3.0\n"
FILES["p_drag.toml"] = 'drag_sign = "up"\n'
FILES["p_table.toml"] = "[auv]\nm = 3.0\n[other]\nx = 1\n"
FILES["p_array.toml"] = "m = [3.0]\n"

# -- controller tables: (law, [controller] text, needle) ---------------------------------------------------
CONTROLLER_TABLES = [
    ("geometric", "foo = 1", "foo"),
    ("robust", "foo = 1", "foo"),
    ("robust", "[controller.observer]\nl1 = -1.0", "observer"),
    ("robust", "[controller.observer]\nbogus = 1.0", "bogus"),
    ("robust", "[controller.adaptation]\ngamma_r1 = -1.0", "gamma_r1"),
    ("robust", "[controller.adaptation]\ngamma_k2 = nan", "gamma_k2"),
    ("robust", "[controller.adaptation]\nkappa_min = 2.0\nkappa_max = 1.0", "kappa"),
    ("robust", "[controller.adaptation]\nlayer = 1.5", "layer"),
    ("robust", "[controller.adaptation]\nrho_max = -1.0", "rho_max"),
    ("robust", 'adaptation = "fast"', "adaptation"),
    ("robust", "observer = 3", "observer"),
    ("robust", "c0 = [1.0]", "c0"),
    ("sideslip", "eps = 0.0", "eps"),
    ("sideslip", "eps = -0.5", "eps"),
    ("sideslip", 'eps = "x"', "eps"),
    ("sideslip", "p1 = 0.0", "p1"),
    ("sideslip", "p2 = -1.0", "p2"),
    ("sideslip", "gain = 1.0", "gain"),
    ("sideslip", "[controller.observer]\nl2 = nan", "observer"),
    ("nmpc", "horizon = 0", "horizon"),
    ("nmpc", "horizon = 2.5", "horizon"),
    ("nmpc", "sample_time = 0.0", "sample_time"),
    ("nmpc", "sample_time = 100.0", "sample_time"),
    ("nmpc", "u_max = -1.0", "u_max"),
    ("nmpc", "delta_max = 3.0", "delta_max"),
    ("nmpc", "max_iter = 0", "max_iter"),
    ("nmpc", "w_e = -1.0", "w_e"),
    ("nmpc", "substeps = 0", "substeps"),
    ("nmpc", "tol = 0.0", "tol"),
    ("nmpc", "umax = 40.0", "umax"),
]
for law in ("kanayama", "samson", "dfl", "backstepping"):
    CONTROLLER_TABLES += [(law, "bogus = 1.0", "bogus"), (law, 'k1 = "x"', law.capitalize()[:3].lower()),
                          (law, "k1 = -1.0", "k1"), (law, "k1 = nan", "k1")]
for i, (law, text, _) in enumerate(CONTROLLER_TABLES):
    FILES[f"ctl{i}.toml"] = "[controller]\n" + text + "\n" if not text.startswith("[") else text + "\n"

# -- run configs: (name, text, needle) ----------------------------------------------------------------
CONFIGS = [
    ("cfg_unknown", 'scenario = "circle"\nhorizon = 3\nout = "c.csv"', "'horizon'"),
    ("cfg_gains_text", 'scenario = "circle"\ngains = "a,b,c,d"\nout = "c.csv"', "gains"),
    ("cfg_gains_count", 'scenario = "circle"\ngains = [1.0, 2.0]\nout = "c.csv"', "gains"),
    ("cfg_x0_count", 'scenario = "circle"\nx0 = [1.0]\nout = "c.csv"', "x0"),
    ("cfg_t_text", 'scenario = "circle"\nt_final = "long"\nout = "c.csv"', "t_final"),
    ("cfg_t_neg", 'scenario = "circle"\nt_final = -1.0\nout = "c.csv"', "t_final"),
    ("cfg_t_bool", 'scenario = "circle"\nt_final = true\nout = "c.csv"', "t_final"),
    ("cfg_plant", 'scenario = "circle"\nplant = "boat"\nout = "c.csv"', "plant"),
    ("cfg_controller", 'scenario = "circle"\ncontroller = 3\nout = "c.csv"', "controller"),
    ("cfg_integrator", 'scenario = "circle"\nintegrator = "euler"\nout = "c.csv"', "integrator"),
    ("cfg_rtol", 'scenario = "circle"\nrtol = 0.0\nout = "c.csv"', "rtol"),
    ("cfg_out_number", 'scenario = "circle"\nout = 3', "out"),
    ("cfg_out_missing", 'scenario = "circle"', "--out"),
    ("cfg_params_number", 'scenario = "circle"\nparams = 3\nout = "c.csv"', "params"),
    ("cfg_params_bad", 'scenario = "circle"\nout = "c.csv"\n[params]\nm = -1.0', "m"),
    ("cfg_params_missing", 'scenario = "circle"\nparams = "nope.toml"\nout = "c.csv"', "does not exist"),
    ("cfg_expr_one", 'reference_expr = ["t"]\nout = "c.csv"', "reference_expr"),
    ("cfg_expr_bad", 'reference_expr = ["t", "__import__(1)"]\nout = "c.csv"', "__import__"),
    ("cfg_param_number", 'reference_expr = ["a*t", "0"]\nreference_param = 3\nout = "c.csv"', "reference_param"),
    ("cfg_param_text", 'reference_expr = ["a*t", "0"]\nreference_param = { a = "x" }\nout = "c.csv"', "reference_param"),
    ("cfg_two_sources", 'scenario = "circle"\nreference_expr = ["t", "0"]\nout = "c.csv"', "both given"),
    ("cfg_animate_number", 'scenario = "circle"\nanimate = 5\nout = "c.csv"', "animate"),
    ("cfg_fps_zero", 'scenario = "circle"\nanimate = "c.gif"\nfps = 0.0\nout = "c.csv"', "fps"),
    ("cfg_noise_count", 'scenario = "circle"\nnoise = [1.0]\nout = "c.csv"', "noise"),
    ("cfg_current_count", 'scenario = "circle"\ncurrent = [1.0, 2.0, 3.0]\nout = "c.csv"', "current"),
    ("cfg_seed_neg", 'scenario = "circle"\nnoise = [0.01, 0.0, 0.0, 0.0]\nseed = -1\nout = "c.csv"', "seed"),
    ("cfg_seed_frac", 'scenario = "circle"\nnoise = [0.01, 0.0, 0.0, 0.0]\nseed = 1.5\nout = "c.csv"', "seed"),
    ("cfg_terminal", 'scenario = "point"\nterminal = "stop"\nout = "c.csv"', "terminal"),
    ("cfg_max_steps", 'scenario = "circle"\nmax_steps = 0\nout = "c.csv"', "max_steps"),
    ("cfg_dt_out", 'scenario = "circle"\ndt_out = 0.0\nout = "c.csv"', "dt_out"),
    ("cfg_tracking", 'scenario = "circle"\ntracking_tol = -1.0\nout = "c.csv"', "tracking_tol"),
    ("cfg_u_max", 'scenario = "circle"\nu_max = 0.0\nout = "c.csv"', "u_max"),
    ("cfg_tau", 'scenario = "circle"\ntau = -1.0\nout = "c.csv"', "tau"),
    ("cfg_flag", 'scenario = "circle"\ndifferentiate = "yes"\nout = "c.csv"', "differentiate"),
    ("cfg_help", 'scenario = "circle"\nno_progress = true\nout = "c.csv"', "command-line option"),
    ("cfg_twice", 'scenario = "circle"\nt_final = 3.0\nt-final = 4.0\nout = "c.csv"', "given twice"),
    ("cfg_list_text", 'scenario = "circle"\ngains = ["a", "b", "c", "d"]\nout = "c.csv"', "gains"),
    ("cfg_nested", 'scenario = "circle"\nx0 = [[0.0, 0.0, 0.0, 0.0, 0.0]]\nout = "c.csv"', "x0"),
    ("cfg_broken", "scenario = = 1", "not valid TOML"),
    ("cfg_empty", "", "give the reference"),
]
for name, text, _ in CONFIGS:
    FILES[name + ".toml"] = text + "\n"

# -- study files: (name, text, needle) -----------------------------------------------------------------
_S = '[study]\nname = "s"\nt_final = 5.0\n'
STUDIES = [
    ("st_no_study", '[scenario]\nreference = "circle"', "[study]"),
    ("st_unknown_section", _S + "[other]\nx = 1", "other"),
    ("st_name_missing", '[study]\nt_final = 5.0', "name"),
    ("st_name_number", '[study]\nname = 3\nt_final = 5.0', "name"),
    ("st_t_zero", '[study]\nname = "s"\nt_final = 0.0', "t_final"),
    ("st_t_text", '[study]\nname = "s"\nt_final = "x"', "t_final"),
    ("st_t_nan", '[study]\nname = "s"\nt_final = nan', "t_final"),
    ("st_n_zero", _S + 'design = "random"\nn = 0\n[vary]\n"x0.q3" = { range = [-1.0, 1.0] }', "n"),
    ("st_n_huge", _S + 'design = "random"\nn = 1000000000000\n[vary]\n"x0.q3" = { range = [-1.0, 1.0] }', "n"),
    ("st_chunk_zero", _S + "chunk = 0", "chunk"),
    ("st_design", _S + 'design = "sobol"', "design"),
    ("st_grid_no_n", _S + 'design = "grid"\n[vary]\n"x0.q3" = { range = [-1.0, 1.0] }', "n"),
    ("st_vary_unknown", _S + '[vary]\n"x0.q9" = { values = [1.0] }', "x0.q9"),
    ("st_vary_plant", _S + '[vary]\n"plant.mass" = { values = [0.1] }', "mass"),
    ("st_vary_reversed", _S + 'design = "grid"\n[vary]\n"x0.q3" = { range = [1.0, -1.0], n = 3 }', "range"),
    ("st_vary_nan", _S + '[vary]\n"x0.q3" = { values = [nan] }', "x0.q3"),
    ("st_vary_empty", _S + '[vary]\n"x0.q3" = { values = [] }', "x0.q3"),
    ("st_vary_text", _S + '[vary]\n"x0.q3" = { values = ["a"] }', "x0.q3"),
    ("st_vary_normal", _S + 'design = "random"\nn = 4\n[vary]\n"x0.q3" = { normal = [0.0, -1.0] }', "normal"),
    ("st_vary_log", _S + 'design = "grid"\n[vary]\n"x0.q1" = { range = [-1.0, 1.0], n = 3, log = true }', "log"),
    ("st_vary_two", _S + '[vary]\n"x0.q3" = { values = [1.0], range = [0.0, 1.0] }', "x0.q3"),
    ("st_ref", _S + '[scenario]\nreference = "spiral"', "spiral"),
    ("st_ref_expr", _S + '[scenario]\nreference = { expr = ["t", "open(1)"] }', "open"),
    ("st_ref_param", _S + '[scenario]\nreference = { expr = ["a*t", "0"], params = { a = 1.0 } }\n[vary]\n"reference.b" = { values = [1.0] }', "reference.b"),
    ("st_ref_param_inf", _S + '[scenario]\nreference = { expr = ["1/a", "0"], params = { a = 1.0 } }\n[vary]\n"reference.a" = { values = [0.0] }', "reference.a"),
    ("st_plant", _S + '[scenario]\nplant = "boat"', "plant"),
    ("st_plant_dae", _S + '[scenario]\nplant = "dae"', "plant"),
    ("st_engine_rtol", _S + "[engine]\nrtol = 0.0", "rtol"),
    ("st_engine_method", _S + '[engine]\nmethod = "euler"', "method"),
    ("st_engine_key", _S + "[engine]\nsteps = 3", "steps"),
    ("st_plot_type", _S + '[[plot]]\ntype = "pie"', "pie"),
    ("st_plot_metric", _S + '[[plot]]\ntype = "histogram"\nmetric = "speed"', "speed"),
    ("st_plot_x", _S + '[[plot]]\ntype = "line"\nx = "x0.q7"', "x0.q7"),
    ("st_plot_file", _S + '[[plot]]\ntype = "histogram"\nmetric = "rms_e1"\nfile = "../up.png"', "plain file name"),
    ("st_plot_suffix", _S + '[[plot]]\ntype = "histogram"\nmetric = "rms_e1"\nfile = "up.txt"', ".png"),
    ("st_plot_agg", _S + '[[plot]]\ntype = "histogram"\nmetric = "rms_e1"\nagg = "mode"', "mode"),
    ("st_tol", _S + "tol = 0.0", "tol"),
    ("st_transient", _S + "t_transient = 10.0", "t_transient"),
    ("st_dt_out", _S + "dt_out = 0.0", "dt_out"),
    ("st_gains", _S + '[scenario]\ngains = [1.0, 2.0]', "gains"),
    ("st_x0", _S + '[scenario]\nx0 = [0.0, 0.0]', "x0"),
    ("st_controller_opts", _S + '[scenario]\ncontroller = "sideslip"\n[controller]\neps = 0.0', "eps"),
    ("st_seed", _S + "seed = -3", "seed"),
    ("st_array_section", '[[study]]\nname = "s"', "study"),
]
for name, text, _ in STUDIES:
    FILES[name + ".toml"] = text + "\n"


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    for name, text in FILES.items():
        data = text if isinstance(text, bytes) else text.encode()
        (tmp_path / name).write_bytes(data)
    os.mkfifo(tmp_path / "fifo")
    with open(tmp_path / "sparse.toml", "wb") as fh:             # 2 MiB of nothing, read in no time
        fh.truncate(2 << 20)
    with open(tmp_path / "sparse.csv", "wb") as fh:              # 600 MiB, over the CSV limit
        fh.truncate(600 << 20)
    (tmp_path / "keep.csv").write_bytes(SENTINEL)
    (tmp_path / "keep.gif").write_bytes(SENTINEL)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _fingerprint(path):
    """A file's bytes; for the sparse giants, their size and modification time (read them: 300 MiB)."""
    st = path.stat()
    return (st.st_size, st.st_mtime_ns) if st.st_size > (1 << 20) else path.read_bytes()


def _names(d):
    return sorted(p.name for p in d.iterdir())


def refused(workdir, argv, needle, code=2, keep=()):
    """``argv`` exits with ``code`` and one line naming ``needle``, no traceback, every file as it was."""
    before = {n: _fingerprint(workdir / n) for n in _names(workdir) if (workdir / n).is_file() and n != "fifo"}
    rc, _, err = main_capped(argv)
    assert rc == code, err
    assert err.startswith("nhtrack: error:") and err.count("\n") == 1, err
    assert needle in err and "Traceback" not in err, err
    after = _names(workdir)
    assert after == sorted([*before, "fifo"]), f"new files: {sorted(set(after) - set(before) - {'fifo'})}"
    for n, data in before.items():
        assert _fingerprint(workdir / n) == data, f"{n} changed"


# -- files that are not what they seem, on every option that reads one ----------------------------------
UNREADABLE = [("/dev/zero", "character device"), ("/dev/urandom", "character device"), ("fifo", "FIFO"),
              (".", "directory"), ("missing.toml", "does not exist"), ("sparse.toml", "limit of 1 MiB"),
              ("binary.toml", "UTF-8"), ("empty.csv", "")]
READERS = [
    ("--params", lambda f: ["simulate", "--scenario", "circle", "--params", f, "--out", "keep.csv"], "--params"),
    ("--plant-params", lambda f: ["simulate", "--scenario", "circle", "--plant-params", f, "--out", "keep.csv"],
     "--plant-params"),
    ("--config", lambda f: ["simulate", "--config", f, "--out", "keep.csv"], "--config"),
    ("compare --params", lambda f: ["compare", "--params", f, "--out", "cmpx"], "--params"),
    ("reproduce --params", lambda f: ["reproduce", "--params", f, "--out", "figx"], "--params"),
    ("study", lambda f: ["study", f, "--out", "keep.parquet"], "study file"),
]
FILE_CASES = [(f"{what} {f}", make(f), f"{label}" if not says else says)
              for what, make, label in READERS for f, says in UNREADABLE if f != "empty.csv"]
FILE_CASES += [(f"animate {f}", ["animate", f, "--out", "a.gif"], says)
               for f, says in [("/dev/zero", "character device"), ("/dev/urandom", "character device"),
                               ("fifo", "FIFO"), (".", "directory"), ("missing.csv", "does not exist"),
                               ("sparse.csv", "limit of 512 MiB"), ("binary.csv", "not a text CSV"),
                               ("empty.csv", "is empty"), ("one_row.csv", "at least 2"), ("nan.csv", "non-finite"),
                               ("back.csv", "increasing"), ("cols.csv", "no column 'q1'"),
                               ("ragged.csv", "line 3"), ("words.csv", "'zero'")]]


@pytest.mark.parametrize("argv, needle", [c[1:] for c in FILE_CASES], ids=[c[0] for c in FILE_CASES])
def test_every_reader_refuses_what_is_not_a_small_regular_file(workdir, argv, needle):
    refused(workdir, argv, needle)


# -- animate and simulate --animate: options and output paths ---------------------------------------------
BAD_NUMBERS = ["0", "-1", "nan", "inf", "abc", "", "1e300"]
ANIMATE = [(f"animate --{opt} {v!r}", ["animate", "run.csv", "--out", "a.gif", f"--{opt}", v], f"--{opt}")
           for opt in ("fps", "speed", "every", "dpi") for v in BAD_NUMBERS if not (opt == "speed" and v == "1e300")]
ANIMATE += [("animate --every 2.5", ["animate", "run.csv", "--out", "a.gif", "--every", "2.5"], "--every"),
            ("animate --dpi 19", ["animate", "run.csv", "--out", "a.gif", "--dpi", "19"], "--dpi"),
            ("animate --dpi 401", ["animate", "run.csv", "--out", "a.gif", "--dpi", "401"], "--dpi"),
            ("animate --fps 1000", ["animate", "run.csv", "--out", "a.gif", "--fps", "1000"], "--fps"),
            ("animate --fps 0.001", ["animate", "run.csv", "--out", "a.gif", "--fps", "0.001"], "--fps"),
            ("animate out txt", ["animate", "run.csv", "--out", "a.txt"], "--out"),
            ("animate out no suffix", ["animate", "run.csv", "--out", "a"], "--out"),
            ("animate out device", ["animate", "run.csv", "--out", "/dev/full"], "not a regular file"),
            ("animate out directory", ["animate", "run.csv", "--out", "."], "directory"),
            ("animate out missing dir", ["animate", "run.csv", "--out", "no/such/a.gif"], "does not exist"),
            ("animate out in /proc", ["animate", "run.csv", "--out", "/proc/a.gif"], "cannot create"),
            ("animate without out", ["animate", "run.csv"], "--out"),
            ("animate two csvs", ["animate", "run.csv", "run.csv", "--out", "a.gif"], "unrecognized")]
SIM_ANIMATE = [(f"simulate --animate --{opt} {v!r}", ["simulate", "--scenario", "circle", "--out", "keep.csv",
                                                    "--animate", "keep.gif", f"--{opt}", v], f"--{opt}")
               for opt in ("fps", "every", "dpi") for v in ("0", "nan", "abc")]
SIM_ANIMATE += [
    ("simulate --fps without --animate", ["simulate", "--scenario", "circle", "--out", "keep.csv", "--fps", "10"],
     "--animate"),
    ("simulate --animate txt", ["simulate", "--scenario", "circle", "--out", "keep.csv", "--animate", "k.txt"],
     "--animate"),
    ("simulate --animate device", ["simulate", "--scenario", "circle", "--out", "keep.csv", "--animate",
                                   "/dev/full"], "not a regular file"),
    ("simulate --animate = --out", ["simulate", "--scenario", "circle", "--out", "keep.csv", "--animate",
                                    "keep.csv"], "--animate"),
    ("simulate --save-config device", ["simulate", "--scenario", "circle", "--out", "keep.csv", "--save-config",
                                       "/dev/full"], "--save-config"),
    ("simulate --save-config directory", ["simulate", "--scenario", "circle", "--out", "keep.csv",
                                          "--save-config", "."], "--save-config"),
    ("simulate --save-config = --out", ["simulate", "--scenario", "circle", "--out", "keep.csv", "--save-config",
                                        "keep.csv"], "same file"),
    ("simulate --save-config = sidecar", ["simulate", "--scenario", "circle", "--out", "keep.csv", "--save-config",
                                          "keep.csv.toml"], "same file"),
    ("simulate --save-config missing dir", ["simulate", "--scenario", "circle", "--out", "keep.csv",
                                            "--save-config", "no/such/r.toml"], "does not exist"),
    ("reproduce --fps without --animate", ["reproduce", "--out", "figx", "--fps", "10"], "--animate"),
    ("reproduce --animate --dpi", ["reproduce", "--out", "figx", "--animate", "--dpi", "5"], "--dpi"),
    ("reproduce out device", ["reproduce", "--out", "/dev/full"], "not a directory"),
]


@pytest.mark.parametrize("argv, needle", [c[1:] for c in ANIMATE + SIM_ANIMATE],
                         ids=[c[0] for c in ANIMATE + SIM_ANIMATE])
def test_animation_options_name_themselves(workdir, argv, needle):
    refused(workdir, argv, needle)


# -- params files, [controller] tables, configs, studies ------------------------------------------------
PARAMS = [(f"params {n}", ["simulate", "--scenario", "circle", "--params", n, "--out", "keep.csv"],
           n.split("_")[1] if n.count("_") >= 2 else "") for n in FILES if n.startswith("p_")]
PARAMS = [(i, a, ("drag_sign" if "drag" in i else "mass" if "unknown" in i else "other" if "table" in i
                  else "m" if "array" in i else needle)) for i, a, needle in PARAMS]
CONTROLLERS = [(f"[controller] {law}: {text.splitlines()[-1]}", ["simulate", "--scenario", "circle", "--controller",
                law, "--params", f"ctl{i}.toml", "--out", "keep.csv"], needle)
               for i, (law, text, needle) in enumerate(CONTROLLER_TABLES)]
CONFIG_CASES = [(f"--config {n}", ["simulate", "--config", f"{n}.toml"], needle) for n, _, needle in CONFIGS]
STUDY_CASES = [(f"study {n}", ["study", f"{n}.toml", "--out", "keep.parquet"], needle) for n, _, needle in STUDIES]


@pytest.mark.parametrize("argv, needle", [c[1:] for c in PARAMS + CONTROLLERS + CONFIG_CASES + STUDY_CASES],
                         ids=[c[0] for c in PARAMS + CONTROLLERS + CONFIG_CASES + STUDY_CASES])
def test_files_with_bad_content_name_the_key(workdir, argv, needle):
    refused(workdir, argv, needle)


# -- formulas and their parameters -------------------------------------------------------------------------
FORMULAS = [
    ("t", "two formulas"), ("t; 0; 1", "two formulas"), ("; 0", "X"), ("__import__('os'); 0", "__import__"),
    ("t.real; 0", "an attribute"), ("(lambda x: x)(t); 0", "lambda"), ("[t for t in t]; 0", "a comprehension"),
    ("(y := t); 0", ":="), ("f'{t}'; 0", "an f-string"), ("'t'; 0", "a string"), ("speed*t; 0", "speed"),
    ("gamma(t); 0", "gamma"), ("sin(t, 2); 0", "sin"), ("sin(x=t); 0", "no keyword argument"), ("1/t; 0", "not finite"),
    ("log(t); 0", "not finite"), ("sqrt(t); 0", "shift it"), ("sqrt(t**2); 0", "smooth"), ("abs(t); 0", "abs"),
    ("9**9**9; 0", "9"), ("exp(exp(exp(100))); 0", "not finite"), ("t" + " + t" * 1200 + "; 0", "2000"),
    ("sin(" * 25 + "t" + ")" * 25 + "; 0", "20 deep"), ("t if t else 1; 0", "if"), ("t > 1; 0", "a comparison"),
    ("t and 1; 0", "and"), ("t[0]; 0", "a subscript"), ("{t}; 0", "a set"), ("1e999; 0", "finite"),
    ("pi(); 0", "pi"), ("t ^^ 2; 0", "does not parse"), ("t @ t; 0", "MatMult"), ("t // 2; 0", "FloorDiv"),
    ("t % 2; 0", "Mod"), ("-; 0", "does not parse"),
]
EXPR_CASES = [(f"--reference-expr {f[:30]!r}", ["simulate", "--reference-expr", f, "--out", "keep.csv"], needle)
              for f, needle in FORMULAS]
PARAM_CASES = [
    ("param unused", ["--reference-expr", "t; 0", "--reference-param", "a=1"], "a"),
    ("param twice", ["--reference-expr", "a*t; 0", "--reference-param", "a=1", "--reference-param", "a=2"], "twice"),
    ("param text", ["--reference-expr", "a*t; 0", "--reference-param", "a=x"], "a"),
    ("param nan", ["--reference-expr", "a*t; 0", "--reference-param", "a=nan"], "finite"),
    ("param no value", ["--reference-expr", "a*t; 0", "--reference-param", "a"], "NAME=VALUE"),
    ("param no name", ["--reference-expr", "a*t; 0", "--reference-param", "=1"], "NAME=VALUE"),
    ("param bad name", ["--reference-expr", "a*t; 0", "--reference-param", "2a=1"], "2a"),
    ("param is t", ["--reference-expr", "t; 0", "--reference-param", "t=1"], "t"),
    ("param is pi", ["--reference-expr", "pi*t; 0", "--reference-param", "pi=3"], "pi"),
    ("param is a function", ["--reference-expr", "sin*t; 0", "--reference-param", "sin=3"], "sin"),
    ("param a=0 in 1/a", ["--reference-expr", "1/a*t; 0", "--reference-param", "a=0"], "change the parameters"),
    ("param missing", ["--reference-expr", "a*t; 0"], "a"),
    ("param with scenario", ["--scenario", "circle", "--reference-param", "a=1"], "--reference-expr"),
    ("differentiate without callable", ["--scenario", "circle", "--differentiate"], "--reference"),
    ("expr and scenario", ["--scenario", "circle", "--reference-expr", "t; 0"], "not allowed"),
    ("reference no colon", ["--reference", "mod"], "MODULE:CALLABLE"),
    ("reference missing module", ["--reference", "no_such_mod:f"], "no_such_mod"),
    ("current-like param huge", ["--reference-expr", "a*t; 0", "--reference-param", "a=1e400"], "finite"),
]
PARAM_CASES = [(i, ["simulate", *a, "--out", "keep.csv"], n) for i, a, n in PARAM_CASES]


@pytest.mark.parametrize("argv, needle", [c[1:] for c in EXPR_CASES + PARAM_CASES],
                         ids=[c[0] for c in EXPR_CASES + PARAM_CASES])
def test_formulas_and_parameters_are_refused_by_name(workdir, argv, needle):
    refused(workdir, argv, needle)


# -- compare: every option --------------------------------------------------------------------------------
def _cmp(*args):
    return ["compare", *args, "--out", "cmpx"]


COMPARE = [(f"compare {opt} {v!r}", _cmp(opt, v), opt)
           for opt, values in (("--mc-runs", ["abc", "nan", "-1", "2.5", "1e12"]),
                               ("--mc-spread", ["1", "-0.1", "nan", "abc"]), ("--nmpc-mc-runs", ["-1", "2.5", "abc"]),
                               ("--sway-factor", ["0", "-1", "nan", "1e5"]), ("--current", ["nan", "6", "abc", "-6"]),
                               ("--seed", ["-1", "2.5", "abc"]), ("--t-transient", ["-1", "nan", "30"]),
                               ("--t-final", ["0", "-1", "abc", "1e9"]), ("--workers", ["0", "65", "2.5"]))
           for v in values]
COMPARE += [
    ("compare unknown controller", _cmp("--controllers", "pid"), "pid"),
    ("compare empty scenarios", _cmp("--scenarios", ","), "--scenarios"),
    ("compare repeated scenario", _cmp("--scenarios", "circle,circle"), "repeated"),
    ("compare plant number", _cmp("--plant", "3"), "compare plant"),
    ("compare params with a table", _cmp("--params", "params_ctl.toml"), "for nhtrack simulate"),
    ("compare out device", ["compare", "--out", "/dev/full"], "not a directory"),
    ("compare out file", ["compare", "--out", "keep.csv"], "not a directory"),
    ("compare out in /proc", ["compare", "--out", "/proc/cmp"], "cannot"),
]


@pytest.mark.parametrize("argv, needle", [c[1:] for c in COMPARE], ids=[c[0] for c in COMPARE])
def test_compare_refuses_every_bad_option_before_any_work(workdir, argv, needle):
    rc, _, err = main_capped(argv)
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert needle in err or needle.lstrip("-").replace("-", "_") in err, err        # --mc-runs or mc_runs
    assert not (workdir / "cmpx").exists()


# -- the Python API ------------------------------------------------------------------------------------
class _LawWithoutTerminal(Controller):
    name = "mine"
    input_names = ("ubar1", "ubar2")
    requires = ("q1", "q2", "q3", "v1", "v2")
    diag_names = ("a",)
    n_state = 0
    n_discrete = 2
    hot_law = staticmethod(lambda t, m, r, xc, cs, p: ((0.0, 0.0), (), (0.0,)))
    hot_initial = staticmethod(lambda p: (0.0, 0.0))

    def hot_params(self):
        return None

    def initial_state(self):
        return np.zeros(0)


class _RefWithoutEval(Reference):
    name = "r"
    is_constant = False

    def hot_params(self):
        return None


def _res():
    return simulate(ReducedPlant(), GeometricController(), CircleReference(), [0] * 5, 0.2)


def _sim(**kw):
    args = dict(plant=ReducedPlant(), controller=GeometricController(), reference=CircleReference(), x0=[0] * 5,
                t_final=0.2)
    args.update(kw)
    return lambda: simulate(**args)


API = [
    ("law without terminal", lambda: compose(ReducedPlant(), _LawWithoutTerminal(), CircleReference()), "terminal"),
    ("law class, not instance", lambda: compose(ReducedPlant(), GeometricController, CircleReference()), "instance"),
    ("reference without hot_eval", _sim(reference=_RefWithoutEval()), "hot_eval"),
    ("reference class", _sim(reference=CircleReference), "instance"),
    ("reference a number", _sim(reference=3), "reference"),
    ("tracking tol negative", lambda: _res().tracking(-1.0), "tracking tol"),
    ("tracking tol nan", lambda: _res().tracking(float("nan")), "tracking tol"),
    ("tracking tol text", lambda: _res().tracking("1"), "tracking tol"),
    ("to_csv directory", lambda: _res().to_csv("."), "'.' is a directory"),
    ("to_csv missing dir", lambda: _res().to_csv("no/such/dir/x.csv"), "no/such/dir"),
    ("to_csv device", lambda: _res().to_csv("/dev/full"), "'/dev/full'"),
    ("to_csv /dev/null", lambda: _res().to_csv("/dev/null"), "not a regular file"),
    ("to_csv empty", lambda: _res().to_csv(""), "empty"),
    ("x0 nested", _sim(x0=[[0, 0, 0, 0, 0]]), "flat list"),
    ("x0 scalar", _sim(x0=0.0), "flat list"),
    ("x0 text", _sim(x0="00000"), "x0"),
    ("x0 short", _sim(x0=[0, 0]), "needs 5"),
    ("t_eval nested", _sim(t_final=None, t_eval=[[0.0, 1.0]]), "t_eval"),
    ("t_final zero", _sim(t_final=0.0), "t_final"),
    ("dt_out negative", _sim(dt_out=-0.1), "dt_out"),
    ("integrator a string", _sim(integrator="DOP853"), "ScipyIntegrator"),
    ("ScipyIntegrator rtol 1", lambda: ScipyIntegrator(rtol=1.0), "rtol"),
    ("ScipyIntegrator method", lambda: ScipyIntegrator("Euler"), "method"),
    ("TerminalHold tol 0", lambda: TerminalHold(tol=0.0), "tol"),
    ("TerminalHold release 1", lambda: TerminalHold(release=1.0), "release"),
    ("Gains k3 text", lambda: Gains(1, 5, "25", 10), "k3"),
    ("AUVParams m negative", lambda: AUVParams(m=-1.0), "m"),
    ("PlantOptions u_max 0", lambda: PlantOptions(u_max=0.0), "u_max"),
    ("PlantOptions current 1", lambda: PlantOptions(current=(1.0,)), "current"),
    ("expression unknown name", lambda: ExpressionReference("speed*t", "0"), "speed"),
    ("expression attribute", lambda: ExpressionReference("t.real", "0"), "an attribute"),
    ("expression param a=0", lambda: ExpressionReference("1/a*t", "0", params={"a": 0.0}), "change the parameters"),
    ("expression with_params unknown", lambda: ExpressionReference("a*t", "0", params={"a": 1.0}).with_params(b=1),
     "b"),
    ("differentiate a branch", lambda: differentiate(lambda t: (t if t > 1 else 0.0, 0.0)), "branch"),
    ("point reference 3-D", lambda: PointReference((1.0, 2.0, 3.0)), "point"),
    ("read_run_csv /dev/zero", lambda: __import__("nhtrack.app.animate", fromlist=["x"]).read_run_csv("/dev/zero"),
     "character device"),
    ("animate to a device", lambda: __import__("nhtrack.app.animate", fromlist=["x"]).animate(_res(), "/dev/full"),
     "not a regular file"),
    ("output set device", lambda: __import__("nhtrack.fileio", fromlist=["x"]).OutputSet().stage("/dev/full"),
     "/dev/full"),
    ("read_toml FIFO-like /dev/zero", lambda: __import__("nhtrack.fileio", fromlist=["x"]).read_toml("/dev/zero",
                                                                                                   "params file"),
     "character device"),
    ("load_params_toml /dev/urandom",
     lambda: __import__("nhtrack", fromlist=["x"]).vehicles.auv.load_params_toml("/dev/urandom"), "character device"),
    ("study spec from /dev/zero",
     lambda: __import__("nhtrack.studies.spec", fromlist=["x"]).StudySpec.from_toml("/dev/zero"), "character device"),
]


@pytest.mark.parametrize("call, needle", [c[1:] for c in API], ids=[c[0] for c in API])
def test_api_refuses_in_one_line_of_our_hierarchy(call, needle):
    with pytest.raises(Raised) as info:
        capped(call)
    e = info.value
    assert "NhtrackError" in e.mro and (e.value_error or e.runtime_error), e
    assert needle in e.message and "\n" not in e.message, e.message


def test_corpus_size():
    """Both files of the corpus together: at least 500 entries (the closing note counts them by surface)."""
    from tests import test_bad_input_corpus as first
    here = (len(FILE_CASES) + len(ANIMATE) + len(SIM_ANIMATE) + len(PARAMS) + len(CONTROLLERS) + len(CONFIG_CASES)
            + len(STUDY_CASES) + len(EXPR_CASES) + len(PARAM_CASES) + len(COMPARE) + len(API))
    assert here + len(first.SIMULATE) + len(first.PATHS) + len(first.API) >= 500, here
