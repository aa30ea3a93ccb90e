"""Every run records the versions of the libraries that decide its numbers: in
the MCAP file's metadata (read back with the mcap library's own reader) and,
through recover, in a repaired copy of a killed run's file."""

from importlib import metadata

import numpy as np
from mcap.reader import make_reader

from cmpx.output.mcap_log import VERSIONS_METADATA, McapLog, read_log, read_metadata, recover
from cmpx.provenance import DISTRIBUTIONS, library_versions


def _one_execution(log: McapLog) -> None:
    """Two simulations, three logged steps each."""
    B, K = 2, 3
    rng = np.random.default_rng(0)
    shapes = {"q": 7, "q_dot": 7, "tau_u": 7, "tau_f": 7, "p_d": 3, "p": 3, "e": 3, "e_rot": 3}
    execution = {name: rng.normal(size=(B, K, n)) for name, n in shapes.items()}
    execution["contact_force"] = rng.normal(size=(B, K))
    execution["depth"] = rng.normal(size=(B, K))
    execution["t"] = np.tile(np.arange(K) * 0.01, (B, 1))
    rows = [{"hole": h, "epoch": 1, "e_p": 1.0} for h in range(B)]
    log.write_execution(np.arange(B), np.ones(B, dtype=int), execution, rows, duration=0.03)


def test_library_versions_are_the_installed_ones():
    versions = library_versions()
    assert tuple(versions) == DISTRIBUTIONS
    for name, version in versions.items():
        assert version == metadata.version(name) != ""


def test_mcap_metadata_holds_the_library_versions(tmp_path):
    path = tmp_path / "run.mcap"
    with McapLog(path) as log:
        _one_execution(log)
    with open(path, "rb") as f:
        records = list(make_reader(f).iter_metadata())
    assert [r.name for r in records] == [VERSIONS_METADATA]
    assert records[0].metadata == library_versions()
    assert set(records[0].metadata) == {"mujoco", "numpy", "scipy", "scikit-learn", "hydra-core"}
    assert read_metadata(path) == {VERSIONS_METADATA: library_versions()}


def test_recover_keeps_the_metadata_and_every_finished_message(tmp_path):
    path = tmp_path / "killed.mcap"
    log = McapLog(path)
    _one_execution(log)  # flushed: a finished chunk, no summary section yet
    killed = path.read_bytes()
    log.close()
    path.write_bytes(killed)
    fixed = tmp_path / "fixed.mcap"
    assert recover(path, fixed) == 4 * 2 * 3 + 2  # four signal groups, two summaries
    assert read_metadata(fixed) == {VERSIONS_METADATA: library_versions()}
    assert len(read_log(fixed)["/joint_state"]) == 2 * 3
