"""Loading and checking the runs' ``summary.csv`` tables, and the epochs table of Fig. 5.

What ``experiments/fig4.py``, ``fig5.py`` and ``aggregate_sweep.py`` share;
reads CSVs only, never simulates.

An input is a ``summary.csv`` file or a run directory holding one. Every input is
read twice over: ``raw`` keeps each cell exactly as written (strings), so the
concatenated ``summary.csv`` a script writes holds the rows as given; ``parsed``
has typed columns (``seed``, ``hole``, ``epochs`` int; ``x``, ``y``, ``order``
float; ``converged``, ``failed`` bool) plus two columns that are never written out:

``source``
    the input file the row came from;
``generalizer``
    where the protocol's initial TPs came from: ``none`` for ``learn`` (always
    a zero TP); the ``initial`` value for ``loo`` (and any other protocol); for
    ``expand`` the non-zero ``initial`` of its run, a run being the rows of one
    input file with one seed. The first hole(s) of an expand run are learned
    with an empty database (``initial`` = ``zero``) and still belong to that run's
    generalizer. Two expand runs with the same seed but different generalizers
    must therefore come from different input files.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path

import pandas as pd

from cmpx.output.atomic import atomic_open
from cmpx.registry import GENERALIZERS

SUMMARY_FILE = "summary.csv"

#: The order protocols are drawn in, and their panel/bar names (the paper's Figs 4, 5).
PROTOCOL_ORDER = ("learn", "loo", "expand")
PROTOCOL_LABELS = {
    "learn": "(a) without a database",
    "loo": "(b) leave-one-out",
    "expand": "(c) gradually building the database",
}
#: The order the initial TPs' sources are drawn in within a protocol, and their
#: names: none (protocol (a)), the registered generalizers in their order, a zero TP.
GENERALIZER_ORDER = ("none", *GENERALIZERS.names(), "zero")
GENERALIZER_LABELS = {
    "none": "",
    **{name: GENERALIZERS.label(name) for name in GENERALIZERS.names()},
    "zero": "zero TP",
}
#: The paper's required epochs as read from its text (Section V and Fig. 4's caption):
#: (a) "at least five", (b) "two", (c) "two to three" on average; (low, high).
PAPER_APPROX = {"learn": (5.0, 5.0), "loo": (2.0, 2.0), "expand": (2.0, 3.0)}

_TRUE = {"true", "1", "yes"}
_FALSE = {"false", "0", "no", ""}


class InputError(Exception):
    """An input that cannot be used; its message is one line naming the file."""


def summary_path(arg: str | Path) -> Path:
    """``arg`` itself, or ``arg/summary.csv`` when ``arg`` is a directory.

    Parameters
    ----------
    arg : str or Path

    Returns
    -------
    Path
    """
    path = Path(arg)
    return path / SUMMARY_FILE if path.is_dir() else path


def _bool_column(values: pd.Series, path: Path, column: str) -> pd.Series:
    low = values.str.strip().str.lower()
    bad = ~low.isin(_TRUE | _FALSE)
    if bad.any():
        raise InputError(f"{path}: column {column!r} has a non-boolean value "
                         f"{values[bad].iloc[0]!r}")
    return low.isin(_TRUE)


def _numeric_column(values: pd.Series, path: Path, column: str, *, integer: bool,
                    allow_empty: bool = False) -> pd.Series:
    stripped = values.str.strip()
    numbers = pd.to_numeric(stripped.where(stripped != ""), errors="coerce")
    bad = numbers.isna() & ((stripped != "") | (not allow_empty))
    if bad.any():
        raise InputError(f"{path}: column {column!r} has a non-numeric value "
                         f"{values[bad].iloc[0]!r}")
    if integer:
        if ((numbers % 1) != 0).any():
            raise InputError(f"{path}: column {column!r} has a non-integer value")
        return numbers.astype(int)
    return numbers.astype(float)


def _parse(raw: pd.DataFrame, path: Path) -> pd.DataFrame:
    df = pd.DataFrame(index=raw.index)
    for column in raw.columns:
        df[column] = raw[column]
    for column in ("seed", "hole", "epochs"):
        if column in raw:
            df[column] = _numeric_column(raw[column], path, column, integer=True)
    for column in ("x", "y"):
        if column in raw:
            df[column] = _numeric_column(raw[column], path, column, integer=False)
    if "order" in raw:
        df["order"] = _numeric_column(raw["order"], path, "order", integer=False,
                                      allow_empty=True)
    for column in ("converged", "failed"):
        if column in raw:
            df[column] = _bool_column(raw[column], path, column)
    if "failed" not in df:
        df["failed"] = False
    for column in ("protocol", "initial"):
        if column in raw:
            df[column] = raw[column].str.strip()
    df["source"] = str(path)
    return df


def _read_one(path: Path, required: Iterable[str]) -> tuple[pd.DataFrame, pd.DataFrame]:
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        raw = pd.read_csv(path, dtype=str, keep_default_na=False)
    except pd.errors.EmptyDataError:
        raise InputError(f"{path}: empty file (no header)") from None
    except (pd.errors.ParserError, UnicodeDecodeError, OSError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(f"{path}: not a readable CSV ({first})") from None
    missing = [c for c in required if c not in raw.columns]
    if missing:
        plural = "s" if len(missing) > 1 else ""
        raise InputError(f"{path}: missing column{plural} {', '.join(missing)}")
    return raw, _parse(raw, path)


def _assign_generalizers(df: pd.DataFrame) -> pd.Series:
    gen = df["initial"].where(df["protocol"] != "learn", "none")
    expand = df["protocol"] == "expand"
    for (source, seed), run in df[expand].groupby(["source", "seed"], sort=False):
        nonzero = run["initial"][run["initial"] != "zero"]
        if nonzero.empty:
            # only first hole(s) done: take the file's expand generalizer, if any
            same_file = df[expand & (df["source"] == source)]["initial"]
            nonzero = same_file[same_file != "zero"]
        values = nonzero.value_counts()
        if len(values) > 1:
            print(f"warning: {source}: expand run (seed {seed}) has several initial TP "
                  f"sources {sorted(values.index)}; taking {values.index[0]!r}",
                  file=sys.stderr)
        gen[run.index] = values.index[0] if len(values) else "zero"
    return gen


def load_summaries(args: Sequence[str | Path],
                   required: Iterable[str]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Read and check every input.

    Parameters
    ----------
    args : sequence of str or Path
        ``summary.csv`` files or run directories holding one.
    required : iterable of str
        The columns every input must have.

    Returns
    -------
    raw : DataFrame
        Every cell as written (strings), the inputs concatenated in the order
        given with a fresh index.
    parsed : DataFrame
        The same rows with typed columns and ``source``, ``generalizer``.

    Raises
    ------
    InputError
        (one line) On the first input that is missing, unreadable, lacks a
        ``required`` column or has an unparsable cell, and when all inputs
        together hold no rows.
    """
    required = tuple(required)
    raws, parsed = [], []
    for arg in args:
        raw, df = _read_one(summary_path(arg), required)
        raws.append(raw)
        parsed.append(df)
    if not raws:
        raise InputError("no input given")
    raw = pd.concat(raws, ignore_index=True).fillna("")
    df = pd.concat(parsed, ignore_index=True)
    if df.empty:
        raise InputError(f"no rows in {', '.join(str(summary_path(a)) for a in args)}")
    df["generalizer"] = _assign_generalizers(df)
    dup = df.duplicated(["protocol", "generalizer", "seed", "hole"], keep=False)
    if dup.any():
        first = df[dup].iloc[0]
        print(f"warning: {int(dup.sum())} rows repeat a (protocol, generalizer, seed, hole), "
              f"e.g. {first['protocol']}/{first['generalizer']} seed {first['seed']} hole "
              f"{first['hole']}; is an input given twice? They are all kept.",
              file=sys.stderr)
    return raw, df


def _rank(value: str, order: Sequence[str]) -> tuple[int, str]:
    return (order.index(value), "") if value in order else (len(order), value)


def group_key(protocol: str, generalizer: str) -> tuple:
    """Sort key: protocols (a), (b), (c), then others; generalizers GPR, LWR, mean.

    Parameters
    ----------
    protocol, generalizer : str

    Returns
    -------
    tuple
    """
    return (*_rank(protocol, PROTOCOL_ORDER), *_rank(generalizer, GENERALIZER_ORDER))


def protocol_label(protocol: str) -> str:
    return PROTOCOL_LABELS.get(protocol, protocol)


def generalizer_label(generalizer: str) -> str:
    return GENERALIZER_LABELS.get(generalizer, generalizer)


def group_label(protocol: str, generalizer: str, sep: str = ", ") -> str:
    """A bar's or panel's name, e.g. "(b) leave-one-out, GPR".

    Parameters
    ----------
    protocol, generalizer : str
        ``learn`` has no generalizer (``none``).
    sep : str
        Between the two.

    Returns
    -------
    str
    """
    gen = generalizer_label(generalizer)
    return protocol_label(protocol) + (f"{sep}{gen}" if gen else "")


def standard_error(values: pd.Series) -> float:
    """The standard error of the mean.

    Parameters
    ----------
    values : Series, shape (n,)

    Returns
    -------
    float
        Sample standard deviation (ddof = 1) over sqrt(n); NaN for n < 2.
    """
    n = len(values)
    return float(values.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan


def write_csv(frame: pd.DataFrame, path: Path) -> None:
    """Replace ``path`` with ``frame`` as CSV, atomically (an input may be the
    very file that is rewritten).

    Parameters
    ----------
    frame : DataFrame
        Written without its index.
    path : Path
    """
    with atomic_open(path, newline="") as f:
        frame.to_csv(f, index=False)


#: The columns of Fig. 5's table, one row per bar.
TABLE_COLUMNS = (
    "protocol", "generalizer", "label", "n", "seeds", "mean_epochs", "se_epochs",
    "converged", "not_converged", "failed", "paper_approx",
)


def paper_text(protocol: str) -> str:
    """The paper's required epochs for ``protocol`` as text ("5", "2-3"; "" if none)."""
    if protocol not in PAPER_APPROX:
        return ""
    low, high = PAPER_APPROX[protocol]
    return f"{low:g}" if low == high else f"{low:g}-{high:g}"


def epochs_table(df: pd.DataFrame) -> pd.DataFrame:
    """Fig. 5's table: the required epochs per protocol and generalizer.

    Parameters
    ----------
    df : DataFrame
        Parsed rows of :func:`load_summaries`.

    Returns
    -------
    DataFrame
        One row per (protocol, generalizer) in the figure's order, columns
        TABLE_COLUMNS: ``n`` rows (holes x seeds), ``mean_epochs`` and
        ``se_epochs`` (:func:`standard_error`) over all of them pooled; a row
        that did not converge counts at the epochs it ran.
    """
    rows = []
    for (protocol, generalizer), g in df.groupby(["protocol", "generalizer"], sort=False):
        rows.append({
            "protocol": protocol,
            "generalizer": generalizer,
            "label": group_label(protocol, generalizer),
            "n": len(g),
            "seeds": g["seed"].nunique(),
            "mean_epochs": float(g["epochs"].mean()),
            "se_epochs": standard_error(g["epochs"]),
            "converged": int(g["converged"].sum()),
            "not_converged": int((~g["converged"]).sum()),
            "failed": int(g["failed"].sum()),
            "paper_approx": paper_text(protocol),
        })
    rows.sort(key=lambda r: group_key(r["protocol"], r["generalizer"]))
    return pd.DataFrame(rows, columns=TABLE_COLUMNS)


def format_table(table: pd.DataFrame) -> str:
    """:func:`epochs_table`'s table as printed (no ``label``; "-" for a missing SE)."""
    shown = table.drop(columns=["label"]).copy()
    shown["mean_epochs"] = shown["mean_epochs"].map(lambda v: f"{v:.2f}")
    shown["se_epochs"] = shown["se_epochs"].map(lambda v: "-" if math.isnan(v) else f"{v:.2f}")
    shown["paper_approx"] = shown["paper_approx"].replace("", "-")
    return shown.to_string(index=False)
