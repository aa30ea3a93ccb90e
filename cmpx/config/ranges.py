"""The range checks the sections of the schema share; each names the key it rejects."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from cmpx.errors import ConfigError


def positive(prefix: str, obj: Any, name: str) -> None:
    """``obj.<name>`` finite and > 0, else :class:`ConfigError` under ``prefix + name``."""
    value = getattr(obj, name)
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{prefix}{name}", f"must be > 0, got {value}")


def non_negative(prefix: str, obj: Any, name: str) -> None:
    """``obj.<name>`` finite and >= 0, else :class:`ConfigError` under ``prefix + name``."""
    value = getattr(obj, name)
    if not (math.isfinite(value) and value >= 0):
        raise ConfigError(f"{prefix}{name}", f"must be >= 0, got {value}")


def distinct_positive(key: str, values: Sequence[float] | None, unit: str, what: str,
                      null_means: str) -> None:
    """A list of task-instance values (null allowed): not empty, each finite and
    > 0, none twice."""
    if values is None:
        return
    if not values:
        raise ConfigError(key, f"is empty: give at least one {what} [{unit}], or null for "
                               f"{null_means}")
    for k, v in enumerate(values):
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f"{key}[{k}]", f"must be > 0 {unit}, got {v}")
    if len(set(values)) != len(values):
        raise ConfigError(key, f"lists a {what} twice: {values}")


def check_indices(key: str, indices: list[int] | None, n: int, noun: str = "hole") -> None:
    """Indices into ``n`` task instances (null allowed): not empty, in range, none
    twice; ``noun`` names an instance in the message (the peg-in-hole's hole,
    :attr:`cmpx.config.TaskConf.instance_noun`)."""
    if indices is None:
        return
    if not indices:
        raise ConfigError(key, "is empty: give at least one index or null")
    bad = [i for i in indices if not 0 <= i < n]
    if bad:
        raise ConfigError(key, f"index {bad[0]} out of range for {n} {noun}s (0..{n - 1})")
    if len(set(indices)) != len(indices):
        dup = next(i for i in indices if indices.count(i) > 1)
        raise ConfigError(key, f"index {dup} is repeated")
