"""requirements.lock, the exact versions `make install` pins: one `name==version`
line per package that `pip install -e '.[test]'` brings in, each inside the
range pyproject.toml allows, so that a dependency added or re-ranged without
`make lock` fails here."""

import re
from importlib import metadata

import pytest
from conftest import ROOT
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

LOCK = ROOT / "requirements.lock"


def _pins() -> dict[str, Version]:
    pins = {}
    for line in LOCK.read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        match = re.fullmatch(r"([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s=;]+)", line)
        assert match, f"not an exact pin: {line!r}"
        name = canonicalize_name(match[1])
        assert name not in pins, f"{name} pinned twice"
        pins[name] = Version(match[2])
    return pins


def _requirements(distribution: str, extras: set[str]) -> list[Requirement]:
    """What ``distribution[extras]`` asks for on this platform."""
    out = []
    for text in metadata.requires(distribution) or []:
        req = Requirement(text)
        if req.marker is None or any(req.marker.evaluate({"extra": e}) for e in extras | {""}):
            out.append(req)
    return out


def test_every_line_is_an_exact_pin_and_cmpx_is_not_one():
    pins = _pins()
    assert "cmpx" not in pins
    assert {"mujoco", "numpy", "scipy", "scikit-learn", "hydra-core"} <= set(pins)


def test_each_direct_dependency_is_pinned_inside_its_range():
    pins = _pins()
    for req in _requirements("cmpx", {"test"}):
        name = canonicalize_name(req.name)
        assert name in pins, f"{name} is required but not in requirements.lock (make lock)"
        assert req.specifier.contains(pins[name], prereleases=True), (
            f"requirements.lock pins {name}=={pins[name]}, outside {req} (make lock)")


def test_the_whole_install_is_pinned():
    """The transitive closure, walked through the installed packages' metadata."""
    pins = _pins()
    todo, seen = [("cmpx", {"test"})], set()
    while todo:
        distribution, extras = todo.pop()
        for req in _requirements(distribution, extras):
            name = canonicalize_name(req.name)
            if (name, frozenset(req.extras)) in seen:
                continue
            seen.add((name, frozenset(req.extras)))
            assert name in pins, f"{name} (needed by {distribution}) is not in requirements.lock"
            try:
                metadata.distribution(name)
            except metadata.PackageNotFoundError:
                pytest.fail(f"{name} is pinned but not installed")
            todo.append((name, set(req.extras)))
    needed = {name for name, _ in seen}
    assert set(pins) == needed, f"pinned but not needed: {sorted(set(pins) - needed)}"
