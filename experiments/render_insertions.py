"""The README's picture: one hole's first insertion beside its learned one.

Runs ``cmpx learn`` on one hole at the default settings, then ``cmpx render``
twice on that run, epoch 1 (zero TP: the low-gain controller alone, the tool's
weight pulls the tip off its path) and the last epoch (the learned TP), as
GIFs, and copies them to ``--out`` as ``first_epoch.gif`` and ``learned.gif``.
Every command it runs is printed first.

Usage::

    python experiments/render_insertions.py [--hole 6] [--out docs/render] [--work DIR]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

#: The GIFs' size and rate: small enough for the README (a few hundred kB each).
VIDEO = ("render.format=gif", "render.width=320", "render.height=240", "render.fps=10")


def cmpx(*args: str) -> None:
    """Run one cmpx command line (the console script's module), printed first."""
    print("$ cmpx " + " ".join(args), flush=True)
    subprocess.run([sys.executable, "-m", "cmpx.cli", *args], check=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hole", type=int, default=6, help="index into task.holes")
    ap.add_argument("--out", type=Path, default=Path("docs/render"))
    ap.add_argument("--work", type=Path, default=None,
                    help="where the run and the videos go (default: a temporary folder)")
    args = ap.parse_args(argv)
    work = args.work or Path(tempfile.mkdtemp(prefix="cmpx-render-"))
    run = work / "learn"
    cmpx("learn", f"task.only=[{args.hole}]", f"hydra.run.dir={run}")
    args.out.mkdir(parents=True, exist_ok=True)
    for epoch, name in (("1", "first_epoch"), ("last", "learned")):
        video_dir = work / f"render_{name}"
        cmpx("render", f"render.run={run}", f"render.hole={args.hole}",
             f"render.epoch={epoch}", *VIDEO, f"hydra.run.dir={video_dir}")
        (made,) = video_dir.glob("*.gif")
        shutil.copyfile(made, args.out / f"{name}.gif")
        print(args.out / f"{name}.gif")
    return 0


if __name__ == "__main__":
    sys.exit(main())
