"""The native (C) learning loop: ``loop.c``, built on first use and run by MuJoCo.

:func:`load` compiles ``loop.c`` against the headers of the installed MuJoCo
(so the struct layout is the one the running library has) with the system C
compiler, once per source / MuJoCo / compiler combination, into the user's
cache directory (:func:`cmpx.cache.trusted_cache_dir`), and loads it with
ctypes. A library is built into, and loaded from, a directory only the user
can write, and only if the file itself passes :func:`cmpx.cache.check_trusted`:
anything else is refused, and :func:`load` returns None and says why. So it
does without a compiler. :mod:`cmpx.execution` then runs its numpy loop,
which computes the same numbers up to rounding.

The loop's parameters travel in one struct, ``cmpx_loop``, declared once, in
``loop.c``: :class:`Loop`, its ctypes mirror, is generated from that
declaration when this module is imported (:func:`parse_struct`), and the
library is built with a table of every field's offset, size and kind as the
compiler laid it out, which :func:`check_layout` compares field by field with
:class:`Loop` before the library is used.

:func:`control_callback` installs the library's ``cmpx_control`` as MuJoCo's
``mjcb_control`` for the duration of a ``with`` block and restores what was
there before.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import os
import re
import shlex
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

import mujoco

from cmpx.cache import check_trusted, trusted_cache_dir
from cmpx.output.atomic import atomic_write

SOURCE = Path(__file__).with_name("loop.c")
#: Plain IEEE arithmetic (no fast-math, no contraction into FMA): the same
#: rounding on every machine and at every optimisation level.
#: Unrolling and no errno for sqrt change no result.
CFLAGS = ("-O3", "-funroll-loops", "-fno-math-errno", "-std=c99", "-fPIC", "-shared",
          "-ffp-contract=off", "-fno-fast-math")
#: The struct of loop.c that :class:`Loop` mirrors.
STRUCT = "cmpx_loop"

#: C scalar types the struct may use, and their ctypes; every pointer is c_void_p.
C_TYPES = {
    "double": ctypes.c_double,
    "int": ctypes.c_int,
    "int32_t": ctypes.c_int32,
    "int64_t": ctypes.c_int64,
    "uint8_t": ctypes.c_uint8,
}
#: The kind of a field's (element) type, as GCC's and Clang's
#: ``__builtin_classify_type`` number it: integer, pointer, real.
KIND_INTEGER, KIND_POINTER, KIND_REAL = 1, 5, 8


class LayoutError(OSError):
    """loop.c's struct and its ctypes mirror disagree; the message names the field."""


def _strip_comments(text: str) -> str:
    return re.sub(r"//[^\n]*", "", re.sub(r"/\*.*?\*/", " ", text, flags=re.S))


def parse_defines(source: str) -> dict[str, int]:
    """The integer macros of a C source.

    Parameters
    ----------
    source : str
        C text.

    Returns
    -------
    dict of str to int
        ``#define NAME <integer>`` lines, name -> value.
    """
    text = _strip_comments(source)
    return {m[1]: int(m[2]) for m in re.finditer(r"^\s*#\s*define\s+(\w+)\s+(\d+)\s*$", text,
                                                  flags=re.M)}


def parse_struct(source: str, name: str = STRUCT) -> list[tuple[str, type]]:
    """The ctypes ``_fields_`` of ``typedef struct { ... } <name>;`` in a C source.

    Declarations are ``[const] <type> <declarator>, ...;`` with a type of
    :data:`C_TYPES`, declarators ``x``, ``*x`` or ``x[N]`` (N an integer or a
    macro of :func:`parse_defines`): what loop.c uses, and nothing else is
    accepted.

    Parameters
    ----------
    source : str
        C text holding the typedef.
    name : str
        The typedef's name.

    Returns
    -------
    list of (str, ctypes type)
        The fields in declaration order; pointers as ``c_void_p``, arrays as
        ``<type> * N``.

    Raises
    ------
    ValueError
        If the struct is not there or a declaration is not of that form.
    """
    text = _strip_comments(source)
    found = re.search(r"typedef\s+struct\s*(?:\w+\s*)?\{(.*?)\}\s*" + re.escape(name) + r"\s*;",
                      text, flags=re.S)
    if found is None:
        raise ValueError(f"no 'typedef struct {{...}} {name};' in the source")
    defines = parse_defines(source)
    fields: list[tuple[str, type]] = []
    for decl in found[1].split(";"):
        decl = " ".join(decl.split())
        if not decl:
            continue
        m = re.fullmatch(r"(?:const\s+)?(\w+)\s*(.+)", decl)
        if m is None or m[1] not in C_TYPES:
            raise ValueError(f"{name}: cannot read the declaration {decl!r}")
        for declarator in m[2].split(","):
            d = re.fullmatch(r"\s*(\*?)\s*(?:const\s+)?(\w+)\s*(?:\[\s*(\w+)\s*\])?\s*", declarator)
            if d is None:
                raise ValueError(f"{name}: cannot read the declarator {declarator!r} in {decl!r}")
            ctype: type = ctypes.c_void_p if d[1] else C_TYPES[m[1]]
            if d[3] is not None:
                if not d[3].isdigit() and d[3] not in defines:
                    raise ValueError(f"{name}: array size {d[3]!r} is not an integer macro")
                ctype = ctype * (int(d[3]) if d[3].isdigit() else defines[d[3]])
            fields.append((d[2], ctype))
    return fields


def _struct_class(fields: list[tuple[str, type]], name: str = "Loop") -> type:
    """A ctypes.Structure with ``fields`` whose instances refuse other attributes
    (a misspelt or removed field fails loudly instead of being a new attribute)."""
    names = frozenset(f for f, _ in fields)

    def __setattr__(self, key, value):
        if key not in names:
            raise AttributeError(f"{STRUCT} (loop.c) has no field {key!r}")
        ctypes.Structure.__setattr__(self, key, value)

    doc = f"The ``{STRUCT}`` struct of loop.c, generated from its declaration."
    return type(name, (ctypes.Structure,), {"_fields_": fields, "__setattr__": __setattr__,
                                            "__doc__": doc})


_SOURCE_TEXT = SOURCE.read_text()
#: The macros of loop.c: ``NT`` task dimensions, ``NMAX`` joints at most.
DEFINES = parse_defines(_SOURCE_TEXT)
NT, NMAX = DEFINES["NT"], DEFINES["NMAX"]
Loop = _struct_class(parse_struct(_SOURCE_TEXT))

_state: dict[str, object] = {}


def _kind(ctype: type) -> int:
    element = getattr(ctype, "_type_", ctype) if issubclass(ctype, ctypes.Array) else ctype
    if element is ctypes.c_void_p:
        return KIND_POINTER
    return KIND_REAL if element is ctypes.c_double else KIND_INTEGER


def layout_source(fields: list[tuple[str, type]]) -> str:
    """C text, appended to loop.c when it is built, that exports the layout of
    every field the Python side declares, as the compiler made it.

    Parameters
    ----------
    fields : list of (str, ctypes type)
        :func:`parse_struct`'s fields (a name loop.c lacks fails the build).

    Returns
    -------
    str
        Definitions of ``cmpx_layout_count``, ``cmpx_layout_name``,
        ``cmpx_layout_offset``, ``cmpx_layout_size`` and ``cmpx_layout_kind``
        (-1 where the compiler cannot classify types).
    """
    def member(f: str, ctype: type) -> str:
        return f"(({STRUCT}*)0)->{f}" + ("[0]" if issubclass(ctype, ctypes.Array) else "")

    rows = {
        "const char* const cmpx_layout_name[]": [f'"{f}"' for f, _ in fields],
        "const long cmpx_layout_offset[]": [f"(long)offsetof({STRUCT}, {f})" for f, _ in fields],
        "const long cmpx_layout_size[]": [f"(long)sizeof((({STRUCT}*)0)->{f})" for f, _ in fields],
        "const int cmpx_layout_kind[]": [f"CMPX_KIND({member(f, t)})" for f, t in fields],
    }
    lines = ["", "#include <stddef.h>", "#if defined(__GNUC__) || defined(__clang__)",
             "#define CMPX_KIND(x) __builtin_classify_type(x)", "#else",
             "#define CMPX_KIND(x) (-1)", "#endif",
             f"const int cmpx_layout_count = {len(fields)};"]
    lines += [f"{decl} = {{{', '.join(values)}}};" for decl, values in rows.items()]
    return "\n".join(lines) + "\n"


def check_layout(lib: ctypes.CDLL, struct: type | None = None) -> None:
    """Compare the library's struct, field by field, with its ctypes mirror.

    Parameters
    ----------
    lib : ctypes.CDLL
        The loaded library (built with :func:`layout_source`).
    struct : ctypes.Structure subclass, optional
        The mirror (default :class:`Loop`).

    Raises
    ------
    LayoutError
        On the first field whose name, offset, size or kind differs, or a
        different field count or total size.
    """
    struct = Loop if struct is None else struct
    fields = list(struct._fields_)
    try:
        n = ctypes.c_int.in_dll(lib, "cmpx_layout_count").value
        names = (ctypes.c_char_p * n).in_dll(lib, "cmpx_layout_name")
        offsets = (ctypes.c_long * n).in_dll(lib, "cmpx_layout_offset")
        sizes = (ctypes.c_long * n).in_dll(lib, "cmpx_layout_size")
        kinds = (ctypes.c_int * n).in_dll(lib, "cmpx_layout_kind")
    except ValueError as exc:  # ctypes' "symbol not found"
        raise LayoutError(f"{STRUCT}: the library has no layout table ({exc})") from exc
    kind_name = {KIND_INTEGER: "integer", KIND_POINTER: "pointer", KIND_REAL: "real"}
    for k in range(max(n, len(fields))):
        if k >= n or k >= len(fields):
            extra = fields[k][0] if k < len(fields) else names[k].decode()
            raise LayoutError(f"{STRUCT}: {n} fields in C, {len(fields)} in Python "
                              f"(first unmatched: {extra!r})")
        name, ctype = fields[k]
        c = (names[k].decode(), offsets[k], sizes[k], kinds[k])
        py = (name, getattr(struct, name).offset, getattr(struct, name).size, _kind(ctype))
        if c[3] == -1:  # a compiler that cannot classify: offsets and sizes still hold it
            py = (*py[:3], -1)
        if c != py:
            def show(t):
                return f"{t[0]!r} at offset {t[1]}, {t[2]} bytes, {kind_name.get(t[3], t[3])}"
            raise LayoutError(f"{STRUCT} field {k}: {show(c)} in C, {show(py)} in Python")
    size = lib.cmpx_abi()
    if size != ctypes.sizeof(struct):
        raise LayoutError(f"{STRUCT}: {size} bytes in C, {ctypes.sizeof(struct)} in Python")


def _include_dir() -> Path:
    return Path(mujoco.__file__).parent / "include"


def _compiler() -> list[str] | None:
    for cand in (os.environ.get("CC"), sysconfig.get_config_var("CC"), "cc", "gcc", "clang"):
        if not cand:
            continue
        words = shlex.split(cand)
        if words and shutil.which(words[0]):
            return words
    return None


def _translation_unit() -> str:
    """What is compiled: loop.c, then the layout table of :class:`Loop`."""
    return f'#include "{SOURCE.name}"\n' + layout_source(list(Loop._fields_))


def _build(target: Path, cc: list[str]) -> None:
    """Compile the library to ``target``.

    The compiler writes into a private directory beside ``target``, and the
    finished file is put in place by :func:`cmpx.output.atomic.atomic_write`
    (fsync'ed, renamed, directory fsync'ed): concurrent processes (a joblib
    sweep) never load a half-written library. Mode 0755: never writable by
    group or others, whatever the umask, as :func:`cmpx.cache.check_trusted`
    requires.
    """
    with tempfile.TemporaryDirectory(prefix=".build-", dir=target.parent) as work:
        out = Path(work) / target.name
        cmd = [*cc, *CFLAGS, f"-I{_include_dir()}", f"-I{SOURCE.parent}", "-x", "c", "-",
               "-o", str(out), "-lm"]
        done = subprocess.run(cmd, input=_translation_unit(), capture_output=True, text=True)
        if done.returncode != 0:
            first = (done.stderr.strip().splitlines() or ["(no output)"])[0]
            raise OSError(f"{shlex.join(cmd[:1])} failed: {first}")
        atomic_write(target, out.read_bytes(), file_mode=0o755)


def _open_checked(target: Path) -> ctypes.CDLL:
    """Load ``target`` if it passes :func:`cmpx.cache.check_trusted`.

    Its directory has passed the same check, so nobody else can replace the
    file between the check and the load.
    """
    check_trusted(target)
    return ctypes.CDLL(str(target))


def library_name(cc: list[str]) -> str:
    """The cache file name of the library: a hash of everything that goes into it.

    Parameters
    ----------
    cc : list of str
        The compiler command.

    Returns
    -------
    str
        ``loop-<16 hex digits>.so``.
    """
    key = hashlib.sha256()
    key.update(_translation_unit().encode())
    key.update(SOURCE.read_bytes())
    for header in sorted((_include_dir() / "mujoco").glob("*.h")):
        key.update(header.read_bytes())
    key.update(" ".join([*cc, *CFLAGS, mujoco.__version__, sys.platform]).encode())
    return f"loop-{key.hexdigest()[:16]}.so"


def load():
    """The loaded library, built at most once per process.

    Returns
    -------
    ctypes.CDLL or None
        None if it cannot be built or loaded here (no compiler, no MuJoCo
        headers, a cache directory or library another user could have
        written, a struct mismatch); :func:`unavailable` then says why in one
        line, naming the directory or file where that is the reason.
    """
    if "lib" in _state:
        return _state["lib"]
    lib, why = None, ""
    try:
        cc = _compiler()
        if cc is None:
            raise OSError("no C compiler found (set CC)")
        if not (_include_dir() / "mujoco" / "mujoco.h").exists():
            raise OSError(f"MuJoCo's headers are not in {_include_dir()}")
        target = trusted_cache_dir() / library_name(cc)
        if not target.exists():
            _build(target, cc)
        lib = _open_checked(target)
        check_layout(lib)
        lib.cmpx_set_loop.argtypes = [ctypes.c_void_p]
        lib.cmpx_set_loop.restype = None
    except OSError as exc:
        lib, why = None, str(exc)
    _state["lib"], _state["why"] = lib, why
    return lib


def unavailable() -> str:
    """Why :func:`load` returned None ('' if it did not)."""
    load()
    return str(_state["why"])


def _mjcb_control() -> ctypes.c_void_p:
    if "mjcb" not in _state:
        libs = sorted(Path(mujoco.__file__).parent.glob("libmujoco.so*")) or sorted(
            Path(mujoco.__file__).parent.glob("libmujoco*.dylib"))
        if not libs:
            raise OSError("libmujoco not found next to the mujoco package")
        # the library the bindings already loaded: dlopen returns that handle
        _state["mjcb"] = ctypes.c_void_p.in_dll(ctypes.CDLL(str(libs[0])), "mjcb_control")
    return _state["mjcb"]  # type: ignore[return-value]


@contextlib.contextmanager
def control_callback(loop: Loop):
    """MuJoCo calls loop.c's ``cmpx_control`` in every mj_step inside this block.

    Parameters
    ----------
    loop : Loop
        The parameters; only simulations whose ``userdata[1]`` is
        ``loop.cookie`` are controlled.
    """
    lib = load()
    if lib is None:
        raise RuntimeError(f"the native loop is unavailable: {unavailable()}")
    slot = _mjcb_control()
    before = slot.value
    lib.cmpx_set_loop(ctypes.byref(loop))
    slot.value = ctypes.cast(lib.cmpx_control, ctypes.c_void_p).value
    try:
        yield
    finally:
        slot.value = before
        lib.cmpx_set_loop(None)
