# The two README commands, `make reproduce-fig5` and `make test`, need only
# python3 and make: everything else is installed into .venv from PyPI.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
SEEDS  ?= 1

.PHONY: install test reproduce-fig5 bench lint clean calibrate

install: $(STAMP)

# Re-installs only when pyproject.toml changes; a half-made venv (no python)
# is made again.
$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --disable-pip-version-check -q -e '.[test]'
	@touch $@

test: install
	$(BIN)/python -m pytest -q

# The paper's Figs 4 and 5 into results/fig5/ (SEEDS=5 for five seeds).
reproduce-fig5: install
	$(BIN)/python experiments/reproduce_fig5.py --out results/fig5 --seeds $(SEEDS)

bench: install
	$(BIN)/cmpx bench

# Once, to set learner.e_c (then frozen by hand in configs/learner/default.yaml).
calibrate: install
	$(BIN)/python experiments/calibrate_e_c.py

lint: install
	$(BIN)/ruff check cmpx tests experiments

clean:
	rm -rf $(VENV) build dist *.egg-info
