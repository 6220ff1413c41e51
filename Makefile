# rhex_flip: the four commands users and scripts rely on.
#   make trial   set up, then run a simulated flip trial (recorded)
#   make test    set up, then run the whole test suite
#   make setup   build everything (idempotent)
#   source scripts/env.sh   enter the built environment
SHELL := /bin/bash
.DEFAULT_GOAL := help
ENV := source scripts/env.sh &&

.PHONY: help setup test trial bench clean

help:
	@sed -n '2,6p' Makefile | sed 's/^# *//'

setup:
	@bash scripts/setup.sh

test: setup
	@$(ENV) python -m pytest test $(PYTEST_ARGS)

trial: setup
	@$(ENV) install/rhex_flip/lib/rhex_flip/flip_trial $(TRIAL_ARGS)

bench: setup
	@$(ENV) $(BENCH_CMD)

clean:
	rm -rf build install log .venv .pytest_cache
