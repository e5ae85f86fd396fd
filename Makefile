# All set-up happens here: `make demo` and `make test` work on a fresh machine.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: test demo install reproduce bench lint clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	HF_HUB_OFFLINE=1 $(PY) -m pytest -q tests
	HF_HUB_OFFLINE=1 $(PY) -m pytest -q --doctest-modules liet

demo: $(STAMP)
	$(PY) recipes/liet.py --config recipes/configs/liet_quick.yaml --demo

# The study (benchmarks/reproduce.py): e.g. make reproduce REPRODUCE_ARGS="--dry-run"
reproduce: $(STAMP)
	$(PY) benchmarks/reproduce.py $(REPRODUCE_ARGS)

bench: $(STAMP)
	$(PY) benchmarks/bench.py

lint: $(STAMP)
	$(PY) -m ruff check liet recipes tests benchmarks

clean:
	rm -rf $(VENV) build *.egg-info
