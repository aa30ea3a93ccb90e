"""The CMP database H (eq 22) and its generalization F (eq 23).

The generalizers (scikit-learn's GP, ~0.6 s to import) are loaded on first
use, so a command that only stores TPs (``cmpx learn``) starts without them.
"""

from .store import FORMAT_NAME, FORMAT_VERSION, Database, DatabaseError, Entry

_GENERALIZE = ("GENERALIZERS", "Estimate", "GPRGeneralizer", "LWRGeneralizer",
               "MeanGeneralizer", "estimate_initial", "make_generalizer")


def __getattr__(name: str):
    if name in _GENERALIZE:
        from . import generalize

        return getattr(generalize, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "Database",
    "DatabaseError",
    "Entry",
    *_GENERALIZE,
]
