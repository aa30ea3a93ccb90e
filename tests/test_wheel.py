"""The wheel holds every package and the configs: an installed cmpx works outside the
checkout."""

import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest
import yaml
from conftest import ROOT

from cmpx import native

pytestmark = pytest.mark.slow  # builds and installs a wheel


def _sh(*cmd, cwd, **kw):
    out = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=600, **kw)
    assert out.returncode == 0, f"{cmd}: {out.stdout}\n{out.stderr}"
    return out


def test_wheel_installs_and_finds_its_configs(tmp_path):
    dist = tmp_path / "dist"
    uv = Path(sys.executable).parent / "uv"  # make install's installer, where it is uv
    if uv.exists():  # the same PEP 517 build, its isolated environment from uv's cache
        _sh(str(uv), "build", "--wheel", "--out-dir", str(dist), str(ROOT), cwd=tmp_path)
    else:
        _sh(sys.executable, "-m", "build", "--wheel", "--outdir", str(dist), str(ROOT),
            cwd=tmp_path)
    (wheel,) = dist.glob("cmpx-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    for config in ("learn.yaml", "common.yaml", "task/peg_in_hole.yaml", "controller/stiff.yaml",
                   "experiment/quick.yaml", "__init__.py"):
        assert f"cmpx/configs/{config}" in names
    assert "cmpx/native/loop.c" in names  # the native loop is built from it on first use
    # every package of the checkout ships (pyproject.toml lists them by hand)
    in_wheel = {n.rsplit("/", 1)[0].replace("/", ".") for n in names if n.endswith("/__init__.py")}
    in_checkout = {"cmpx", "cmpx.configs"} | {
        ".".join(init.parent.relative_to(ROOT).parts)
        for init in (ROOT / "cmpx").rglob("__init__.py") if "__pycache__" not in init.parts}
    assert in_checkout <= in_wheel, f"not in the wheel: {sorted(in_checkout - in_wheel)}"

    # A fresh venv with only the wheel; its dependencies are borrowed from this
    # interpreter's site-packages through a .pth (paths in a .pth are not
    # scanned for .pth files, so the checkout's editable install stays out).
    venv = tmp_path / "venv"
    _sh(sys.executable, "-m", "venv", "--without-pip", str(venv), cwd=tmp_path)
    py = venv / "bin" / "python"
    site = Path(_sh(str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])",
                    cwd=tmp_path).stdout.strip())
    (site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    _sh(str(py), "-m", "pip", "install", "--no-deps", "--no-index", "-q", str(wheel), cwd=tmp_path)

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    where = _sh(str(py), "-c", "import cmpx, cmpx.configs; print(cmpx.__file__)", cwd=elsewhere)
    assert str(venv) in where.stdout  # the wheel's copy, not the checkout
    cmpx_script = venv / "bin" / "cmpx"
    out = _sh(str(cmpx_script), "learn", "--cfg", "job", cwd=elsewhere)
    cfg = yaml.safe_load(out.stdout)
    assert len(cfg["task"]["holes"]) == 13
    assert _sh(str(cmpx_script), "--help", cwd=elsewhere).stdout.count("protocol") == 3
    assert list(elsewhere.iterdir()) == []
    # the installed copy builds its native loop (into a cache of its own here)
    built = _sh(str(py), "-c", "from cmpx import native; print(native.load() is not None, "
                "native.SOURCE)", cwd=elsewhere, env={**os.environ,
                                                      "CMPX_CACHE_DIR": str(tmp_path / "c")})
    if native._compiler() is not None:
        assert built.stdout.startswith("True") and str(venv) in built.stdout
