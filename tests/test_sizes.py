"""The size limits of cmpx/: no module over 400 lines of code, no function body
over 80.

How lines are counted (from the source's tokens and its syntax tree, not its
text alone):

* A **code line** is a physical line that a token other than a comment, a
  newline or an indent/dedent lies on or spans, and that is not a line of a
  docstring. A statement or a bracketed expression over several lines counts
  each line that holds a token of it (a blank or comment-only line inside
  brackets does not count); a string literal that is not a docstring counts
  every line it spans. A docstring is the string-literal statement that opens
  a module, a class or a function, all its lines.
* A **module's size** is its number of code lines.
* A **function's body size** (``def`` and ``async def``, methods and nested
  functions included, each measured on its own) is the number of code lines
  from the first statement after its docstring to its last line: the
  signature and decorators are not counted, nor its docstring, nor blank or
  comment-only lines; the lines of functions nested in it count towards it
  (their docstrings do not).

A violator is named ``path`` (a module) or ``path::Qual.name`` (a function)
with its count.
"""

from __future__ import annotations

import ast
import bisect
import functools
import io
import tokenize
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "cmpx"

MODULE_LIMIT = 400
BODY_LIMIT = 80

# Known exceptions, in files whose owners are splitting them: name -> the count
# measured when it was listed. Each must still exist and still be over its limit
# (test_the_known_exceptions_are_still_over), so a fixed one has to be taken off
# this list rather than linger; nothing else may be over.
KNOWN: dict[str, int] = {}

_NOT_CODE = {tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE, tokenize.INDENT,
             tokenize.DEDENT, tokenize.ENCODING, tokenize.ENDMARKER}
_SCOPES = (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)
_FUNCTIONS = (ast.FunctionDef, ast.AsyncFunctionDef)


def _docstring(body: list[ast.stmt]) -> ast.Expr | None:
    first = body[0] if body else None
    if (isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant)
            and isinstance(first.value.value, str)):
        return first
    return None


def code_lines(source: str, tree: ast.Module | None = None) -> set[int]:
    """The numbers (1-based) of the code lines of ``source`` (``tree``: its
    syntax tree, if parsed already)."""
    lines: set[int] = set()
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type not in _NOT_CODE:
            lines.update(range(tok.start[0], tok.end[0] + 1))
    for node in ast.walk(ast.parse(source) if tree is None else tree):
        doc = _docstring(node.body) if isinstance(node, _SCOPES) else None
        if doc is not None:
            lines.difference_update(range(doc.lineno, doc.end_lineno + 1))
    return lines


def function_bodies(source: str, code: set[int] | None = None,
                    tree: ast.Module | None = None) -> dict[str, int]:
    """Every function's qualified name (``Class.method``, ``outer.inner``) ->
    its body size (``code``, ``tree``: the source's :func:`code_lines` and
    syntax tree, if known)."""
    tree = ast.parse(source) if tree is None else tree
    numbers = sorted(code_lines(source, tree) if code is None else code)
    sizes: dict[str, int] = {}

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (*_FUNCTIONS, ast.ClassDef)):
                name = prefix + child.name
                if isinstance(child, _FUNCTIONS):
                    body = child.body[1:] if _docstring(child.body) else child.body
                    first = body[0].lineno if body else child.end_lineno + 1
                    sizes[name] = (bisect.bisect_right(numbers, child.end_lineno)
                                   - bisect.bisect_left(numbers, first))
                visit(child, name + ".")
            else:
                visit(child, prefix)

    visit(tree, "")
    return sizes


@functools.cache  # the two tests below read the same measurement
def measure() -> dict[str, int]:
    """Every module and function body of cmpx/ over its limit -> its count."""
    over: dict[str, int] = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        source = path.read_text(encoding="utf-8")
        rel = path.relative_to(ROOT).as_posix()
        try:
            tree = ast.parse(source)
            lines = code_lines(source, tree)
            bodies = function_bodies(source, lines, tree)
        except (SyntaxError, tokenize.TokenError) as exc:
            raise AssertionError(f"{rel} cannot be measured: {exc}") from exc
        if (n := len(lines)) > MODULE_LIMIT:
            over[rel] = n
        for name, n in bodies.items():
            if n > BODY_LIMIT:
                over[f"{rel}::{name}"] = n
    return over


_SAMPLE = '''"""Module docstring,
over two lines."""
import os  # a comment after code counts the line

# a comment-only line


class A:
    """Class docstring."""

    x = 1

    def f(self, a,
          b):
        """Method docstring.

        Its blank line above is in the docstring.
        """
        # not counted
        y = (a +

             b)
        text = """a string that is not a docstring:

        each of its lines counts"""

        def inner():
            """Nested docstring, not counted."""
            return y
        return inner, text


async def g():
    return 1


def h(): return 2
'''


def test_the_counting_rule_on_a_sample():
    # Counted by hand: line 3 (import), 8 (class), 11 (x), 13-14 (signature),
    # 20 and 22 (the bracketed y; blank 21 inside the brackets is not), 23-25
    # (the string literal, blank 24 included), 27 (def inner), 29 (return y),
    # 30, 33-34 (async def g), 37 (def h).
    assert sorted(code_lines(_SAMPLE)) == [3, 8, 11, 13, 14, 20, 22, 23, 24, 25, 27, 29,
                                           30, 33, 34, 37]
    # f: 20 .. 30 less 21, 26, 28; inner: 29 alone; g: 34; h: its statement is
    # on the def line itself.
    assert function_bodies(_SAMPLE) == {"A.f": 8, "A.f.inner": 1, "g": 1, "h": 1}


def test_no_module_or_function_body_over_the_limits():
    over = {name: n for name, n in measure().items() if name not in KNOWN}
    assert not over, (
        f"over the limits (modules {MODULE_LIMIT} code lines, function bodies {BODY_LIMIT}): "
        + "; ".join(f"{name} {n}" for name, n in sorted(over.items()))
    )


def test_the_known_exceptions_are_still_over():
    over = measure()
    fixed = sorted(name for name in KNOWN if name not in over)
    assert not fixed, ("no longer over the limits (or gone), take them off KNOWN: "
                       + ", ".join(fixed))
