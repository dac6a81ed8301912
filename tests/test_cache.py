"""The compile cache is keyed on what is compiled: an edited hot function is recompiled, never run stale.

numba's own cache checks only the file of the function it compiles. nhtrack names every compiled
function after :func:`nhtrack.backend.digest`, a hash of its code and of every function and constant
it reaches. The bug this guards against: an edit to ``control/terminal.py`` (``hold_guard``) kept
running the old machine code.
"""
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from nhtrack.backend import digest

SRC = Path(__file__).resolve().parents[1] / "src"

RUN = textwrap.dedent("""
    import json, sys
    from nhtrack import GeometricController, PointReference, ReducedPlant, TerminalHold, EngineOptions, simulate
    from nhtrack.loop.compose import compose
    ctrl = GeometricController(terminal=TerminalHold(tol=1e-2))
    loop = compose(ReducedPlant(), ctrl, PointReference())
    r = simulate(ReducedPlant(), ctrl, PointReference(), [0] * 5, 12.0, dt_out=0.1, integrator=EngineOptions())
    print(json.dumps({"t_event": r.events[0][0] if r.events else None, "mode": int(r.mode[-1]),
                      "digest": loop.digest, "t_switch": float(r.t[r.mode.argmax()])}))
""")


def _load(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_digest_follows_callees_and_constants(tmp_path):
    src = "SCALE = {s}\ndef inner(x):\n    return SCALE * x\ndef outer(x):\n    return inner(x) + 1.0\n"
    f = tmp_path / "hotmod.py"
    digests = []
    for s in (2.0, 2.0, 3.0):
        f.write_text(src.format(s=s))
        digests.append(digest(_load(f, "hotmod").outer))
    assert digests[0] == digests[1] != digests[2]        # a constant the callee reads changes the key


@pytest.mark.slow                           # three cold processes on a copy of the package (25-35 s)
def test_an_edited_nhtrack_module_is_recompiled(tmp_path):
    """Copy the package, run the engine, edit hold_guard in the copy, run again: the edit takes effect."""
    pkg = tmp_path / "src" / "nhtrack"
    shutil.copytree(SRC / "nhtrack", pkg, ignore=shutil.ignore_patterns("__pycache__"))
    env = dict(os.environ, PYTHONPATH=str(tmp_path / "src"), NHTRACK_CACHE_DIR=str(tmp_path / "cache"))

    def run():
        out = subprocess.run([sys.executable, "-c", RUN], env=env, capture_output=True, text=True, timeout=600)
        assert out.returncode == 0, out.stderr[-2000:]
        return json.loads(out.stdout.strip().splitlines()[-1])

    first = run()
    again = run()                                                      # from the on-disk cache: the same
    assert again == first and first["mode"] == 1
    terminal = pkg / "control" / "terminal.py"
    text = terminal.read_text()
    edited = text.replace("    return max(sqrt(e1x * e1x + e1y * e1y) - p.tol,",
                          "    return max(sqrt(e1x * e1x + e1y * e1y) - 10.0 * p.tol,")
    assert edited != text
    terminal.write_text(edited)
    after = run()
    assert after["digest"] != first["digest"]
    assert after["t_switch"] < first["t_switch"] - 1.0                  # switching at |e1| = 0.1 m, not 0.01 m


DETERMINISM = textwrap.dedent("""
    import hashlib, json
    import numpy as np
    from nhtrack import CircleReference, GeometricController, ReducedPlant, compose, simulate_batch, simulate_fast
    loop = compose(ReducedPlant(), GeometricController(), CircleReference())
    x0 = np.zeros((4, 5))
    x0[:, 2] = (-2.5, -1.0, 0.5, 3.0)
    b = simulate_batch(loop, x0, 6.0, dt_out=0.1)
    s = [simulate_fast(ReducedPlant(), GeometricController(), CircleReference(), x, 6.0, dt_out=0.1).x for x in x0]
    print(json.dumps({"batch": hashlib.sha1(b.X.tobytes()).hexdigest(),
                      "single": hashlib.sha1(np.stack(s).tobytes()).hexdigest(),
                      "rows_are_single_runs": all(np.array_equal(b.X[i], s[i]) for i in range(4))}))
""")


def test_compiled_fresh_and_loaded_from_the_cache_give_the_same_bits(tmp_path):
    """A process that compiles and one that loads numba's cache run the same machine code: same bits, and a
    batch row is its single run in both. (With fast-math "contract" and "nsz", the cached batch differed.)"""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"), NHTRACK_CACHE_DIR=str(tmp_path / "cache"),
               PYTHONPATH=str(SRC))
    runs = []
    for _ in range(2):                                   # cold (compiles, writes the cache), then warm (loads it)
        out = subprocess.run([sys.executable, "-c", DETERMINISM], env=env, capture_output=True, text=True,
                             timeout=600)
        assert out.returncode == 0, out.stderr[-2000:]
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    cold, warm = runs
    assert cold["rows_are_single_runs"] and warm["rows_are_single_runs"]
    assert cold == warm


def test_the_cache_is_the_platforms_user_cache_unless_nhtrack_cache_dir_says(tmp_path, monkeypatch):
    """platformdirs' user cache folder (on Linux ``$XDG_CACHE_HOME/nhtrack``); ``NHTRACK_CACHE_DIR`` overrides it."""
    import platformdirs
    from nhtrack.cachedir import cache_dir
    monkeypatch.delenv("NHTRACK_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir("structs") == Path(platformdirs.user_cache_dir("nhtrack", appauthor=False)) / "structs"
    if sys.platform.startswith("linux"):
        assert cache_dir("structs") == tmp_path / "xdg" / "nhtrack" / "structs"
    monkeypatch.setenv("NHTRACK_CACHE_DIR", str(tmp_path / "mine"))
    assert cache_dir("codegen") == tmp_path / "mine"
    assert cache_dir("structs") == tmp_path / "mine" / "structs"
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.setenv("NHTRACK_CACHE_DIR", "~/cache")                 # a home written as ~ is the home
    assert cache_dir("structs") == tmp_path / "home" / "cache" / "structs"
