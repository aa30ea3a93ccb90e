"""What a result was made with: the versions of the libraries that decide its numbers.

Recorded in every run's metadata (the database header, the MCAP metadata, the
log), so that a result can be traced to the dependency lock it came from.
"""

from __future__ import annotations

import functools
from importlib import metadata

#: The distributions whose versions change simulated or learned numbers.
DISTRIBUTIONS = ("mujoco", "numpy", "scipy", "scikit-learn", "hydra-core")


def library_versions() -> dict[str, str]:
    """The installed version of each of :data:`DISTRIBUTIONS` ("" if absent).

    Read from the installed metadata once per process (a scan of
    ``sys.path`` takes ~0.15 s), then copied.

    Returns
    -------
    dict of str to str
        Distribution name -> version string, in the order of ``DISTRIBUTIONS``.
    """
    return dict(_read_versions())


@functools.cache
def _read_versions() -> tuple[tuple[str, str], ...]:
    out = []
    for name in DISTRIBUTIONS:
        try:
            out.append((name, metadata.version(name)))
        except metadata.PackageNotFoundError:
            out.append((name, ""))
    return tuple(out)
