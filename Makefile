# Two commands on a fresh machine: `make demo` (the whole pipeline on the embedded data) and `make test`.
# Each sets up what it needs, idempotently: a venv in the checkout, and Debian packages when run as root.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
# The venv is rebuilt when the declared dependencies change.
STAMP := $(VENV)/.installed-$(shell sha1sum pyproject.toml | cut -c1-12)
DEBIAN_PACKAGES := calculix-ccx mrcal python3-mrcal mrgingham
# Only the slow tests need these: chromium for the avatar viewer's browser test.
SLOW_DEBIAN_PACKAGES := chromium

.PHONY: demo test test-slow test-slurm lint system setup clean

setup: $(STAMP) system

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet --editable '.[workflow,dev,fast]'
	rm -f $(VENV)/.installed-*
	touch $@

# Debian packages the pipeline uses (ccx for the CalculiX path, mrcal and mrgingham for the mrcal calibration). Installed only when missing and run as root;
# otherwise the tests that need them skip and say so.
system:
	@missing=""; for p in $(DEBIAN_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing Debian packages:$$missing"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
	  else echo "note: Debian packages missing:$$missing (not root: their tests will skip)"; fi; \
	fi

demo: setup
	$(BIN)/snakemake --profile profiles/default
	$(BIN)/snakemake --profile profiles/default --report report.html
	@echo "results in results/, figures in results/*/figures/, report in report.html"

test: setup
	$(BIN)/python -m pytest -q

# The slow tests (a killed-and-recovered workflow run compared with an uninterrupted one, ...): CI runs them too.
test-slow: setup
	@$(MAKE) --no-print-directory system DEBIAN_PACKAGES="$(SLOW_DEBIAN_PACKAGES)"
	$(BIN)/python -m pytest -q -m slow

# A one-node SLURM cluster on this machine (as root; ci/slurm-cluster-test), the workflow run through it.
test-slurm: setup
	$(BIN)/python -m pytest -q -m slurm

lint: setup
	$(BIN)/snakemake --lint
	$(BIN)/snakefmt --check Snakefile workflow/

clean:
	rm -rf results resources logs benchmarks .snakemake report.html
