"""The README's code runs as written: every Python block in a fresh interpreter, every CLI line.

A Python block whose first line is ``# file: NAME.py`` is a file the README asks the reader to
save; it is written into the working folder (and imported), as the reader would.
"""
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import nhtrack

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
BLOCKS = re.findall(r"```(\w+)\n(.*?)```", README, flags=re.S)
PYTHON = [b for lang, b in BLOCKS if lang == "python"]
FILES = {m.group(1): b for lang, b in BLOCKS if lang in ("python", "toml") and (m := re.match(r"# file: (\S+)\n", b))}
SCRIPTS = [b for b in PYTHON if not b.startswith("# file: ")]


def _blocks() -> list[list[list[str]]]:
    """The CLI lines of each bash block, in order (a reader pastes a block: ``nhtrack animate run.csv`` may
    draw the CSV the line above wrote)."""
    out = []
    for lang, block in BLOCKS:
        if lang != "bash":
            continue
        lines = [shlex.split(line)[1:] for line in (raw.split("  #")[0].strip()
                                                    for raw in block.replace("\\\n", " ").splitlines())
                 if line.startswith("nhtrack ")]
        if lines:
            out.append(lines)
    return out


CLI_BLOCKS = _blocks()
COMMANDS = [argv for block in CLI_BLOCKS for argv in block]
#: commands the README shows that need a cluster or a long run; they are parsed, not run
PARSE_ONLY = ("--scheduler", "--local-cluster", "reproduce", "study")


def _parse_only(argv: list[str]) -> bool:
    line = " ".join(argv)
    return any(a in PARSE_ONLY for a in argv) or line.endswith("--out cmp")


@pytest.fixture
def folder(tmp_path):
    shutil.copytree(ROOT / "studies", tmp_path / "studies")
    for name, text in FILES.items():
        (tmp_path / name).write_text(text)
    return tmp_path


def test_the_readme_has_code():
    assert len(SCRIPTS) >= 5 and len(COMMANDS) >= 8 and "mymod.py" in FILES


#: the fresh interpreter imports the nhtrack under test (not whatever is installed): a relative
#: PYTHONPATH such as ``src`` would not survive the change of folder
PACKAGE_DIR = str(Path(nhtrack.__file__).resolve().parents[1])


@pytest.mark.parametrize("block", SCRIPTS, ids=[f"python-{i}" for i in range(len(SCRIPTS))])
def test_python_block_runs(block, folder):
    path = [PACKAGE_DIR] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(path))
    proc = subprocess.run([sys.executable, "-c", block], cwd=folder, capture_output=True, text=True, timeout=300,
                          env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]


@pytest.mark.parametrize("block", CLI_BLOCKS, ids=[" ".join(b[0][:3]) for b in CLI_BLOCKS])
def test_cli_block_runs(block, folder, monkeypatch, capsys):
    """Every line of a bash block parses; those that are not parse-only run in order, each with exit 0."""
    from nhtrack.app.cli import build_parser, main
    for argv in block:
        build_parser().parse_args(argv)
    monkeypatch.chdir(folder)
    monkeypatch.syspath_prepend(str(folder))
    for argv in block:
        if not _parse_only(argv):                       # the full comparison: tests/test_compare.py runs it small
            assert main(argv) == 0, (argv, capsys.readouterr().err)


def _outputs_of_readme() -> set[str]:
    """Every file or folder the README's commands and code write in the project folder."""
    names: set[str] = set()
    for argv in COMMANDS:
        for opt in ("--out", "--animate", "--save-config"):
            if opt in argv and "FILE" not in argv[argv.index(opt) + 1]:
                folder = opt == "--out" and argv[0] in ("compare", "reproduce", "export-c")
                names.add(argv[argv.index(opt) + 1] + ("/" if folder else ""))
        if argv[0] == "simulate" and "--out" in argv:
            names.add(argv[argv.index("--out") + 1] + ".toml")        # the CSV's sidecar
    names.update(re.findall(r"""to_csv\("([^"]+)"\)""", README))
    names.update(re.findall(r"""run_study\([^,]+, "([^"]+)\"""", README))
    return names


def test_gitignore_covers_what_the_readme_writes():
    """After the README's commands, git status shows nothing new: .gitignore covers each output."""
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("needs git and the project's checkout")
    names = sorted(_outputs_of_readme())
    assert {"circle.csv", "circle.csv.toml", "mine.csv.toml", "circle.gif", "run2.toml"} <= set(names)
    ignored = subprocess.run(["git", "check-ignore", "--no-index", *names], cwd=ROOT, capture_output=True,
                             text=True).stdout.split()
    assert sorted(ignored) == names, f"not ignored: {sorted(set(names) - set(ignored))}"
