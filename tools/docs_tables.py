"""The docs' generated tables, written from the sources they describe (``make docs``).

    python tools/docs_tables.py --write    # rewrite every table that is stale
    python tools/docs_tables.py --check    # exit 1 naming each stale file and its first wrong row

Each table sits in a Markdown file between ``<!-- NAME:start -->`` and
``<!-- NAME:end -->``; only the text between the two markers is written, the
rest of the file is left as it is. The tables:

- README.md, ``code-map``: one row per top-level module or package of ``cmpx/``
  (a package's row lists its modules), then the folders around it;
- docs/code-map.md, ``code-map``: one row per file of ``cmpx/``;
- experiments/README.md, ``scripts``: one row per ``experiments/*.py``;
- docs/configuration.md, ``experiment-files``: one row per
  ``configs/experiment/*.yaml``.

A module's line is the first sentence of its docstring (numpydoc's one-line
summary, joined when it wraps), ``loop.c``'s that of its first comment, an
experiment file's that of its header comment. Only files tracked by git are listed, so that a module
half-written in somebody's working tree does not enter the docs before it is
committed.
"""

from __future__ import annotations

import argparse
import ast
import re
import subprocess
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# The folders around the package: what each holds does not follow from any
# one file, so it is written here once.
OTHER_ROWS = (
    ("configs/", "The Hydra configs and every default: one file per command, "
     "one group per swappable part ([docs/configuration.md]({docs}configuration.md))."),
    ("experiments/", "The scripts that make the committed results and figures "
     "([experiments/README.md]({root}experiments/README.md))."),
    ("tests/", "The test suite (`make test`; `make test-fast` without the slow ones)."),
    ("tools/", "Development tools: `docs_tables.py` writes this table (`make docs`)."),
    ("requirements.lock", "The exact versions `make install` pins to."),
)


@dataclass(frozen=True)
class Stale:
    """One generated table that differs from what is written in its file.

    Attributes
    ----------
    path : str
        The file, relative to the repository.
    line : int
        The 1-based line of the file where the first differing row is (or
        where it should be).
    expected, found : str
        That row as the generator writes it, and as the file has it
        (``(no row)`` when one side has fewer rows).
    """

    path: str
    line: int
    expected: str
    found: str

    def __str__(self) -> str:
        return (f"{self.path}:{self.line}: stale (run `make docs`); first differing row\n"
                f"  expected: {self.expected}\n  found:    {self.found}")


# --- the sources ----------------------------------------------------------------------------


def tracked(root: Path, *dirs: str) -> list[str]:
    """The files under ``dirs`` that git tracks and that exist, sorted.

    Parameters
    ----------
    root : Path
        The repository.
    *dirs : str
        Folders relative to ``root``.

    Returns
    -------
    list of str
        Paths relative to ``root`` with ``/`` separators.
    """
    out = subprocess.run(["git", "-C", str(root), "ls-files", "-z", "--", *dirs],
                         capture_output=True, text=True, check=True).stdout
    # A file deleted in the working tree but not yet from the index is not listed.
    return sorted(p for p in out.split("\0") if p and (root / p).is_file())


def markdown(text: str) -> str:
    """One table cell from reStructuredText: literals and roles in backticks, pipes escaped."""
    text = " ".join(text.split())
    text = re.sub(r":[\w:]+:`~?([^`]+)`", r"`\1`", text)  # :func:`x` -> `x`
    return text.replace("``", "`").replace("|", r"\|")


def first_sentence(lines: Iterable[str]) -> str:
    """The first sentence of the first paragraph, joined into one line.

    A sentence ends at ``.``, ``?`` or ``!`` before a capital letter or the end
    of the paragraph, so that "Fig. 4" or "e.g. the" does not end one.
    """
    para = []
    for line in lines:
        if not line.strip():
            if para:
                break
            continue
        para.append(line.strip())
    text = " ".join(para)
    match = re.match(r"(.*?[.?!])(\s+[A-Z]|$)", text)
    return match[1] if match else text


def summary(path: Path) -> str:
    """A file's one line: a module's docstring summary, a C file's first comment's.

    Parameters
    ----------
    path : Path
        A ``.py`` or ``.c`` file.

    Returns
    -------
    str
        The line as a Markdown table cell; ``(no docstring)`` when there is none.
    """
    text = path.read_text(encoding="utf-8")
    if path.suffix == ".c":
        match = re.search(r"/\*(.*?)\*/", text, re.S)
        doc = ("\n".join(re.sub(r"^\s*\*?", "", line) for line in match[1].splitlines())
               if match else None)
    else:
        doc = ast.get_docstring(ast.parse(text, filename=str(path)))
    line = first_sentence(doc.splitlines()) if doc else ""
    return markdown(line) if line else "(no docstring)"


def yaml_summary(path: Path) -> str:
    """The first sentence of a YAML file's header comment (after ``# @package``)."""
    comment = []
    for line in path.read_text(encoding="utf-8").splitlines():
        if not line.startswith("#"):
            break
        if not line.startswith("# @package"):
            comment.append(line.lstrip("#").strip())
    return markdown(first_sentence(comment)) or "(no comment)"


def imported_modules(root: Path, path: Path, package: str) -> list[str]:
    """The modules of ``package`` a script imports, anywhere in it, sorted.

    Parameters
    ----------
    root : Path
        The repository.
    path : Path
        A Python script.
    package : str
        A dotted package name, e.g. ``cmpx.analysis``.

    Returns
    -------
    list of str
        The modules' names relative to ``package`` (``from package import mod``
        counts when ``mod`` is a module of it).
    """
    pkg_dir = root.joinpath(*package.split("."))
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module:
            names = [node.module]
            if node.module == package:
                names += [f"{package}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        for name in names:
            if name.startswith(package + "."):
                mod = name[len(package) + 1:].split(".")[0]
                if (pkg_dir / f"{mod}.py").is_file() or (pkg_dir / mod).is_dir():
                    found.add(mod)
    return sorted(found)


# --- the tables -------------------------------------------------------------------------------


def table(header: tuple[str, ...], rows: Iterable[tuple[str, ...]]) -> list[str]:
    """A Markdown table's lines."""
    lines = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    return lines + ["| " + " | ".join(row) + " |" for row in rows]


def _module_order(path: str) -> tuple:
    # A package's __init__.py first, as the package's own line.
    parts = path.split("/")
    return (*parts[:-1], "" if parts[-1] == "__init__.py" else parts[-1])


def code_map_files(root: Path) -> list[str]:
    """The files of ``cmpx/`` the code map lists: every module and the native loop's C."""
    files = [p for p in tracked(root, "cmpx") if p.endswith((".py", ".c"))]
    return sorted(files, key=_module_order)


def package_map(root: Path) -> list[str]:
    """README.md's code map: one row per top-level module or package of ``cmpx/``."""
    rows: dict[str, list] = {}
    for path in code_map_files(root):
        parts = path.split("/")[1:]
        if parts == ["__init__.py"]:
            continue  # the package itself: the README's title says what it is
        if len(parts) == 1:
            rows[path] = [summary(root / path), []]
            continue
        entry = rows.setdefault(f"cmpx/{parts[0]}/", ["(no `__init__.py` docstring)", []])
        rest = "/".join(parts[1:])
        if rest == "__init__.py":
            entry[0] = summary(root / path)
        else:
            entry[1].append("`" + rest.removesuffix(".py") + "`")
    cells = [(f"`{key}`", job, ", ".join(mods)) for key, (job, mods) in rows.items()]
    others = [(f"`{key}`", job.format(root="", docs="docs/"), "") for key, job in OTHER_ROWS]
    return table(("module or package", "its one job", "its modules"), cells + others)


def module_map(root: Path) -> list[str]:
    """docs/code-map.md's table: one row per file of ``cmpx/``."""
    cells = [(f"`{path}`", summary(root / path)) for path in code_map_files(root)]
    others = [(f"`{key}`", job.format(root="../", docs=""))
              for key, job in OTHER_ROWS]
    return table(("file", "its one job"), cells + others)


def script_table(root: Path) -> list[str]:
    """experiments/README.md's table: one row per script."""
    rows = []
    for path in tracked(root, "experiments"):
        if Path(path).parent.as_posix() != "experiments" or not path.endswith(".py"):
            continue
        mods = imported_modules(root, root / path, "cmpx.analysis")
        rows.append((f"`{Path(path).name}`", summary(root / path),
                     ", ".join(f"`{m}`" for m in mods)))
    return table(("script", "what it does", "its `cmpx.analysis` modules"), rows)


def experiment_files(root: Path) -> list[str]:
    """docs/configuration.md's list of ``experiment=`` options, from ``configs/experiment/``."""
    rows = [(f"`experiment={Path(p).stem}`", yaml_summary(root / p))
            for p in tracked(root, "configs/experiment") if p.endswith(".yaml")]
    return table(("option", "what it sets"), rows)


# (file, marker name, table) for every generated table
TABLES: tuple[tuple[str, str, Callable[[Path], list[str]]], ...] = (
    ("README.md", "code-map", package_map),
    ("docs/code-map.md", "code-map", module_map),
    ("experiments/README.md", "scripts", script_table),
    ("docs/configuration.md", "experiment-files", experiment_files),
)


# --- writing and checking ---------------------------------------------------------------------


def between_markers(text: str, name: str, path: str) -> tuple[int, int]:
    """The line range strictly between a file's two markers (0-based, end exclusive).

    Raises
    ------
    ValueError
        When either marker is missing, doubled or out of order.
    """
    lines = text.splitlines()
    start, end = f"<!-- {name}:start -->", f"<!-- {name}:end -->"
    where = {m: [i for i, line in enumerate(lines) if line.strip() == m] for m in (start, end)}
    if len(where[start]) != 1 or len(where[end]) != 1 or where[start][0] > where[end][0]:
        raise ValueError(f"{path}: needs exactly one `{start}` line and, after it, "
                         f"one `{end}` line")
    return where[start][0] + 1, where[end][0]


def stale(root: Path = ROOT) -> list[Stale]:
    """Every generated table that is not what the generator writes now.

    Parameters
    ----------
    root : Path
        The repository.

    Returns
    -------
    list of Stale
        One per stale file, with its first differing row; empty when all are current.
    """
    out = []
    for path, name, make in TABLES:
        text = (root / path).read_text(encoding="utf-8")
        lo, hi = between_markers(text, name, path)
        found, expected = text.splitlines()[lo:hi], make(root)
        for i in range(max(len(found), len(expected))):
            want = expected[i] if i < len(expected) else "(no row)"
            have = found[i] if i < len(found) else "(no row)"
            if want != have:
                out.append(Stale(path, lo + i + 1, want, have))
                break
    return out


def write(root: Path = ROOT) -> list[str]:
    """Rewrite every stale table in place.

    Returns
    -------
    list of str
        The files rewritten.
    """
    written = []
    for path, name, make in TABLES:
        text = (root / path).read_text(encoding="utf-8")
        lo, hi = between_markers(text, name, path)
        lines = text.splitlines()
        new = "\n".join(lines[:lo] + make(root) + lines[hi:]) + "\n"
        if new != text:
            (root / path).write_text(new, encoding="utf-8")
            written.append(path)
    return written


def main(argv: list[str] | None = None, root: Path = ROOT) -> int:
    """The command line: ``--write`` or ``--check``.

    Returns
    -------
    int
        The exit code: 1 when ``--check`` finds a stale table, 2 when a marker
        is missing, else 0.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--write", action="store_true", help="rewrite the stale tables")
    mode.add_argument("--check", action="store_true", help="exit 1 if any table is stale")
    args = parser.parse_args(argv)
    try:
        if args.write:
            for path in write(root):
                print(f"wrote {path}")
            return 0
        problems = stale(root)
    except ValueError as exc:  # a marker missing
        print(f"docs_tables: {exc}", file=sys.stderr)
        return 2
    except (OSError, subprocess.CalledProcessError) as exc:
        print(f"docs_tables: the tables list the files git tracks, so this needs git and "
              f"a checkout ({exc})", file=sys.stderr)
        return 2
    for problem in problems:
        print(problem, file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
