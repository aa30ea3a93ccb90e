"""The command line (docs/cli.md): dispatch, --help, validation before any output."""

import pytest
import yaml

from cmpx.cli import check_output_dir, expand_sweeps, main
from cmpx.commands import COMMANDS
from cmpx.config import default_conf


def test_help_lists_every_command_with_one_line(cmpx):
    out = cmpx("--help")
    assert out.returncode == 0
    for name, command in COMMANDS.items():
        assert f"  {name}" in out.stdout
        assert command.summary in out.stdout


def test_unknown_command_exits_2_with_one_line(cmpx):
    out = cmpx("lern")
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0
    assert "unknown command 'lern'" in out.stderr
    assert "learn" in out.stderr  # names the valid ones


@pytest.mark.slow
def test_cfg_job_prints_the_composed_config(cmpx):
    out = cmpx("learn", "--cfg", "job")
    assert out.returncode == 0, out.stderr
    cfg = yaml.safe_load(out.stdout)
    assert cfg["task"]["holes"] == default_conf().task.holes
    assert cfg["learner"]["n_kernels"] == 25
    assert cfg["learner"]["forgetting"] == 0.995
    assert cfg["controller"]["name"] == "compliant"
    assert cfg["database"]["generalizer"] == "gpr"
    assert not (cmpx.cwd / "results").exists()


@pytest.mark.slow
def test_group_option_and_experiment_compose(cmpx):
    out = cmpx("loo", "controller=stiff", "experiment=quick", "seed=3", "--cfg", "job")
    assert out.returncode == 0, out.stderr
    cfg = yaml.safe_load(out.stdout)
    assert cfg["controller"]["name"] == "stiff"
    assert cfg["controller"]["kp_pos"] >= 2000
    assert cfg["task"]["only"] == [0, 6, 12]  # the experiment file wins over the task group
    assert cfg["seed"] == 3


def test_no_command_prints_usage_and_exits_2(cmpx):
    out = cmpx()
    assert out.returncode == 2
    assert "usage: cmpx <command>" in out.stdout
    assert list(cmpx.cwd.iterdir()) == []


# One command line per way bad input is found: a key no section has, a value
# of the wrong type, a range check, an unknown group option or registered
# name, a key added with +, a sweep (with and without -m), the model's checks
# (out of reach, off the table, into the arm). The other range checks take
# the same path from validate() to the same one line: RANGES below checks
# their messages on the config itself.
BAD = [
    (["learner.alpah=3"], "learner.alpah"),
    (["learner.alpha_t=abc"], "learner.alpha_t"),
    (["learner.forgetting=0"], "learner.forgetting"),
    (["learner=robust", "learner.alpha_r=-1"], "learner.alpha_r"),
    (["controller=floppy"], "controller/floppy"),
    (["database.generalizer=svm"], "database.generalizer"),
    (["+learner.extra=1"], "learner.extra"),
    (["task.holes=[[0.5]]"], "task.holes[0]"),
    (["seed=abc"], "seed"),
    (["-m", "learner.e_c=1,-1"], "learner.e_c"),
    (["-m", "seed=0,1,x"], "seed"),
    (["seed=0,1"], "seed=0,1"),  # a sweep without --multirun
    (["task.holes=[[0.55,0.0],[0.9,0.0]]"], "task.holes[1]"),  # out of reach
    (["task.holes=[[0.55,0.0],[1.5,0.0]]"], "task.holes[1]"),  # off the table
    (["task.holes=[[0.45,0.0]]", "task.hole_top_z=0.45"], "task.holes[0]"),  # hits the arm
    (["task.start=[2.0,0.0,0.4]"], "task.start"),
]
#: (section, key, value, the message's start): a range check each, on the config.
RANGES = [
    ("learner", "forgetting", 1.5, "learner.forgetting: must be in (0, 1]"),
    ("learner", "n_kernels", 1, "learner.n_kernels: must be >= 2"),
    ("learner", "e_c", 0.0, "learner.e_c: must be > 0"),
    ("learner", "e_c", -2.5, "learner.e_c: must be > 0"),
    ("learner", "alpha_t", -1.0, "learner.alpha_t: must be > 0"),
    ("learner", "beta_r", -0.5, "learner.beta_r: must be >= 0"),
    ("learner", "max_epochs", 0, "learner.max_epochs: must be >= 1"),
    ("controller", "kp_pos", 0.0, "controller.kp_pos: must be > 0"),
    ("controller", "kp_rot", -5.0, "controller.kp_rot: must be > 0"),
    ("task", "holes", [], "task.holes: is empty"),
    ("task", "only", [0, 13], "task.only: index 13 out of range"),
    ("task", "order", [1, 1], "task.order: index 1 is repeated"),
    (None, "seed", -1, "seed: must be >= 0"),  # numpy takes non-negative seeds only
]
BAD_COLLIDE = [(["collide.hole=13"], "out of range for 13 holes"),
               (["collide.hole=-1"], "must be >= 0")]


@pytest.mark.slow
@pytest.mark.parametrize(("overrides", "key"), BAD, ids=[b[1] + ":" + b[0][-1] for b in BAD])
def test_bad_input_exits_2_with_one_line_naming_the_key(overrides, key, capsys, tmp_path,
                                                        monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    assert main(["learn", *overrides]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err
    assert key in err
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == []  # no output directory


@pytest.mark.parametrize(("section", "key", "value", "message"), RANGES,
                         ids=[f"{r[0]}.{r[1]}={r[2]}" for r in RANGES])
def test_each_range_check_names_its_key(section, key, value, message):
    from cmpx.config import validate
    from cmpx.errors import ConfigError

    conf = default_conf()
    setattr(conf if section is None else getattr(conf, section), key, value)
    with pytest.raises(ConfigError) as bad:
        validate(conf)
    assert str(bad.value).startswith(message) and "\n" not in str(bad.value)


@pytest.mark.parametrize(("overrides", "reason"), BAD_COLLIDE)
def test_collide_hole_is_checked_before_any_output(overrides, reason, capsys, tmp_path,
                                                   monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["collide", *overrides]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "collide.hole" in err and reason in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_typo_in_a_group_file_is_caught(cmpx, tmp_path):
    user = tmp_path / "myconf" / "learner"
    user.mkdir(parents=True)
    (user / "mine.yaml").write_text("n_kernels: 30\nalpah: 3\n")
    out = cmpx("learn", "--config-dir", str(tmp_path / "myconf"), "learner=mine")
    assert out.returncode == 2
    assert "alpah" in out.stderr and out.stderr.strip().count("\n") == 0
    # A group file that leaves a key out: the key is named (the defaults live in
    # the YAML only) ...
    (user / "mine.yaml").write_text("n_kernels: 30\n")
    out = cmpx("learn", "--config-dir", str(tmp_path / "myconf"), "learner=mine", "--cfg", "job")
    assert out.returncode == 2
    assert "learner.forgetting: has no value" in out.stderr
    assert out.stderr.strip().count("\n") == 0
    # ... and one that extends the default file takes the rest from it.
    (user / "mine.yaml").write_text("defaults:\n  - default\n  - _self_\nn_kernels: 30\n")
    out = cmpx("learn", "--config-dir", str(tmp_path / "myconf"), "learner=mine", "--cfg", "job")
    assert out.returncode == 0, out.stderr
    learner = yaml.safe_load(out.stdout)["learner"]
    assert learner["n_kernels"] == 30 and learner["forgetting"] == 0.995


@pytest.mark.slow
def test_traceback_only_when_asked(cmpx):
    out = cmpx("learn", "learner.forgetting=2", env={"HYDRA_FULL_ERROR": "1"})
    assert out.returncode != 0
    assert "Traceback" in out.stderr


def test_sweeps_are_validated_value_by_value():
    jobs = expand_sweeps(["seed=0,1,2", "learner.e_c=5,6", "controller=stiff"], multirun=True)
    assert ["seed=0", "learner.e_c=5", "controller=stiff"] in jobs
    flat = {o for job in jobs for o in job}
    assert {"seed=1", "seed=2", "learner.e_c=6"} <= flat
    assert len(jobs) == 1 + 2 + 1  # linear in the values, not their product


# Directories no process can make, root included (CI runs as root, which a
# chmod-000 folder would not stop): /proc refuses new entries to root too, and a
# regular file cannot hold a folder. (directory, the folder the message names);
# "{file}" is a regular file in the current folder.
UNWRITABLE = [
    ("/proc/x", "/proc"),              # missing, under an unwritable folder
    ("/proc", "/proc"),                # existing and unwritable
    ("{file}/x", "{file}"),            # its parent is a file
    ("{file}", "{file}"),              # itself a file
    ("a_file/x/y", "a_file"),          # relative to the current folder, blocked by a file
]


@pytest.mark.parametrize(("directory", "named"), UNWRITABLE, ids=[u[0] for u in UNWRITABLE])
def test_unwritable_run_dir_exits_2_with_one_line_naming_it(directory, named, capsys, tmp_path,
                                                            monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    directory, named = (d.format(file=blocker) for d in (directory, named))
    assert main(["learn", f"hydra.run.dir={directory}"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err
    prefix = f"cmpx learn: hydra.run.dir={directory}: "
    assert err.startswith(prefix), err
    assert named in err[len(prefix):]
    assert "Traceback" not in err
    assert [f.name for f in tmp_path.iterdir()] == ["a_file"]  # nothing made
    assert blocker.read_text() == ""


def test_unwritable_sweep_dir_exits_2_before_any_job(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["learn", "-m", "seed=0,1", "hydra.sweep.dir=/proc/sweep"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == ("cmpx learn: hydra.sweep.dir=/proc/sweep: cannot be created, "
                   "/proc is not writable")
    assert list(tmp_path.iterdir()) == []


def test_writable_run_dir_passes_and_is_left_untouched(tmp_path):
    existing = tmp_path / "run"
    existing.mkdir()
    check_output_dir("hydra.run.dir", str(existing))
    check_output_dir("hydra.run.dir", str(tmp_path / "new" / "deeper"))
    assert [f.name for f in tmp_path.iterdir()] == ["run"]  # the check leaves nothing behind
    assert list(existing.iterdir()) == []


@pytest.mark.slow
def test_cfg_job_writes_nothing_so_any_run_dir_will_do(cmpx):
    out = cmpx("learn", "hydra.run.dir=/proc/x", "--cfg", "job")
    assert out.returncode == 0, out.stderr
    assert yaml.safe_load(out.stdout)["seed"] == 0


def test_a_single_run_writes_what_hydras_app_writes(tmp_path, monkeypatch):
    """One run from overrides alone is composed once, in preflight, and run from
    that config: its .hydra/ files, tables and log lines are those of the same
    run through Hydra's app (multirun, --cfg, ... still go that way)."""
    from cmpx.cli import _run_hydra_app

    monkeypatch.chdir(tmp_path)
    tiny = ["task.only=[0]", "task.t_approach=0.3", "task.t_insert=0.2", "task.t_hold=0.1",
            "learner.max_epochs=1", "log.mcap=false", "nthread=1"]
    runs = {}
    for way, run in (("direct", main), ("hydra", lambda argv: _run_hydra_app(argv[0], argv[1:]))):
        out = tmp_path / way
        assert run(["learn", *tiny, f"hydra.run.dir={out}"]) == 0
        runs[way] = out

    def text(way, name):
        return (runs[way] / name).read_text().replace(str(runs[way]), "RUN")

    for name in (".hydra/config.yaml", ".hydra/hydra.yaml", ".hydra/overrides.yaml",
                 "epochs.csv", "summary.csv"):
        assert text("direct", name) == text("hydra", name), name

    def messages(way):  # the log without its time stamps
        return [line.split(" - ", 1)[-1] for line in text(way, "learn.log").splitlines()]

    assert messages("direct") == messages("hydra")
