"""The Foxglove layout for a run's ``run.mcap``: ``docs/foxglove-layout.json``.

Built by :func:`cmpx.output.foxglove_layout.layout` with ``foxglove.layouts``
(foxglove-sdk), so the JSON follows the schema the sdk's version of Foxglove
reads: a 3D panel on ``/tf`` and ``/scene``, one hole's tracking error and
torques, e_p per epoch, a slider for the hole and the epoch table.

Usage::

    python experiments/foxglove_layout.py [--out docs/foxglove-layout.json]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cmpx.output.foxglove_layout import layout_json


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("docs/foxglove-layout.json"))
    args = ap.parse_args(argv)
    args.out.write_text(layout_json())
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
