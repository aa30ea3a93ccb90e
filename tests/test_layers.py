"""The structure of cmpx/ as its imports draw it: the layers of
docs/development.md, each importing only from its own and lower ones; no cycle
(imports inside functions counted); the command layer imported by the CLI alone;
no private name taken across modules; the physics composing no config and
knowing no task."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "cmpx"


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _imports(path: Path) -> list[tuple[str, list[str], int]]:
    """Every ``import`` / ``from ... import`` of cmpx in a file, at any depth:
    (module, names, line)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.split(".")[0] == "cmpx":
                found.append((node.module, [a.name for a in node.names], node.lineno))
        elif isinstance(node, ast.Import):
            found += [(a.name, [], node.lineno) for a in node.names
                      if a.name.split(".")[0] == "cmpx"]
    return found


def _targets(module: str, names: list[str]) -> set[str]:
    """The cmpx modules an import loads: ``from cmpx.a import b`` is cmpx.a.b where
    that is a module, else cmpx.a."""
    out = set()
    for name in names or [None]:
        sub = f"{module}.{name}" if name else None
        out.add(sub if sub in MODULES else module)
    return {t for t in out if t in MODULES}


def _graph() -> dict[str, set[str]]:
    return {m: set().union(*(_targets(mod, names) for mod, names, _ in _imports(p))) - {m}
            for m, p in MODULES.items()}


def test_the_import_graph_has_no_cycle():
    graph = _graph()
    # A package's __init__ that loads its public names lazily (PEP 562) imports
    # them on first use only; its edges do not make a load-time cycle.
    graph["cmpx"] = set()
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                cycles.append(stack[stack.index(n):] + [n])
            elif n not in state:
                visit(n)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles[:5])


def test_only_the_cli_imports_the_commands():
    bad = [f"{m}:{line} imports {mod}" for m, p in MODULES.items()
           if not (m == "cmpx.cli" or m.startswith("cmpx.commands"))
           for mod, _, line in _imports(p)
           if mod in ("cmpx.cli", "cmpx.commands") or mod.startswith("cmpx.commands.")]
    assert not bad, bad


def test_no_private_name_is_taken_across_modules():
    bad = [f"{m}:{line} takes {name} from {mod}" for m, p in MODULES.items()
           for mod, names, line in _imports(p) for name in names
           if name.startswith("_") and not name.startswith("__")]
    assert not bad, bad


@pytest.mark.parametrize("where", ["cmpx/sim", "cmpx/tasks", "cmpx/execution.py"])
def test_the_physics_composes_no_config(where):
    paths = [ROOT / where] if where.endswith(".py") else sorted((ROOT / where).rglob("*.py"))
    bad = [f"{p.relative_to(ROOT)}:{n.lineno}" for p in paths
           for n in ast.walk(ast.parse(p.read_text(encoding="utf-8")))
           if isinstance(n, ast.Call) and getattr(n.func, "id", getattr(n.func, "attr", None))
           in ("default_conf", "compose", "compose_conf")]
    assert not bad, bad


@pytest.mark.parametrize("module", ["cmpx.execution", "cmpx.learner"])
def test_the_loop_and_the_learner_know_no_task(module):
    bad = [mod for mod, _, _ in _imports(MODULES[module]) if mod.startswith("cmpx.tasks")]
    assert not bad, bad


#: The layers of docs/development.md, from the bottom up: a module's layer is that
#: of the longest prefix naming it. A module imports from its own layer and those
#: below it only.
LAYERS = (
    ("foundations", ("cmpx.errors", "cmpx.blas", "cmpx.provenance", "cmpx.cache",
                     "cmpx.registry", "cmpx.convergence", "cmpx.output.atomic")),
    ("configuration", ("cmpx.config", "cmpx.order", "cmpx.layout")),
    ("numerics", ("cmpx.primitives", "cmpx.control", "cmpx.qfilter", "cmpx.database")),
    ("simulation", ("cmpx.sim", "cmpx.native", "cmpx.execution", "cmpx.task_model")),
    ("tasks", ("cmpx.tasks",)),
    ("learning", ("cmpx.learner", "cmpx.stability", "cmpx.protocols", "cmpx.seeding",
                  "cmpx.rl")),
    ("output", ("cmpx.output",)),
    ("runs", ("cmpx.checks", "cmpx.result", "cmpx.rl.runs", "cmpx.api", "cmpx.render",
              "cmpx.analysis")),
    ("command line", ("cmpx.commands", "cmpx.cli")),
)


def _layer(module: str) -> int | None:
    best = None
    for i, (_, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and (
                    best is None or len(prefix) > best[1]):
                best = (i, len(prefix))
    return None if best is None else best[0]


def test_every_module_has_a_layer():
    assert [m for m in MODULES if m != "cmpx" and _layer(m) is None] == []


def test_imports_go_down_the_layers_only():
    graph = _graph()
    up = [f"{a} ({LAYERS[_layer(a)][0]}) imports {b} ({LAYERS[_layer(b)][0]})"
          for a in sorted(graph) if a != "cmpx" for b in sorted(graph[a])
          if b != "cmpx" and _layer(b) > _layer(a)]
    assert not up, up


def test_the_layers_are_the_ones_the_docs_list():
    text = (ROOT / "docs" / "development.md").read_text(encoding="utf-8")
    listed = [line.split("|")[2].strip() for line in text.splitlines()
              if line.startswith("| ") and line.split("|")[1].strip().isdigit()]
    assert listed == [name for name, _ in LAYERS]
