"""Identified models kept between runs, in the user cache directory.

One JSON file per model in ``<cache>/stability/`` (:func:`cmpx.cache.trusted_cache_dir`):
``plant-<fingerprint>.json`` holds the fitted closed loop T and the PD C
(:func:`cmpx.stability.identify.plant_fingerprint`), ``regression-<key>.json``
holds one Q (:func:`cmpx.stability.identify.regression_key`). The key names
everything the model depends on, so a file is either right for a
configuration or not looked at.

A file is written whole (:func:`cmpx.output.atomic.atomic_open`, mode 0600)
and read back only if only the user can have written it
(:func:`cmpx.cache.check_trusted`); it is parsed as JSON, never unpickled. A
missing, untrusted or malformed file is a cache miss, never an error: the
model is then computed again (``cmpx stability`` does, and rewrites it).
"""

from __future__ import annotations

import json
import logging
import os
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

from cmpx.cache import UntrustedCacheError, check_trusted, trusted_cache_dir
from cmpx.output.atomic import atomic_open
from cmpx.provenance import library_versions
from cmpx.stability.fit import Fit
from cmpx.stability.identify import RegressionSettings
from cmpx.stability.lti import TransferFunction

log = logging.getLogger("cmpx")

SUBDIR = "stability"


def directory() -> Path:
    """Where the models are kept: ``<cache>/stability`` (it may not exist yet).

    Raises
    ------
    UntrustedCacheError
        When the cache directory fails :func:`cmpx.cache.trusted_cache_dir`.
    """
    return trusted_cache_dir() / SUBDIR


def _path(kind: str, key: str) -> Path:
    return directory() / f"{kind}-{key}.json"


def _read(kind: str, key: str) -> dict[str, Any] | None:
    """The parsed entry ``kind-key``, or None when absent, untrusted or not an
    entry of that kind and key."""
    try:
        path = _path(kind, key)
        check_trusted(path.parent)
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
        with os.fdopen(fd, "rb") as f:
            check_trusted(path, os.fstat(f.fileno()))  # the file checked is the file read
            entry = json.loads(f.read().decode("utf-8"))
    except FileNotFoundError:
        return None
    except UntrustedCacheError as exc:
        log.warning(f"stability: the cache is not used: {exc}")
        return None
    except (OSError, ValueError) as exc:  # ValueError: not UTF-8 or not JSON
        log.debug(f"stability: cache entry {kind}-{key} ignored: {exc}")
        return None
    if not isinstance(entry, dict) or entry.get("kind") != kind or entry.get("key") != key:
        log.debug(f"stability: cache entry {kind}-{key} ignored: not a {kind} entry")
        return None
    return entry


def _write(kind: str, key: str, entry: dict[str, Any]) -> Path | None:
    """Write the entry; on failure say why (a warning) and return None."""
    try:
        path = _path(kind, key)
        path.parent.mkdir(mode=0o700, exist_ok=True)
        check_trusted(path.parent)
        text = json.dumps({"kind": kind, "key": key, **entry,
                           "versions": library_versions(),
                           "written": time.strftime("%Y-%m-%dT%H:%M:%S%z")}, indent=2)
        # 0600: a file the group could write would not be trusted when read back.
        with atomic_open(path, "w", newline="", file_mode=0o600) as f:
            f.write(text + "\n")
        return path
    except OSError as exc:
        log.warning(f"stability: the identification is not cached: {exc}")
        return None


def load_plant(fingerprint: str) -> tuple[TransferFunction, TransferFunction] | None:
    """The cached closed loop and PD of a plant.

    Parameters
    ----------
    fingerprint : str
        :func:`cmpx.stability.identify.plant_fingerprint`.

    Returns
    -------
    (T, C) : (TransferFunction, TransferFunction) or None
        ``T = P/(1 + PC)`` [m/N] and C [N/m]; None on a miss.
    """
    entry = _read("plant", fingerprint)
    if entry is None:
        return None
    try:
        T = TransferFunction.from_dict(entry["closed_loop"])
        C = TransferFunction.from_dict(entry["controller"])
    except (KeyError, TypeError, ValueError) as exc:
        log.debug(f"stability: cache entry plant-{fingerprint} ignored: {exc!r}")
        return None
    if len(C.den) != 1:
        return None
    return T, C


def save_plant(fingerprint: str, closed_loop: Fit, controller: TransferFunction,
               **details: Any) -> Path | None:
    """Cache an identified plant.

    Parameters
    ----------
    fingerprint : str
        Its key.
    closed_loop : Fit
        T and its fits.
    controller : TransferFunction
        C.
    **details
        Further JSON-serialisable fields, for a reader of the file.

    Returns
    -------
    pathlib.Path or None
        The file written, or None when it could not be (a warning says why).
    """
    return _write("plant", fingerprint, {"closed_loop": closed_loop.to_dict(),
                                         "controller": controller.to_dict(), **details})


def load_regression(key: str) -> TransferFunction | None:
    """The cached Q of :func:`cmpx.stability.identify.regression_key` ``key``, or None."""
    entry = _read("regression", key)
    if entry is None:
        return None
    try:
        return TransferFunction.from_dict(entry["q"])
    except (KeyError, TypeError, ValueError) as exc:
        log.debug(f"stability: cache entry regression-{key} ignored: {exc!r}")
        return None


def save_regression(key: str, settings: RegressionSettings, bandwidth: float, seed: int,
                    fit: Fit) -> Path | None:
    """Cache an identified Q.

    Parameters
    ----------
    key : str
        :func:`cmpx.stability.identify.regression_key` of the next three.
    settings : RegressionSettings
    bandwidth : float
        Of the error signal [rad/s].
    seed : int
        Of the signal.
    fit : Fit
        Q and its fits.

    Returns
    -------
    pathlib.Path or None
        The file written, or None when it could not be (a warning says why).
    """
    return _write("regression", key, {"settings": asdict(settings),
                                      "bandwidth": float(bandwidth), "seed": int(seed),
                                      "q": fit.to_dict()})
