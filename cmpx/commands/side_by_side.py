"""Several ``cmpx`` command lines run side by side (the experiment scripts' runner).

Each starts as soon as the run it needs has ended.

Each run is ``cmpx.cli.main`` in a child forked from this process after the
libraries are imported, so the imports (MuJoCo, scikit-learn, Hydra: a few
seconds) are paid once, not once per run; where ``fork`` is not available each
run is a ``cmpx`` process. Each run's output is printed whole, in the order of
the plan, once it and the runs before it have ended. The numbers do not
depend on any of this.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.connection
import os
import subprocess
import sys
import tempfile
import time
from typing import NamedTuple


class Run(NamedTuple):
    """One ``cmpx`` command line and the run it must wait for (None: none)."""

    name: str
    args: list[str]
    after: str | None


def _forked(args: list[str], out_fd: int, err_fd: int, main=None) -> None:
    """In the forked child: ``main(args)`` (default ``cmpx.cli.main``) with its
    output to two files."""
    if main is None:
        from cmpx.cli import main

    os.dup2(out_fd, 1)  # what C code prints as well
    os.dup2(err_fd, 2)
    # Python's own streams anew on those files: the parent's may be anything (a
    # capture, a terminal's buffer); multiprocessing flushes them at the exit.
    sys.stdout = open(1, "w", encoding="utf-8", closefd=False)
    sys.stderr = open(2, "w", encoding="utf-8", closefd=False)
    sys.exit(main(args))


class Started:
    """A run in progress: a forked child, or a ``cmpx`` process without fork.

    Parameters
    ----------
    run : Run
    fork : bool
        Fork this process (else start a ``cmpx`` process).
    main : callable, optional
        What the forked child runs on ``run.args`` (default ``cmpx.cli.main``).
    """

    def __init__(self, run: Run, fork: bool, main=None) -> None:
        self.run, self.start = run, time.perf_counter()
        self.out = tempfile.TemporaryFile("w+")
        self.err = tempfile.TemporaryFile("w+")
        if fork:
            ctx = multiprocessing.get_context("fork")
            self.proc = ctx.Process(target=_forked, name=run.name,
                                    args=(run.args, self.out.fileno(), self.err.fileno(),
                                          main))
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


def wait_any(started: list[Started]) -> None:
    """Block until one of ``started`` has ended."""
    sentinels = [s.sentinel for s in started if s.sentinel is not None]
    if len(sentinels) == len(started):
        multiprocessing.connection.wait(sentinels)
    else:
        while all(s.poll() is None for s in started):
            time.sleep(0.05)


def run_all(runs: list[Run], jobs: int, timings: dict[str, float], on_idle=None) -> None:
    """Run ``runs``, each once the run it needs has ended, ``jobs`` at a time.

    Each run's output is printed whole, in the order of ``runs``. ``on_idle``,
    if given, is called once, as soon as a core is free and no run is left
    to start (the parent's own work, e.g. its imports for the figures, then
    costs no run any time).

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
        import cmpx.protocols  # noqa: F401
    # scikit-learn (a few seconds) only after the first run has started: that
    # run (learn) does not need it, and every later one inherits it.
    later = fork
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
                running.append(Started(run, fork))
                if later:
                    import cmpx.database.generalize  # noqa: F401
                    later = False
        if on_idle is not None and not waiting and len(running) < jobs:
            on_idle()
            on_idle = None
        if running:
            wait_any(running)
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
