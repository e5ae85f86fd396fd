# All set-up happens here: `make demo` and `make test` work on a fresh machine.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: test demo install reproduce bench lint clean

# A caching malloc where the system has one (Debian/Ubuntu: apt install libtcmalloc-minimal4):
# 11 % less CPU per quick-preset iteration than glibc's (benchmarks/RESULTS.md). The runs
# below preload it; without it they use glibc's, with the same results.
MALLOC ?= $(firstword $(wildcard /usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4 \
	/usr/lib/aarch64-linux-gnu/libtcmalloc_minimal.so.4 /usr/lib64/libtcmalloc_minimal.so.4))
RUN := $(if $(MALLOC),LD_PRELOAD=$(MALLOC) )$(PY)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	HF_HUB_OFFLINE=1 $(PY) -m pytest -q tests
	HF_HUB_OFFLINE=1 $(PY) -m pytest -q --doctest-modules liet

# The demo runs alone: every core (threads=0; the preset's one thread is for two runs side by
# side). On an AVX2-only CPU (fp32) two threads take a quick LIET iteration from 1.45 s to
# 0.99 s; with native bf16 from 0.83 to 0.79 s (benchmarks/RESULTS.md).
demo: $(STAMP)
	$(RUN) recipes/liet.py --config recipes/configs/liet_quick.yaml --demo threads=0

# The study (benchmarks/reproduce.py): e.g. make reproduce REPRODUCE_ARGS="--dry-run"
reproduce: $(STAMP)
	$(RUN) benchmarks/reproduce.py $(REPRODUCE_ARGS)

bench: $(STAMP)
	$(PY) benchmarks/bench.py

lint: $(STAMP)
	$(PY) -m ruff check liet recipes tests benchmarks

clean:
	rm -rf $(VENV) build *.egg-info
