"""The CMP database H (eq 22) and its generalization F (eq 23)."""

from .generalize import (
    GENERALIZERS,
    Estimate,
    GPRGeneralizer,
    LWRGeneralizer,
    MeanGeneralizer,
    estimate_initial,
    make_generalizer,
)
from .store import FORMAT_NAME, FORMAT_VERSION, Database, DatabaseError, Entry

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "GENERALIZERS",
    "Database",
    "DatabaseError",
    "Entry",
    "Estimate",
    "GPRGeneralizer",
    "LWRGeneralizer",
    "MeanGeneralizer",
    "estimate_initial",
    "make_generalizer",
]
