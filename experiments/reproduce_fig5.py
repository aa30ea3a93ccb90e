"""The paper's Figs 4 and 5: protocols (a) learn, (b) leave-one-out and (c)
expand at the default settings, then the figures from their CSVs.

    python experiments/reproduce_fig5.py --out results/fig5 [--seeds N] [overrides ...]

(``make reproduce-fig5`` runs exactly this.) Writes the run directories under
OUT/runs/ (learn, loo_gpr on learn's database, loo_mean: the same with the
plain mean of the database as a baseline estimate, expand), then
OUT/summary.csv, OUT/table.csv, OUT/fig5.png, OUT/fig4.png, and prints the
table and each command's wall time. Extra arguments are Hydra overrides
passed to every run.

Each run starts as soon as the run it needs has ended (loo needs learn's
database), at most ``--jobs`` at a time (one per core by default). Each run
is ``cmpx.cli.main`` in a child forked from this process after the libraries
are imported, so the imports (MuJoCo, scikit-learn, Hydra: a few seconds) are
paid once, not once per run; where ``fork`` is not available each run is a
``cmpx`` process. The figures are drawn in this process. Each run's output is
printed whole, in the order above, once it and the runs before it have ended.
The numbers do not depend on any of this (nor on ``nthread``).
"""

from __future__ import annotations

import argparse
import multiprocessing
import multiprocessing.connection
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import NamedTuple


class Run(NamedTuple):
    """One ``cmpx`` command line and the run it must wait for (None: none)."""

    name: str
    args: list[str]
    after: str | None


def _forked(args: list[str], out_fd: int, err_fd: int) -> None:
    """In the forked child: ``cmpx.cli.main(args)`` with its output to two files."""
    from cmpx.cli import main

    os.dup2(out_fd, 1)  # what C code prints as well
    os.dup2(err_fd, 2)
    # Python's own streams anew on those files: the parent's may be anything (a
    # capture, a terminal's buffer); multiprocessing flushes them at the exit.
    sys.stdout = open(1, "w", encoding="utf-8", closefd=False)
    sys.stderr = open(2, "w", encoding="utf-8", closefd=False)
    sys.exit(main(args))


class _Started:
    """A run in progress: a forked child, or a ``cmpx`` process without fork."""

    def __init__(self, run: Run, fork: bool) -> None:
        self.run, self.start = run, time.perf_counter()
        self.out = tempfile.TemporaryFile("w+")
        self.err = tempfile.TemporaryFile("w+")
        if fork:
            ctx = multiprocessing.get_context("fork")
            self.proc = ctx.Process(target=_forked, name=run.name,
                                    args=(run.args, self.out.fileno(), self.err.fileno()))
            self.proc.start()
            self.sentinel = self.proc.sentinel
        else:
            self.proc = subprocess.Popen([sys.executable, "-m", "cmpx.cli", *run.args],
                                         stdout=self.out, stderr=self.err)
            self.sentinel = None

    def poll(self) -> int | None:
        """The exit code, or None while it runs."""
        if isinstance(self.proc, subprocess.Popen):
            return self.proc.poll()
        return self.proc.exitcode

    def report(self) -> tuple[str, str]:
        """(stdout, stderr) of the ended run."""
        texts = []
        for f in (self.out, self.err):
            f.seek(0)
            texts.append(f.read())
            f.close()
        return texts[0], texts[1]


def _wait_any(started: list[_Started]) -> None:
    """Block until one of ``started`` has ended."""
    sentinels = [s.sentinel for s in started if s.sentinel is not None]
    if len(sentinels) == len(started):
        multiprocessing.connection.wait(sentinels)
    else:
        while all(s.poll() is None for s in started):
            time.sleep(0.05)


def run_all(runs: list[Run], jobs: int, timings: dict[str, float]) -> None:
    """Run ``runs``, each once the run it needs has ended, ``jobs`` at a time.

    Each run's output is printed whole, in the order of ``runs``.

    Raises
    ------
    subprocess.CalledProcessError
        The first run (in that order) that failed, after every output that
        could be made has been printed; a run whose input failed is not started.
    """
    fork = "fork" in multiprocessing.get_all_start_methods()
    if fork:  # imported once here, inherited by every child
        import cmpx.cli  # noqa: F401
        import cmpx.commands.protocols  # noqa: F401
        import cmpx.database.generalize  # noqa: F401
        import cmpx.protocols  # noqa: F401
    waiting, running, ended = list(runs), [], {}
    failed = None
    printed = 0
    while waiting or running:
        for run in list(waiting):
            if len(running) >= jobs:
                break
            if run.after is None or run.after in ended:
                waiting.remove(run)
                if run.after is not None and ended[run.after][0] != 0:
                    ended[run.name] = (None, "", f"not run: {run.after} failed\n")
                    continue
                running.append(_Started(run, fork))
        if running:
            _wait_any(running)
        for started in [s for s in running if s.poll() is not None]:
            running.remove(started)
            timings[started.run.name] = time.perf_counter() - started.start
            ended[started.run.name] = (started.poll(), *started.report())
        while printed < len(runs) and runs[printed].name in ended:
            run = runs[printed]
            code, out, err = ended[run.name]
            print("+ cmpx " + " ".join(run.args), flush=True)
            sys.stdout.write(out)
            sys.stderr.write(err)
            sys.stdout.flush()
            sys.stderr.flush()
            if code != 0 and failed is None:
                failed = subprocess.CalledProcessError(1 if code is None else code,
                                                       ["cmpx", *run.args])
            printed += 1
    if failed is not None:
        raise failed


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("results/fig5"))
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                        help="runs side by side (default: one per core)")
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"--jobs must be >= 1, got {args.jobs}")
    runs = args.out / "runs"
    start = time.perf_counter()
    timings: dict[str, float] = {}
    dirs: list[Path] = []
    plan: list[Run] = []
    # one MuJoCo thread per run when runs share the cores (an override still wins)
    threads = ["nthread=1"] if args.jobs > 1 else []
    for seed in range(args.seeds):
        tag = "" if args.seeds == 1 else f"seed{seed}/"
        common = [*threads, f"seed={seed}", *args.overrides]
        learn = runs / f"{tag}learn"
        steps = [
            ("learn", learn, [], None),
            ("loo", runs / f"{tag}loo_gpr", [f"database.path={learn / 'database.npz'}"],
             "learn"),
            ("loo", runs / f"{tag}loo_mean", [f"database.path={learn / 'database.npz'}",
                                               "database.generalizer=mean"], "learn"),
            ("expand", runs / f"{tag}expand", [], None),
        ]
        for command, run_dir, extra, after in steps:
            plan.append(Run(f"{tag}{run_dir.name}",
                            [command, *common, *extra, f"hydra.run.dir={run_dir}"],
                            None if after is None else f"{tag}{after}"))
            dirs.append(run_dir)
    try:
        run_all(plan, args.jobs, timings)
    except subprocess.CalledProcessError as exc:
        print(f"reproduce_fig5.py: {' '.join(exc.cmd)} exited {exc.returncode}", file=sys.stderr)
        return 1
    import fig4  # this script's folder is first on sys.path
    import fig5

    for figure in (fig5, fig4):
        code = figure.main([*map(str, dirs), "--out", str(args.out)])
        if code:
            return code
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    print("wall time per run: " + ", ".join(f"{k} {v:.1f} s" for k, v in timings.items())
          + f"; {time.perf_counter() - start:.1f} s of wall time in all with {args.jobs} "
          f"side by side, {children.ru_utime + children.ru_stime:.1f} s of CPU in the runs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
