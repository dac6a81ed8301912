"""nhtrack export-c: every exportable law as C99 that builds with -Werror, holds no heap or mutable data, and
matches the Python law on random states (golden vectors); the tracer's rules; the CLI's refusals."""
import ctypes
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import nhtrack
from nhtrack import CircleReference, GeometricController, PointReference, TerminalHold
from nhtrack.app.cli import main
from nhtrack.errors import ParameterError
from nhtrack.export import binding
from nhtrack.export.binding import CompiledLaw
from nhtrack.export.golden import golden_text
from nhtrack.export.library import CLaw
from nhtrack.export.trace import MAX_PATHS, Input, trace
from nhtrack.export.write import MARKER, write_library
from nhtrack.references.expression import ExpressionReference
from nhtrack.registry import CONTROLLERS, create_controller
from nhtrack.vehicles.auv.params import AUVParams

from .support import listing, one_line

ROOT = Path(__file__).resolve().parents[1]
#: every registered law but NMPC (it calls IPOPT at each step)
EXPORTABLE = ("geometric", "kanayama", "samson", "dfl", "backstepping", "robust", "eso", "sideslip", "sideslip_eso")
#: the golden check's bound, double: |c - py| / max(1, |py|) (measured 1.1e-13 at most, eso)
GOLDEN_TOL = 1e-12
#: C library symbols a law may call (libm, and what gcc makes of it)
LIBM = {"sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh", "sqrt", "exp", "log", "floor",
        "fabs", "pow", "copysign", "sincos", "sqrtf", "sinf", "cosf", "sincosf", "_GLOBAL_OFFSET_TABLE_"}


def law(name, reference=CircleReference(), **kw):
    return create_controller(name, "constrained", AUVParams(), reference=reference, **kw)


def test_exportable_is_every_compilable_law():
    """The list above is the registry's compilable laws (a new one is exported here too)."""
    names = {n for n in CONTROLLERS if n != "nmpc"}
    assert names == set(EXPORTABLE)
    with pytest.raises(ParameterError, match="cannot be exported as C: it calls Python objects"):
        CLaw(law("nmpc"), CircleReference())


@pytest.mark.parametrize("name", EXPORTABLE)
def test_law_builds_with_werror_and_matches_python(name, tmp_path):
    """-std=c99 -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Werror in double and float, then the golden
    harness on random states: the C law, guard, jump and reference within 1e-12 of Python."""
    n = 10_000 if name == "geometric" else 1_000
    done = write_library(CLaw(law(name), CircleReference()), tmp_path / "lib", golden=n, seed=3)
    assert any("REAL=double" in d for d in done) and any("REAL=float" in d for d in done)
    worst = [float(v) for v in re.findall(r"(?:law|guard|jump|reference) ([0-9.e+-]+)", done[-1])]
    assert done[-1].startswith(f"{n} rows") and len(worst) == 4 and max(worst) <= GOLDEN_TOL, done[-1]


@pytest.mark.slow
@pytest.mark.parametrize("name", EXPORTABLE)
def test_law_matches_python_on_ten_thousand_states(name, tmp_path):
    done = write_library(CLaw(law(name), CircleReference()), tmp_path / "lib", golden=10_000, seed=5)
    worst = [float(v) for v in re.findall(r"(?:law|guard|jump|reference) ([0-9.e+-]+)", done[-1])]
    assert max(worst) <= GOLDEN_TOL, done[-1]


def test_the_golden_harness_fails_on_a_wrong_law(tmp_path):
    """The check can fail: vectors of one law against another's C."""
    lib = CLaw(GeometricController(), CircleReference())
    other = CLaw(GeometricController(model=AUVParams().perturbed({"D_u": 0.3})), CircleReference())
    folder = tmp_path / "lib"
    write_library(lib, folder, golden=0)
    (folder / "golden.txt").write_text(golden_text(other, 50))
    exe = tmp_path / "golden"
    subprocess.run([binding.compiler(), "-std=c99", "-o", str(exe), str(folder / "test_golden.c"),
                    str(folder / "nhtrack_geometric.c"), "-lm"], check=True)
    ran = subprocess.run([str(exe), str(folder / "golden.txt")], capture_output=True, text=True)
    assert ran.returncode == 1 and "FAILED" in ran.stdout


@pytest.mark.parametrize("name", ("geometric", "eso", "sideslip_eso"))
def test_no_heap_no_writable_data(name, tmp_path):
    """nm of the object: only libm is called (no malloc, calloc, realloc, free), and there is no data or bss
    symbol (no static mutable state)."""
    lib = CLaw(law(name), CircleReference())
    (tmp_path / f"{lib.prefix}.c").write_text(lib.files()[f"{lib.prefix}.c"])
    (tmp_path / f"{lib.prefix}.h").write_text(lib.files()[f"{lib.prefix}.h"])
    obj = tmp_path / "law.o"
    subprocess.run([binding.compiler(), "-std=c99", "-O2", "-c", str(tmp_path / f"{lib.prefix}.c"), "-o", str(obj)],
                   check=True)
    symbols = [line.split() for line in subprocess.run(["nm", str(obj)], capture_output=True, text=True,
                                                       check=True).stdout.splitlines()]
    undefined = {s[-1] for s in symbols if s[-2] == "U"}
    kinds = {s[-2] for s in symbols}
    assert undefined <= LIBM, undefined - LIBM
    assert not kinds & set("DdBbCGgSsV"), kinds
    assert {"malloc", "calloc", "realloc", "free"}.isdisjoint(undefined)
    source = lib.files()[f"{lib.prefix}.c"]
    assert re.findall(r"#include <([^>]+)>", source) == ["math.h"]
    assert "static nhtrack_real " not in source.replace("static nhtrack_real nh_", "")   # no static variables


def test_no_recursion():
    """The call graph of the generated source has no cycle."""
    source = CLaw(law("robust", PointReference((5, -5)), terminal=TerminalHold()), PointReference((5, -5))).files()[
        "nhtrack_robust.c"]
    bodies = dict(re.findall(r"^\S.*?\b(\w+)\(([^;{]*)\)\n\{\n(.*?)^\}", source, flags=re.S | re.M)[i][::2]
                  for i in range(len(re.findall(r"^\S.*?\b(\w+)\([^;{]*\)\n\{\n", source, flags=re.M))))
    calls = {f: set(re.findall(r"\b(\w+)\(", body)) & set(bodies) for f, body in bodies.items()}

    def reaches(a, b, seen):
        return any(c == b or (c not in seen and reaches(c, b, seen | {c})) for c in calls[a])

    assert len(bodies) > 15 and not any(reaches(f, f, {f}) for f in bodies)


def test_the_point_law_with_the_hold_exports_its_branches(tmp_path):
    """The terminal hold's guard and jump and the law's two modes are C branches, exact on both sides."""
    ref = PointReference((5, -5))
    lib = CLaw(law("geometric", ref, terminal=TerminalHold(tol=1e-3, speed_tol=0.05)), ref)
    source = lib.files()["nhtrack_geometric.c"]
    assert source.count("if (") >= 8
    done = write_library(lib, tmp_path / "lib", golden=2000)
    assert "law" in done[-1] and max(float(v) for v in re.findall(r"\d\.\d+e-\d+|\b0\b", done[-1])) <= GOLDEN_TOL


def test_c_law_refuses_bad_input_and_keeps_its_state():
    """init: a NaN parameter or a sample time <= 0 is status 3; step: a NaN measurement is 4, a law without
    value (the geometric law at its target, w = 0) is 5; after a failed step the state is as it was."""
    ref = PointReference((5, -5))
    c = CompiledLaw(CLaw(GeometricController(), ref))
    c.start(0.0, (0, 0, 0, 0, 0, 0))
    status, u, _ = c.step((0, 0, 0, 0, 0, 0))
    assert status == 0 and all(math.isfinite(v) for v in u) and c.state.k == 1
    assert c.step((math.nan, 0, 0, 0, 0, 0))[0] == 4 and c.state.k == 1
    assert c.step((5, -5, 0, 0, 0, 0))[0] == 5 and c.state.k == 1         # at the target: angle(w) undefined
    assert c.step((1, 0, 0, 0, 0, 0))[0] == 0 and c.state.k == 2
    c.params.law.gains.k2 = math.nan
    with pytest.raises(ParameterError, match="status 3"):
        c.start(0.0)
    c.params.law.gains.k2 = 5.0
    c.params.sample_time = 0.0
    with pytest.raises(ParameterError, match="status 3"):
        c.start(0.0)
    step = c.dll.nhtrack_geometric_step
    assert step(None, None, None, None, None) == 1                       # NULL pointers: status 1


def test_readme_example_compiles_and_runs(tmp_path):
    """The 100 Hz task of the generated README, as it stands, with a main that runs it for a second."""
    lib = CLaw(GeometricController(), CircleReference())
    write_library(lib, tmp_path / "lib")
    example = re.search(r"```c\n(.*?)```", (tmp_path / "lib" / "README.md").read_text(), re.S).group(1)
    main_c = tmp_path / "task.c"
    main_c.write_text(example + "\nint main(void)\n{\n    int i;\n    control_start(0.0);\n"
                      "    for (i = 0; i < 100; ++i) {\n        control_task();\n    }\n"
                      "    return state.k == 100UL ? 0 : 1;\n}\n")
    exe = tmp_path / "task"
    subprocess.run([binding.compiler(), "-std=c99", "-Wall", "-Wextra", "-Werror", "-I", str(tmp_path / "lib"),
                    "-o", str(exe), str(main_c), str(tmp_path / "lib" / "nhtrack_geometric.c"), "-lm"], check=True)
    assert subprocess.run([str(exe)]).returncode == 0


@pytest.mark.skipif(shutil.which("make") is None, reason="no make on this machine")
def test_the_makefile_builds_and_checks(tmp_path):
    write_library(CLaw(GeometricController(), CircleReference()), tmp_path / "lib", golden=200)
    done = subprocess.run(["make", "-s", "-C", str(tmp_path / "lib"), "all", "check"], capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.strip().endswith("OK"), done.stdout + done.stderr
    assert (tmp_path / "lib" / "libnhtrack_geometric.a").is_file()
    # another REAL rebuilds (the float law differs from Python by float's rounding, not double's)
    subprocess.run(["make", "-s", "-C", str(tmp_path / "lib"), "REAL=float", "test_golden"], check=True)
    ran = subprocess.run([str(tmp_path / "lib" / "test_golden"), str(tmp_path / "lib" / "golden.txt"), "1e-3"],
                         capture_output=True, text=True)
    law_err = float(re.search(r"law ([0-9.e+-]+)", ran.stdout).group(1))
    assert ran.returncode == 0 and 1e-9 < law_err < 1e-3, ran.stdout
    assert main(["export-c", "--out", str(tmp_path / "lib")]) == 0           # make's products are ours too


@pytest.mark.skipif(shutil.which("g++") is None, reason="no C++ compiler")
def test_the_header_is_cxx_clean(tmp_path):
    lib = CLaw(GeometricController(), CircleReference())
    (tmp_path / "nhtrack_geometric.h").write_text(lib.files()["nhtrack_geometric.h"])
    (tmp_path / "use.cpp").write_text('#include "nhtrack_geometric.h"\nint f(nhtrack_geometric_state *s) '
                                      "{ return s->ready; }\n")
    subprocess.run(["g++", "-Wall", "-Werror", "-c", str(tmp_path / "use.cpp"), "-o", str(tmp_path / "use.o")],
                   check=True)
    assert "extern \"C\"" in lib.files()["nhtrack_geometric.h"]


def test_formula_reference_with_a_parameter_is_a_c_parameter(tmp_path):
    ref = ExpressionReference("a*sin(t/2)", "3*sin(t)", {"a": 4.0})
    c = CompiledLaw(CLaw(GeometricController(), ref), tmp_path)
    assert c.params.reference.a == 4.0
    want = ref.hot_eval(1.3, ref.hot_params())
    assert np.allclose(c.reference(1.3), want, rtol=1e-14, atol=1e-14)
    c.params.reference.a = 2.0
    assert c.reference(1.3)[0] == pytest.approx(2.0 * math.sin(0.65), rel=1e-14)


# -- the tracer -----------------------------------------------------------------------------------------
def test_trace_follows_every_branch_once():
    def f(x, lo, hi):
        y = hi if x > hi else x
        return lo if y < lo else y

    x, lo, hi = (Input(n) for n in ("x", "lo", "hi"))
    tree = trace(f, (x, lo, hi))
    leaves = []

    def walk(t):
        if hasattr(t, "outputs"):
            leaves.append(t.outputs)
        else:
            walk(t.true)
            walk(t.false)

    walk(tree)
    assert sorted(map(str, leaves)) == ["(hi,)", "(lo,)", "(lo,)", "(x,)"]


def test_trace_refuses_what_it_cannot_follow():
    x = Input("x")
    with pytest.raises(ParameterError, match="truth value"):
        trace(lambda x: 1.0 if x else 0.0, (x,))

    def many(*xs):
        return sum(1.0 if v > 0 else 0.0 for v in xs)

    with pytest.raises(ParameterError, match=f"more than {MAX_PATHS} paths"):
        trace(many, tuple(Input(f"x{i}") for i in range(9)))


def test_equality_is_structural_inside_sympy():
    """An input compared with == in SymPy's own code stays structural (no decision is recorded)."""
    x = Input("x")
    tree = trace(lambda x: sp.Piecewise((x, x > 1), (2 * x, True)), (x,))
    assert hasattr(tree, "outputs")


# -- the CLI ---------------------------------------------------------------------------------------------
def test_cli_export_c_writes_a_checked_library(tmp_path, capsys):
    out = tmp_path / "geo"
    assert main(["export-c", "--controller", "geometric", "--scenario", "circle", "--golden", "300", "--out",
                 str(out)]) == 0
    said = capsys.readouterr().out
    assert "REAL=float" in said and "300 rows" in said
    assert {"nhtrack_geometric.h", "nhtrack_geometric.c", "Makefile", "README.md", "test_golden.c", "golden.txt",
            MARKER} == set(listing(out))
    assert main(["export-c", "--controller", "eso", "--name", "auv_law", "--out", str(out)]) == 0   # ours: replaced
    assert "nhtrack_auv_law.h" in listing(out) and "nhtrack_geometric.h" not in listing(out)


@pytest.mark.parametrize("argv, message", [
    (["--controller", "pid"], "unknown controller 'pid'"),
    (["--controller", "nmpc"], "cannot be exported as C"),
    (["--golden", "10", "--no-build"], "--golden runs the check"),
    (["--sample-time", "0"], "--sample-time"),
    (["--sample-time", "nan"], "--sample-time"),
    (["--golden", "-3"], "--golden"),
    (["--name", "..."], "cannot be a C name"),
    (["--reference-param", "a=1"], "--reference-param names a parameter of --reference-expr"),
    (["--reference-expr", "t; abs(t)"], "abs"),
    (["--reference-expr", "exp(exp(exp(t))); t", "--golden", "100"], "only"),
    (["--gains", "1e308,5,25,10", "--golden", "10"], "only 0 of"),
    (["--golden", "1000000000000"], "from 1 to 100,000"),
    (["--golden", "5", "--seed", "-1"], "--seed"),
    (["--terminal", "hold", "--scenario", "circle"], "needs a constant reference"),
    (["--name", "\u00f1ame"], "cannot be a C name"),
    (["--name", "a" * 300], "at most 48"),
    (["--sample-time", "1e308"], "between 1e-06 s and 3600 s"),
    (["--controller", "nmpc", "--scenario", "circle"], "cannot be exported as C"),
])
def test_cli_export_c_bad_input(argv, message, tmp_path, capsys):
    out = tmp_path / "lib"
    assert main(["export-c", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert not out.exists() and listing(tmp_path) == []


def test_cli_export_c_leaves_others_folders_alone(tmp_path, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    assert main(["export-c", "--out", str(mine)]) == 2
    assert "not written by nhtrack export" in capsys.readouterr().err
    assert listing(mine) == ["notes.txt"]
    assert main(["export-c", "--out", str(mine / "notes.txt")]) == 2
    assert "is a file" in capsys.readouterr().err
    ours = tmp_path / "ours"
    assert main(["export-c", "--no-build", "--out", str(ours)]) == 0
    (ours / "main.c").write_text("int main(void) { return 0; }\n")         # the user's file beside the library
    assert main(["export-c", "--no-build", "--out", str(ours)]) == 2
    assert "holds files nhtrack export did not write (main.c)" in capsys.readouterr().err
    assert (ours / "main.c").is_file()


def test_cli_export_c_without_a_compiler(tmp_path, capsys, monkeypatch):
    """No compiler: one line, nothing written; --no-build still writes the sources."""
    monkeypatch.setenv("CC", "false")
    out = tmp_path / "lib"
    assert main(["export-c", "--out", str(out)]) == 2
    assert "the C compiler 'false' failed on nhtrack_geometric.c (exit 1)" in capsys.readouterr().err
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    assert main(["export-c", "--out", str(out)]) == 2
    assert "is not a program on this machine" in capsys.readouterr().err
    monkeypatch.delenv("CC")
    monkeypatch.setattr(binding.shutil, "which", lambda name: None)
    assert main(["export-c", "--out", str(out)]) == 2
    assert "no C compiler found" in capsys.readouterr().err and not out.exists()
    assert listing(tmp_path) == []
    assert main(["export-c", "--no-build", "--out", str(out)]) == 0
    assert "nhtrack_geometric.c" in listing(out)


def test_cli_exports_a_plugin_law(tmp_path):
    """A plugin's law, on a plugin's robot (a generated vehicle model), with a plugin's reference (in a process
    of its own: the plugin registers its names there, not in this one)."""
    shutil.copy(ROOT / "examples" / "plugin" / "nhtrack_pursuit.py", tmp_path)
    env = dict(os.environ, PYTHONPATH=str(Path(nhtrack.__file__).resolve().parents[1]))
    env.pop("NHTRACK_PLUGINS", None)
    done = subprocess.run([sys.executable, "-m", "nhtrack", "export-c", "--plugin", "nhtrack_pursuit", "--controller",
                           "pursuit", "--plant", "diffdrive", "--scenario", "wave", "--golden", "500", "--out",
                           "pursuit"], cwd=tmp_path, capture_output=True, text=True, env=env, timeout=600)
    assert done.returncode == 0 and "500 rows" in done.stdout, done.stderr[-2000:]


def test_ctypes_binding_is_the_c_law(tmp_path):
    c = CompiledLaw(CLaw(GeometricController(), CircleReference()), tmp_path)
    m, r = (0.3, -0.2, 0.4, 0.5, 0.1, 0.0), CircleReference().hot_eval(0.7, CircleReference().hot_params())
    u, _, diag = c.law(0.7, m, r, (), (0.0, 0.0))
    py = GeometricController().hot_law(0.7, m, r, (), (0.0, 0.0), GeometricController().hot_params())
    assert np.allclose(u + diag, py[0] + py[2], rtol=1e-13, atol=1e-13)
    assert isinstance(c.params, ctypes.Structure) and c.params.sample_time == 0.01
    with pytest.raises(ParameterError) as e:
        CompiledLaw(GeometricController())
    assert "needs a CLaw" in one_line(e)


@pytest.mark.skipif(shutil.which("cppcheck") is None, reason="cppcheck is not installed (Debian: cppcheck)")
@pytest.mark.parametrize("name", ("geometric", "eso"))
def test_cppcheck_finds_nothing(name, tmp_path):
    """cppcheck --enable=all on the generated source: no finding (unusedFunction is off: a library's API is
    called by its user, not by itself)."""
    lib = CLaw(law(name), CircleReference())
    write_library(lib, tmp_path / "lib", build=False)
    done = subprocess.run(["cppcheck", "--enable=all", "--std=c99", "--suppress=missingIncludeSystem",
                           "--suppress=unusedFunction", "--quiet", "--error-exitcode=1",
                           str(tmp_path / "lib" / f"{lib.prefix}.c")], capture_output=True, text=True)
    assert done.returncode == 0 and not done.stderr.strip(), done.stderr
