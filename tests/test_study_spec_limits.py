"""Study files at scale and at their edges (issue 10): exact sizes and the run limit, O(chunk) designs,
and one-line errors naming the key for non-finite and wrongly typed values."""
import time
import tracemalloc

import numpy as np
import pytest

import nhtrack.studies.spec as spec_mod
from nhtrack.app.cli import main
from nhtrack.studies.spec import StudySpec, design, run_inputs
from nhtrack.errors import ConfigError
from tests.support import listing, one_line, tiny








def test_a_huge_grid_is_refused_by_its_exact_size_in_one_line():
    data = {"study": {"name": "big", "t_final": 5.0},
            "vary": {f"x0.q{i}": {"range": [0, 1], "n": 3_000_000} for i in (1, 2, 3)}}
    with pytest.raises(ConfigError) as e:                      # np.prod overflowed int64 here, silently
        StudySpec.from_mapping(data)
    msg = one_line(e)
    assert "[study]" in msg and "x0.q1 (3,000,000)" in msg and "27,000,000,000,000,000,000 runs" in msg
    assert "max_runs" in msg
    with pytest.raises(ConfigError, match=r"10,000,000,000 runs"):         # the 1e5 x 1e5 grid of the trial
        StudySpec.from_mapping({"study": {"name": "b", "t_final": 5.0},
                                "vary": {"x0.q1": {"range": [0, 1], "n": 100_000},
                                         "x0.q2": {"range": [0, 1], "n": 100_000}}})


def test_the_run_limit_is_documented_and_overridable_per_study():
    assert spec_mod.MAX_RUNS == 10_000_000 and "MAX_RUNS" in spec_mod.__doc__ and "max_runs" in spec_mod.__doc__
    grid = tiny(vary={"x0.theta0": {"values": [0.0, 1.0, 2.0]}, "x0.q1": {"values": [0.0, 1.0, 2.0]}})
    with pytest.raises(ConfigError, match=r"has 9 runs, more than the limit of 8 \(\[study\] max_runs\)"):
        StudySpec.from_mapping(tiny(vary=grid["vary"], study={"max_runs": 8}))
    spec = StudySpec.from_mapping(tiny(vary=grid["vary"], study={"max_runs": 9}))
    assert spec.n == 9 and spec.digest == StudySpec.from_mapping(grid).digest     # the limit decides no run
    rnd = {"study": {"name": "r", "design": "random", "n": spec_mod.MAX_RUNS + 1, "t_final": 1.0},
           "vary": {"x0.q1": {"range": [0.0, 1.0]}}}
    with pytest.raises(ConfigError, match=r"\[study\] n: 10,000,001 runs is more than the limit of 10,000,000"):
        StudySpec.from_mapping(rnd)
    assert StudySpec.from_mapping({**rnd, "study": {**rnd["study"], "max_runs": 10**8}}).n == 10**7 + 1
    for bad in (0, 2**63, 1.5, "many"):
        with pytest.raises(ConfigError, match=r"\[study\] max_runs"):
            StudySpec.from_mapping(tiny(study={"max_runs": bad}))


def big_random(n=10**8, dims=1):
    keys = ("plant.m", "plant.D_r", "x0.theta0", "gains.k2")[:dims]
    return StudySpec.from_mapping({"study": {"name": "huge", "design": "random", "n": n, "seed": 5, "chunk": 1000,
                                             "t_final": 2.0, "dt_out": 0.1, "max_runs": n},
                                   "scenario": {"reference": "circle", "plant": "constrained"},
                                   "vary": {k: {"range": [-0.3, 0.3]} if k != "gains.k2" else {"range": [1.0, 10.0]}
                                            for k in keys}})


def test_one_chunk_of_a_1e8_random_study_costs_its_own_size_only():
    spec = big_random(dims=4)
    start = 7 * 10**7 + 123                                    # anywhere in the study
    tracemalloc.start()
    kw = run_inputs(spec, start, start + spec.chunk)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    t0 = time.perf_counter()                                    # timed apart: tracemalloc slows allocation 10x
    again = run_inputs(spec, start, start + spec.chunk)
    wall = time.perf_counter() - t0
    assert kw["x0"].shape == (1000, 5) and np.array_equal(kw["x0"], again["x0"])
    # was 800 MB and ~1 s per dimension; now 2-3 MB, and 0.5 s on a quiet machine, most of it building each
    # run's controller with its gains (gains.k2) and the law's start heading (x0.theta0)
    assert peak < 8e6 and wall < 2.0, (peak, wall)


def test_random_design_is_drawn_in_seeded_blocks_independent_of_chunking():
    B = spec_mod.BLOCK
    n = 2 * B + 77
    data = {"study": {"name": "r", "design": "random", "n": n, "seed": 3, "t_final": 1.0},
            "vary": {"plant.m": {"range": [-0.3, 0.3]}, "plant.D_r": {"range": [-0.3, 0.3]},
                     "x0.q1": {"normal": [0, 2]}, "options.u_max": {"values": [10.0, float("inf")]}}}
    spec = StudySpec.from_mapping(data)
    full = design(spec)
    for a, b in ((0, 5), (B - 3, B + 4), (B - 1, 2 * B + 1), (2 * B, n), (n - 1, n)):
        part = design(spec, a, b)
        assert all(np.array_equal(part[k], full[k][a:b]) for k in full), (a, b)
    assert not np.array_equal(full["plant.m"], full["plant.D_r"])           # one stream per dimension
    # the documented streams: dimension j, block b  <-  SeedSequence(seed, spawn_key=(2, j, b))
    rng = np.random.default_rng(np.random.SeedSequence(3, spawn_key=(2, 1, 1)))
    assert np.array_equal(full["plant.D_r"][B:2 * B], rng.uniform(-0.3, 0.3, size=B))
    other = design(StudySpec.from_mapping({**data, "study": {**data["study"], "seed": 4}}), 0, 10)
    assert not np.array_equal(other["plant.m"], full["plant.m"][:10])


def test_grid_values_are_those_of_linspace_and_geomspace_bit_for_bit():
    rng = np.random.default_rng(1)
    for trial in range(400):
        n = int(rng.choice([1, 2, 3, 10, 101, 1000]))
        log = trial % 2 == 0
        lo = 10 ** rng.uniform(-9, 3) if log else rng.normal(0, 10)
        hi = lo * 10 ** rng.uniform(0, 6) if log else lo + abs(rng.normal(0, 10)) * (trial % 5 != 0)
        d = spec_mod.Dimension("x0.q1", range=(float(lo), float(hi)), n=n, log=log)
        idx = rng.integers(0, n, size=20)
        ref = (np.geomspace if log else np.linspace)(lo, hi, n)
        assert np.array_equal(d.grid_at(idx), ref[idx]) and np.array_equal(d.grid_values(), ref)


@pytest.mark.parametrize("section, value, key", [
    ("vary", {"x0.q1": {"values": [1.0, float("inf")]}}, "[vary] key 'x0.q1'.values"),
    ("vary", {"gains.k1": {"values": [float("-inf")]}}, "[vary] key 'gains.k1'.values"),
    ("scenario", {"radius": "five"}, "[scenario] radius"),
    ("scenario", {"radius": -5}, "[scenario] radius"),
    ("scenario", {"omega": float("inf")}, "[scenario] omega"),
    ("scenario", {"phase": True}, "[scenario] phase"),
    ("scenario", {"center": "origin"}, "[scenario] center"),
    ("scenario", {"center": [0, "a"]}, "[scenario] center"),
    ("scenario", {"reference": "point", "point": [1.0, float("nan")]}, "[scenario] point"),
    ("scenario", {"reference": ["circle"]}, "[scenario] reference"),
    ("scenario", {"plant": {"kind": "x"}}, "[scenario] plant"),
    ("scenario", {"terminal_tol": float("nan")}, "[scenario] terminal_tol"),
    ("scenario", {"release": float("inf")}, "[scenario] release"),
    ("scenario", {"release": 0.5}, "[scenario] release"),
    ("study", {"tol": float("inf")}, "[study] tol"),
    ("base", {"x0": [0, 0, float("inf"), 0, 0]}, "[base] x0"),
    ("base", {"gains": [1, float("inf"), 25, 10]}, "[base] gains"),
    ("base", {"gains": [1, -5, 25, 10]}, "[base] gains"),
    ("base", {"plant": {"m": float("nan")}}, "[base] plant.m"),
    ("base", {"plant_value": {"D_v": "big"}}, "[base] plant_value.D_v"),
    ("base", {"plant_value": {"m": -1.0}}, "[base] plant"),
    ("base", {"options": 3}, "[base] options"),
    ("base", {"options": {"u_max": "a"}}, "[base] options.u_max"),
    ("base", {"options": {"tau": float("inf")}}, "[base] options.tau"),
    ("engine", {"rtol": "tight"}, "[engine] rtol"),
    ("engine", {"h": float("inf")}, "[engine] h"),
    ("engine", {"max_steps": "many"}, "[engine] max_steps"),
    ("engine", {"method": 5}, "[engine] method"),
    ("model", {"m": float("inf")}, "[model] m"),
    ("plot", [{"type": "line", "x": "x0.theta0", "x_offset": float("inf")}], "[[plot]] #1 x_offset"),
])
def test_non_finite_and_wrongly_typed_values_name_their_key(section, value, key):
    with pytest.raises(ConfigError) as e:
        StudySpec.from_mapping(tiny(**{section: value}))
    assert key in one_line(e)


def test_the_trial_inputs_from_a_toml_file_name_their_key(tmp_path, capsys):
    f = tmp_path / "s.toml"
    for body, key in (('[vary]\n"x0.q1" = { values = [1, inf] }\n', "[vary] key 'x0.q1'.values"),
                      ('[scenario]\nradius = "five"\n', "[scenario] radius: must be a number (got 'five')")):
        f.write_text('[study]\nname = "s"\nt_final = 2.0\n' + body)
        assert main(["study", str(f), "--out", str(tmp_path / "s.parquet"), "--no-progress"]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and key in err and "s.toml" in err
    assert listing(tmp_path) == ["s.toml"]
