# The two README commands, `make reproduce-fig5` and `make test`, need only
# python3 and make: everything else is installed into .venv from PyPI.
#
# Versions: by default `make install` pins every package to requirements.lock,
# the exact versions the committed results were made with. `make install
# LOCK=0` (or `make test LOCK=0`, ...) installs instead the newest versions the
# ranges in pyproject.toml allow. `make lock` rewrites requirements.lock from
# such a ranges install in a throw-away venv.
PYTHON   ?= python3
VENV     := .venv
BIN      := $(VENV)/bin
LOCKFILE := requirements.lock
LOCK     ?= 1
SEEDS    ?= 1
# The installer: uv (from PyPI into the venv, pinned here), which installs the
# same versions as pip in a fraction of pip's time (measured on a fresh clone
# of this repository: 42 s of wall time and 14 s of CPU against pip's 2 min of
# CPU, the same `pip freeze`); INSTALLER=pip uses pip alone. --compile-bytecode
# as pip does: without it, where PYTHONDONTWRITEBYTECODE is set, every process
# compiles scipy, scikit-learn, ... from source again.
INSTALLER  ?= uv
UV_VERSION := 0.13.8

ifeq ($(LOCK),0)
PIP_ARGS := --upgrade
STAMP    := $(VENV)/.installed-ranges
else
PIP_ARGS := -c $(LOCKFILE)
STAMP    := $(VENV)/.installed-locked
endif

.PHONY: install test test-fast reproduce-fig5 bench lint clean calibrate lock

install: $(STAMP)

# Re-installs when pyproject.toml or the lock changes, or when LOCK switches
# (one stamp per mode, the other removed); a half-made venv (no python) is
# made again.
$(STAMP): pyproject.toml $(LOCKFILE)
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
ifeq ($(INSTALLER),pip)
	$(BIN)/python -m pip install --disable-pip-version-check -q $(PIP_ARGS) -e '.[test]'
else
	@test -x $(BIN)/uv || $(BIN)/python -m pip install --disable-pip-version-check -q uv==$(UV_VERSION)
	$(BIN)/uv pip install --python $(BIN)/python -q --compile-bytecode $(PIP_ARGS) -e '.[test]'
endif
	@rm -f $(VENV)/.installed $(VENV)/.installed-*
	@touch $@

# compileall: the checkout's own modules as bytecode once (only what changed
# since), so that the suite's hundreds of cmpx processes do not each compile
# them again where PYTHONDONTWRITEBYTECODE is set (measured on a fresh clone
# with it set: the suite took 304 s without any bytecode, 223 s with it).
# -n auto: one pytest-xdist worker per core; worksteal: an idle worker takes
# queued tests from a busy one (a few tests run 10-40 s). The tests are
# independent: each makes its own run directories under pytest's tmp_path.
# The plugins are named, not found by their entry points: pytest rewrites the
# asserts of every module of a distribution that provides one, and Hydra's and
# Hypothesis's do (about 130 modules rewritten again in each worker, 3 s of
# its collection, where bytecode is not written).
PYTEST := PYTEST_DISABLE_PLUGIN_AUTOLOAD=1 $(BIN)/python -m pytest -p xdist.plugin \
          -p _hypothesis_pytestplugin
test: install
	$(BIN)/python -m compileall -q cmpx tests experiments
	$(PYTEST) -q -n auto --dist worksteal

# Everything but the tests marked slow (@pytest.mark.slow).
test-fast: install
	$(BIN)/python -m compileall -q cmpx tests experiments
	$(PYTEST) -q -n auto --dist worksteal -m "not slow"

# requirements.lock from the newest versions pyproject.toml's ranges allow,
# installed into a throw-away venv (not .venv). Commit it with results made
# from it.
LOCK_VENV := build/lock-venv
lock:
	rm -rf $(LOCK_VENV)
	$(PYTHON) -m venv $(LOCK_VENV)
	$(LOCK_VENV)/bin/python -m pip install --disable-pip-version-check -q -e '.[test]'
	{ echo "# Exact versions of every package 'pip install -e .[test]' installs: the set the"; \
	  echo "# committed results were made with. Written by 'make lock'; used by 'make install'"; \
	  echo "# (LOCK=0 installs pyproject.toml's ranges instead)."; \
	  $(LOCK_VENV)/bin/python -c 'import platform as p; print("# Python", p.python_version(), \
	    "on", p.system(), p.machine())'; \
	  $(LOCK_VENV)/bin/python -m pip freeze --exclude-editable; } > $(LOCKFILE).tmp
	mv $(LOCKFILE).tmp $(LOCKFILE)
	rm -rf $(LOCK_VENV)

# The paper's Figs 4 and 5 into results/fig5/ (SEEDS=5 for five seeds).
reproduce-fig5: install
	$(BIN)/python experiments/reproduce_fig5.py --out results/fig5 --seeds $(SEEDS)

bench: install
	$(BIN)/cmpx bench hydra.run.dir=results/bench

# Once, to set learner.e_c (then frozen by hand in configs/learner/default.yaml).
calibrate: install
	$(BIN)/python experiments/calibrate_e_c.py

# The docs' generated tables (README's and docs/code-map.md's code map,
# experiments/README.md's scripts, docs/configuration.md's experiment files)
# rewritten from the docstrings; tests/test_docs_current.py fails when they are
# stale. The standard library only, so no install first.
.PHONY: docs
docs:
	$(PYTHON) tools/docs_tables.py --write

lint: install
	$(BIN)/ruff check cmpx tests experiments tools

clean:
	rm -rf $(VENV) build dist *.egg-info
