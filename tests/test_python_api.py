"""The Python API (cmpx.compose, cmpx.run, cmpx.load_run): docs/python-api.md's
code blocks run as written, and a run's tables are the command line's files."""

import re
from pathlib import Path

import pandas as pd
import pytest
from conftest import run_cmpx_here

import cmpx

ROOT = Path(__file__).resolve().parents[1]
QUICK = ["experiment=quick"]
#: experiment=quick's movement cut to 0.6 s: for what is about files, tables and
#: checks rather than the numbers (the page above runs experiment=quick itself).
SHORT = [*QUICK, "task.t_approach=0.3", "task.t_insert=0.2", "task.t_hold=0.1"]
#: Two holes that converge after 1 and 3 epochs (e_p 12.2; 17.8 -> 12.4).
TWO = [*SHORT, "task.only=[0,12]", "learner.max_epochs=3", "learner.e_c=13"]


def _blocks(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(encoding="utf-8"), flags=re.S)


def test_the_python_api_page_runs_as_written(tmp_path, monkeypatch):
    """Every ``python`` block of docs/python-api.md, in order, in one namespace, in an
    empty folder (the page's own asserts are part of it)."""
    blocks = _blocks(ROOT / "docs" / "python-api.md")
    assert len(blocks) >= 5
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for k, block in enumerate(blocks):
        try:
            exec(compile(block, f"docs/python-api.md block {k + 1}", "exec"), namespace)
        except Exception as exc:
            raise AssertionError(f"docs/python-api.md block {k + 1} failed: {exc!r}") from exc
    # In memory means nothing on disk but what the page asked for.
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs"]


def test_run_summary_is_the_command_lines_summary_csv(tmp_path):
    """The same overrides through `cmpx learn` and through cmpx.run: the CLI's file
    read by pandas is the Run's DataFrame, value for value (one computation)."""
    done = run_cmpx_here("learn", *TWO, "hydra.run.dir=cli", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    in_memory = cmpx.run("learn", TWO)
    assert len(in_memory.summary) == 2 and len(in_memory.epochs) > 2
    for table in ("summary", "epochs"):
        pd.testing.assert_frame_equal(getattr(in_memory, table),
                                      pd.read_csv(tmp_path / "cli" / f"{table}.csv"),
                                      check_exact=True)
    back = cmpx.load_run(tmp_path / "cli")
    assert back.command == "learn" and back.directory == tmp_path / "cli"
    assert back.database == in_memory.database and len(back.database) > 0
    pd.testing.assert_frame_equal(back.summary, in_memory.summary, check_exact=True)


def test_a_database_in_memory_is_checked_as_a_file_is():
    panda = cmpx.run("learn", [*SHORT, "robot=panda", "learner.max_epochs=1",
                               "learner.e_c=1000"])
    assert len(panda.database) == 3
    with pytest.raises(cmpx.InputError, match=r"^robot: .*'panda'.*'lwr4'"):
        cmpx.run("loo", QUICK, database=panda.database)
    with pytest.raises(cmpx.InputError, match="learn takes no database"):
        cmpx.run("learn", QUICK, database=panda.database)


def test_bad_input_is_the_command_lines_line():
    with pytest.raises(cmpx.InputError, match=r"^learner\.forgetting: must be in \(0, 1\]"):
        cmpx.compose("learn", ["learner.forgetting=1.5"])
    with pytest.raises(cmpx.InputError, match=r"^task\.holes\[1\] .*out of reach"):
        cmpx.compose("learn", ["task.holes=[[0.55,0.0],[0.9,0.0]]"])
    with pytest.raises(cmpx.InputError, match="unknown command 'stability'"):
        cmpx.run("stability")
    with pytest.raises(cmpx.InputError, match="give out_dir"):
        cmpx.run("learn", [*QUICK, "resume=true"])


def test_a_run_made_here_resumes_only_with_its_own_config(tmp_path):
    one = [*SHORT, "task.only=[6]", "learner.max_epochs=2", "learner.e_c=13"]  # 2 epochs
    first = cmpx.run("learn", one, out_dir=tmp_path / "run")
    with pytest.raises(cmpx.InputError, match=r"seed"):
        cmpx.run("learn", [*one, "seed=3", "resume=true"], out_dir=tmp_path / "run")
    again = cmpx.run("learn", [*one, "resume=true"], out_dir=tmp_path / "run")
    pd.testing.assert_frame_equal(again.summary, first.summary, check_exact=True)
