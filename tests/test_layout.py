"""The layout shows the design: no import circles, no file outside the project cited, no dead names."""
import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "src" / "nhtrack"


def _module_name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports() -> dict[str, set[str]]:
    """Module-level imports of nhtrack modules by nhtrack modules (imports inside functions are lazy)."""
    graph: dict[str, set[str]] = {}
    for f in PKG.rglob("*.py"):
        mod = _module_name(f)
        pkg = mod if f.name == "__init__.py" else mod.rsplit(".", 1)[0]
        deps = set()
        for node in ast.parse(f.read_text()).body:
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")
                    base = base[:len(base) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                if target.startswith("nhtrack"):
                    deps.add(target)
                    deps.update(f"{target}.{a.name}" for a in node.names)
            elif isinstance(node, ast.Import):
                deps.update(a.name for a in node.names if a.name.startswith("nhtrack"))
        graph[mod] = deps
    mods = set(graph)
    return {m: {d for d in deps if d in mods and d != m} for m, deps in graph.items()}


def test_no_import_circles():
    graph = _imports()
    # a package's __init__ re-exporting its submodules is not a circle of design: drop package -> child edges
    for m in graph:
        graph[m] = {d for d in graph[m] if not d.startswith(m + ".")}
    seen, stack, cycles = set(), [], []

    def visit(m):
        if m in stack:
            cycles.append(stack[stack.index(m):] + [m])
            return
        if m in seen:
            return
        seen.add(m)
        stack.append(m)
        for d in sorted(graph[m]):
            visit(d)
        stack.pop()

    for m in sorted(graph):
        visit(m)
    assert not cycles, cycles


def test_the_project_cites_nothing_outside_itself():
    files = [*PKG.rglob("*.py"), ROOT / "README.md", *(ROOT / "docs").glob("*.md")]
    offenders = [str(f.relative_to(ROOT)) for f in files if re.search(r"\.\./shared|shared/paper|NOTES\.md|NOTES \d",
                                                                      f.read_text())]
    assert not offenders, offenders


def test_the_hand_written_auv_and_the_toolkit_are_apart():
    """vehicles/auv does not import the symbolic toolkit, and the toolkit does not import the AUV's model."""
    graph = _imports()
    auv = [m for m in graph if m.startswith("nhtrack.vehicles.auv")]
    sym = [m for m in graph if m.startswith("nhtrack.vehicles.symbolic")]
    assert not any(d.startswith("nhtrack.vehicles.symbolic") for m in auv for d in graph[m])
    assert not any(d.startswith("nhtrack.vehicles.auv.model") for m in sym for d in graph[m])


def _unit(module: str) -> str:
    """The package-level unit of a module: ``nhtrack.loop.compose`` -> ``nhtrack.loop``; a root module is its own."""
    return ".".join(module.split(".")[:2])


def _all_imports() -> dict[str, set[str]]:
    """Every import of an nhtrack module by an nhtrack module, counting those inside functions, by unit."""
    graph: dict[str, set[str]] = {}
    for f in PKG.rglob("*.py"):
        mod = _module_name(f)
        pkg = mod if f.name == "__init__.py" else mod.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom):
                base = pkg.split(".")[:len(pkg.split(".")) - node.level + 1] if node.level else []
                target = ".".join(base + ([node.module] if node.module else [])) if node.level else node.module
                targets = [f"{target}.{a.name}" for a in node.names] if node.module is None else [target]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                continue
            for t in targets:
                if t and t.startswith("nhtrack.") and _unit(t) != _unit(mod) and mod != "nhtrack":
                    graph.setdefault(_unit(mod), set()).add(_unit(t))
    return graph


def test_no_package_level_cycle_counting_imports_inside_functions():
    """The units (sub-packages and root modules) import each other in one direction only, lazy imports too."""
    graph = _all_imports()

    def reaches(a: str, b: str, seen: set[str]) -> bool:
        return a == b or (a not in seen and not seen.add(a) and any(reaches(n, b, seen) for n in graph.get(a, ())))

    cycles = sorted((u, t) for u in graph for t in graph[u] if reaches(t, u, set()))
    assert not cycles, cycles
    # the leaves several packages need sit at the root, and import no sub-package
    for leaf in ("nhtrack.status", "nhtrack.metrics", "nhtrack.slots", "nhtrack.errors", "nhtrack.plugins"):
        assert not {t for t in graph.get(leaf, ()) if t.count(".") == 1 and (PKG / t.split(".")[1]).is_dir()}, leaf
