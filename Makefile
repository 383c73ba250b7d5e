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
	$(BIN)/python -m pip install --quiet --editable '.[workflow,dev,fast,live]'
	rm -f $(VENV)/.installed-*
	touch $@

# Debian packages the pipeline uses (ccx for the CalculiX path, mrcal and mrgingham for the mrcal calibration). Installed only when missing and run as root;
# otherwise the tests that need them skip and say so. They are optional, so a failed install is a note, not an error.
# On a fresh machine another apt (unattended upgrades) may hold the package lock: wait for it up to this many seconds
# (apt-get install waits itself; apt-get update does not wait for the lists lock, so it is retried).
APT_LOCK_TIMEOUT ?= 120
system:
	@missing=""; for p in $(DEBIAN_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -z "$$missing" ]; then exit 0; fi; \
	if [ "$$(id -u)" != 0 ] || ! command -v apt-get >/dev/null; then \
	  echo "note: Debian packages missing:$$missing (not root or no apt-get: their tests will skip)"; exit 0; fi; \
	echo "installing Debian packages:$$missing (waiting up to $(APT_LOCK_TIMEOUT) s if another apt holds the lock)"; \
	end=$$((SECONDS + $(APT_LOCK_TIMEOUT))); log=$$(mktemp); \
	apt_get() { DEBIAN_FRONTEND=noninteractive apt-get -qq -o DPkg::Lock::Timeout=$$((end > SECONDS ? end - SECONDS : 0)) "$$@"; }; \
	until { apt_get update && apt_get install -y $$missing; } >$$log 2>&1; do \
	  if [ $$SECONDS -lt $$end ] && grep -q "Could not get lock" $$log; then sleep 5; continue; fi; \
	  echo "note: Debian packages not installed:$$missing ($$(grep -m1 '^E:' $$log || tail -n1 $$log)): going on without them, their tests will skip"; \
	  break; \
	done; rm -f $$log

# What `make demo` prints: Snakemake's progress and what went wrong (the rule, its log, the traceback), not every
# job's block (which lists each package module a rule's code reaches) nor the report's file list. Snakemake's
# --quiet rules would also hide the failed rule and its log, and empty its complete log of the jobs: this filters
# the console only, so .snakemake/log/ and the rules' logs/ keep everything. The filter ignores Ctrl-C and SIGTERM
# (it ends when Snakemake does): Snakemake's clean-up then still has somewhere to write and reaches the terminal.
CONSOLE := (trap '' INT TERM; exec awk '/^(local)?(rule|checkpoint) [A-Za-z0-9_]+:$$/ { job = 1; next } \
  job && /^    / { next } { job = 0 } \
  /^$$|^\[[A-Z][a-z][a-z] .*\]$$|^Finished jobid: |^Select jobs to execute|^Execute [0-9]+ jobs|^Adding .*B\)\.$$|^Loading script code for rule / { next } \
  { print; fflush() }')

demo: setup
	@echo "$(BIN)/snakemake --profile profiles/default (every job's details: .snakemake/log/ and logs/)"
	@set -o pipefail; $(BIN)/snakemake --profile profiles/default 2>&1 | $(CONSOLE)
	@set -o pipefail; $(BIN)/snakemake --profile profiles/default --report report.html 2>&1 | $(CONSOLE)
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
