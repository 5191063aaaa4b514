# exosim: every target creates or updates the project's virtual environment itself.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo profile test lint calibrate bench lock clean

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade "pip==26.0"
	$(BIN)/python -m pip install --quiet --constraint constraints.txt --editable ".[dev]"
	touch $@

demo: $(STAMP)  ## the bundled trial Free vs Exo beside the study, into results/demo/
	$(BIN)/exosim demo --out results/demo

profile: $(STAMP)  ## the Skelex 360 support profile for every setting, into results/profile/
	$(BIN)/exosim profile

test: $(STAMP) lint  ## lint, format check and the test suite, on every core
	$(BIN)/python -m pytest -n auto

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

calibrate: $(STAMP)  ## refit the unpublished device parameters, rewrite calibrated.toml
	$(BIN)/exosim calibrate --write

bench: $(STAMP)  ## throughput benchmarks (not timed tests)
	$(BIN)/python benchmarks/bench_profile.py
	$(BIN)/python benchmarks/bench_chain.py
	$(BIN)/python benchmarks/bench_model.py
	$(BIN)/python benchmarks/bench_ik.py
	$(BIN)/python benchmarks/bench_trial.py
	$(BIN)/python benchmarks/bench_equilibrium.py
	$(BIN)/python benchmarks/bench_startup.py
	$(BIN)/python benchmarks/bench_review.py
	$(BIN)/python benchmarks/bench_tables.py
	$(BIN)/python benchmarks/bench_scale.py
	$(BIN)/python benchmarks/bench_batch.py

lock: $(STAMP)  ## record the installed versions in constraints.txt
	{ echo "# Exact versions of every package exosim installs (Python 3.11, x86_64 Linux)."; \
	  echo "# Regenerate with 'make lock' after changing pyproject.toml."; \
	  $(BIN)/python -m pip freeze --exclude-editable; } > constraints.txt

clean:
	rm -rf $(VENV) results/profile
