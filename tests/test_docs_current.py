"""The docs' generated tables are what ``make docs`` (tools/docs_tables.py) writes now.

A module's line in the code map is its docstring's first sentence, and a
script's line in experiments/README.md likewise: a changed docstring, a new
module or a new experiment file leaves a table stale until ``make docs``.
"""

import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load_tool():
    # tools/ is not a package: the tool is a script, loaded here by its path.
    spec = importlib.util.spec_from_file_location("docs_tables", ROOT / "tools" / "docs_tables.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses looks the module up by name
    spec.loader.exec_module(module)
    return module


docs_tables = _load_tool()

needs_git = pytest.mark.skipif(shutil.which("git") is None, reason="the tables list git's files")


@needs_git
def test_the_generated_tables_are_current():
    problems = docs_tables.stale(ROOT)
    assert not problems, "\n".join(map(str, problems))


def _repo(root: Path) -> Path:
    """A small repository with every file the tables are made from."""
    files = {
        "cmpx/__init__.py": '"""The package."""\n',
        "cmpx/solo.py": '"""One job, with ``code`` and a\nwrapped summary. More here."""\n',
        "cmpx/pkg/__init__.py": '"""A package (Fig. 4 of it)."""\n',
        "cmpx/pkg/part.py": '"""A part: in | out, :func:`f`."""\n',
        "cmpx/native/__init__.py": '"""Native."""\n',
        "cmpx/native/loop.c": "/* The loop in C.\n *\n * Details.\n */\nint x;\n",
        "experiments/run.py": '"""Runs it."""\nfrom cmpx.analysis import grid\n',
        "cmpx/analysis/__init__.py": '"""Shared."""\n',
        "cmpx/analysis/grid.py": '"""Grid."""\n',
        "configs/experiment/small.yaml": "# @package _global_\n# Small. The rest.\nseed: 0\n",
    }
    for name, marker in (("README.md", "code-map"), ("docs/code-map.md", "code-map"),
                         ("experiments/README.md", "scripts"),
                         ("docs/configuration.md", "experiment-files")):
        files[name] = f"# {name}\n\n<!-- {marker}:start -->\n<!-- {marker}:end -->\n\nAfter.\n"
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    subprocess.run(["git", "init", "-q", str(root)], check=True)
    subprocess.run(["git", "-C", str(root), "add", "."], check=True)
    return root


@needs_git
def test_write_makes_every_table_and_check_then_passes(tmp_path):
    root = _repo(tmp_path)
    assert len(docs_tables.stale(root)) == 4
    assert set(docs_tables.write(root)) == {"README.md", "docs/code-map.md",
                                            "experiments/README.md", "docs/configuration.md"}
    assert docs_tables.stale(root) == [] and docs_tables.write(root) == []

    readme = (root / "README.md").read_text()
    assert readme.startswith("# README.md\n\n<!-- code-map:start -->\n")
    assert readme.endswith("<!-- code-map:end -->\n\nAfter.\n")
    assert "| `cmpx/solo.py` | One job, with `code` and a wrapped summary. |  |" in readme
    assert "| `cmpx/pkg/` | A package (Fig. 4 of it). | `part` |" in readme
    assert "| `cmpx/native/` | Native. | `loop.c` |" in readme
    full = (root / "docs/code-map.md").read_text()
    assert "| `cmpx/pkg/part.py` | A part: in \\| out, `f`. |" in full
    assert "| `cmpx/native/loop.c` | The loop in C. |" in full
    assert full.index("`cmpx/pkg/__init__.py`") < full.index("`cmpx/pkg/part.py`")
    assert "| `run.py` | Runs it. | `grid` |" in (root / "experiments/README.md").read_text()
    assert "| `experiment=small` | Small. |" in (root / "docs/configuration.md").read_text()


@needs_git
def test_check_names_the_stale_file_and_its_first_differing_row(tmp_path, capsys):
    root = _repo(tmp_path)
    docs_tables.write(root)
    (root / "cmpx/pkg/part.py").write_text('"""A new line."""\n')
    (root / "cmpx/untracked.py").write_text('"""Not in git yet."""\n')
    problems = docs_tables.stale(root)
    assert [p.path for p in problems] == ["docs/code-map.md"]
    (problem,) = problems
    assert problem.expected == "| `cmpx/pkg/part.py` | A new line. |"
    lines = (root / "docs/code-map.md").read_text().splitlines()
    assert lines[problem.line - 1] == problem.found
    assert "docs/code-map.md:" in str(problem) and "make docs" in str(problem)

    assert "untracked" not in "".join(docs_tables.module_map(root))

    assert docs_tables.main(["--check"], root) == 1
    assert "docs/code-map.md:" in capsys.readouterr().err
    assert docs_tables.main(["--write"], root) == 0
    assert docs_tables.main(["--check"], root) == 0


def test_a_missing_marker_names_the_file():
    with pytest.raises(ValueError, match="README.md: needs exactly one `<!-- code-map:start -->`"):
        docs_tables.between_markers("# no markers\n", "code-map", "README.md")
