"""The project's own documents: docs/paper-notes.md, and the citations that point to it.

docs/paper-notes.md keeps the numbering of the project's reading notes (§1-§15) plus §16, so a
docstring can cite ``docs/paper-notes.md §N``. Nothing a user receives may point outside the
repository.
"""
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER_NOTES = ROOT / "docs" / "paper-notes.md"
SECTION = re.compile(r"^## §(\d+)\. \S.*$", flags=re.M)
N_SECTIONS = 16
# build output and caches, not the project's files (pip writes a copy of the README into egg-info)
SKIP_DIRS = {"__pycache__", ".pytest_cache", ".hypothesis", "_build"}


def _project_files():
    """The files under src/ and docs/, and README.md, without caches or build output."""
    yield ROOT / "README.md"
    for top in ("src", "docs"):
        for path in sorted((ROOT / top).rglob("*")):
            rel = path.relative_to(ROOT).parts
            if not path.is_file() or any(p in SKIP_DIRS or p.endswith(".egg-info") for p in rel):
                continue
            yield path


def test_paper_notes_has_sections_1_to_16_in_order():
    assert PAPER_NOTES.is_file(), "docs/paper-notes.md is missing"
    numbers = [int(n) for n in SECTION.findall(PAPER_NOTES.read_text(encoding="utf-8"))]
    assert numbers == list(range(1, N_SECTIONS + 1))


def test_citations_of_paper_notes_name_existing_sections():
    cited = []
    for path in _project_files():
        text = path.read_bytes().decode("utf-8", errors="ignore")
        for m in re.finditer(r"paper-notes\.md,? §§?(\d+)(?:\s*[-–]\s*§?(\d+))?", text):
            cited += [(path.relative_to(ROOT), int(n)) for n in m.groups() if n]
    bad = [(str(p), n) for p, n in cited if not 1 <= n <= N_SECTIONS]
    assert not bad, f"citations of sections that docs/paper-notes.md does not have: {bad}"


def test_no_file_points_outside_the_repository():
    offenders = [str(p.relative_to(ROOT)) for p in _project_files() if b"shared/" in p.read_bytes()]
    assert not offenders, f"files that cite a path users do not have ('shared/'): {offenders}"


# -- docs/changes-0.2.md: the 0.1 -> 0.2 map names what exists, and what it says is gone is gone -------------
CHANGES = ROOT / "docs" / "changes-0.2.md"


def _expand(name: str) -> list[str]:
    """``nhtrack.app.{cli, plots}`` -> ``nhtrack.app.cli``, ``nhtrack.app.plots``."""
    m = re.fullmatch(r"(.*)\{([^}]*)\}(.*)", name)
    if not m:
        return [name]
    return [f"{m.group(1)}{part.strip()}{m.group(3)}" for part in m.group(2).split(",")]


def _map_rows() -> list[tuple[str, str]]:
    rows = []
    for line in CHANGES.read_text(encoding="utf-8").splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("| `") and len(cells) == 2:
            rows.append((cells[0], cells[1]))
    return rows


def _resolve(dotted: str):
    """The module, or the attribute of the longest importable prefix, that ``dotted`` names; None if none."""
    import importlib
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            if not hasattr(obj, attr):
                return None
            obj = getattr(obj, attr)
        return obj
    return None


def test_the_0_2_names_of_the_map_exist():
    rows = _map_rows()
    assert len(rows) >= 15, "the 'Where things are' table of docs/changes-0.2.md"
    named = [n for _, new in rows for m in re.finditer(r"`(nhtrack\.[^`]+)`", new) for n in _expand(m.group(1))]
    assert len(named) >= 20
    missing = [n for n in named if _resolve(n) is None]
    assert not missing, f"docs/changes-0.2.md names what 0.2 does not have: {missing}"


def test_the_0_1_modules_of_the_map_are_gone():
    import importlib.util
    old = [n for old, _ in _map_rows() for m in re.finditer(r"`(nhtrack\.[^`]+)`", old) for n in _expand(m.group(1))]
    # the 0.1 module of each name: its first two parts (nhtrack.sim, nhtrack.cli), and control.references whole
    # (nhtrack.control stays, for the gains and the law)
    mods = sorted({".".join(n.split(".")[:3 if n.startswith("nhtrack.control.") else 2]) for n in old})
    assert {"nhtrack.params", "nhtrack.sim", "nhtrack.analysis", "nhtrack.model", "nhtrack.cli", "nhtrack.plots",
            "nhtrack.control.references"} <= set(mods)
    still = [n for n in mods if importlib.util.find_spec(n) is not None]
    assert not still, f"0.1 modules that still import: {still}"


def test_what_the_map_says_is_gone_is_gone():
    import nhtrack
    from nhtrack import AUVParams, Gains, GeometricController, PlantOptions, UnconstrainedPlant
    from nhtrack.solvers import compiled
    for obj in (AUVParams(), Gains(), PlantOptions()):
        assert not hasattr(obj, "to_array"), type(obj).__name__
    assert not hasattr(compiled, "run_arrays") and not hasattr(compiled, "warm_up")
    assert not hasattr(nhtrack, "ShapedPlant") and not hasattr(nhtrack, "ControllerState")
    import dataclasses
    assert not {"current", "u_max", "delta_max"} & {f.name for f in dataclasses.fields(UnconstrainedPlant)}
    assert callable(GeometricController().evaluate)


def test_citations_of_baselines_name_existing_sections():
    heads = set(re.findall(r"^## §(\d+) ", (ROOT / "docs" / "baselines.md").read_text(encoding="utf-8"), flags=re.M))
    cited = []
    for path in _project_files():
        text = path.read_bytes().decode("utf-8", errors="ignore")
        cited += [(path.relative_to(ROOT), n) for n in re.findall(r"baselines\.md §(\d+)", text)]
    assert len(cited) >= 5
    assert [c for c in cited if c[1] not in heads] == []
