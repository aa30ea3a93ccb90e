"""The per-user cache directory: the compiled native loop and the identified plant.

``$CMPX_CACHE_DIR``, else ``$XDG_CACHE_HOME/cmpx``, else ``~/.cache/cmpx``.
Everything cmpx keeps between runs lives here and nowhere else.
"""

from __future__ import annotations

import os
from pathlib import Path


def cache_dir() -> Path:
    """The cache directory this user's environment names (it may not exist yet).

    Returns
    -------
    pathlib.Path
        ``$CMPX_CACHE_DIR``, else ``$XDG_CACHE_HOME/cmpx``, else ``~/.cache/cmpx``.
    """
    if os.environ.get("CMPX_CACHE_DIR"):
        return Path(os.environ["CMPX_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "cmpx"
