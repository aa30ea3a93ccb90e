"""The stability grid README's inputs, checked as they are read.

The grid's CSVs and the models ``cmpx stability`` identified
(``identification.json``).
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

#: Where ``cmpx stability hydra.run.dir=<out>/cmpx_stability`` writes its models.
IDENTIFICATION = Path("cmpx_stability") / "identification.json"
#: The grid's CSVs, in the order they are read.
CSVS = ("grid.csv", "grid_holes.csv", "grid_epochs.csv")


class InputError(ValueError):
    """A file the README is made from is missing or malformed."""



def read_csvs(out: Path) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """grid.csv, grid_holes.csv and grid_epochs.csv of ``out``.

    Raises
    ------
    InputError
        Naming the file that is missing or not a table of the grid.
    """
    frames = []
    for name, needed in zip(CSVS, (["variant", "alpha_t", "beta_t", "gamma", "outcome"],
                                   ["variant", "alpha_t", "beta_t", "hole", "outcome"],
                                   ["variant", "epoch", "hole", "e_p"]), strict=True):
        path = out / name
        try:
            frame = pd.read_csv(path)
        except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
            raise InputError(f"{path}: {type(exc).__name__}") from exc
        missing = [c for c in needed if c not in frame.columns]
        if missing or frame.empty:
            raise InputError(f"{path}: not a table of stability_grid.py (missing column "
                             f"{missing[0] if missing else 'rows'})")
        frames.append(frame)
    return frames[0], frames[1], frames[2]


def read_identification(path: Path):
    """The models ``cmpx stability`` identified, or None when ``path`` is absent.

    Returns
    -------
    dict or None
        The parsed JSON with the transfer functions as
        :class:`cmpx.stability.TransferFunction`: ``T``, ``P``, ``C`` and
        ``Q`` (name -> TransferFunction).

    Raises
    ------
    InputError
        When the file exists but is not an identification (a key or a
        transfer function missing or malformed).
    """
    import json

    from cmpx.stability import TransferFunction

    if not path.exists():
        return None
    try:
        d = json.loads(path.read_text())
        d["T"] = TransferFunction.from_dict(d["plant"]["closed_loop"])
        d["P"] = TransferFunction.from_dict(d["plant"]["plant"])
        d["C"] = TransferFunction.from_dict(d["plant"]["controller"])
        d["Q"] = {k: TransferFunction.from_dict(q) for k, q in d["q"].items()}
        # the two Q the text compares
        missing = [k for k in ("paper_eq20", "ours_capped")
                   if k not in d["Q"] or "gamma" not in d["gamma"].get(k, {})]
        if missing:
            raise KeyError(missing[0])
        d["band"] = tuple(float(v) for v in d["band"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InputError(f"{path}: not an identification of `cmpx stability` "
                         f"({type(exc).__name__}: {exc})") from exc
    return d
