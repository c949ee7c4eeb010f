# One entry point for people, AlgoKit (.algokit.toml) and CI (.ci/run).
# Every target creates the virtual environment first, with a Python >= 3.12 it finds itself.

VENV      := .venv
PY        := $(VENV)/bin/python
STAMP     := $(VENV)/.installed
# The AlgoKit CLI lives in a venv of its own: it pins click==8.1.8, the dev tools need click>=8.4.
ALGOKIT_VENV  := .venv-algokit
ALGOKIT_STAMP := $(ALGOKIT_VENV)/.installed
PYTEST_ARGS ?=
# Two pytest-xdist workers: the machine has two cores. UI tests share one sandbox market, so they
# stay on one worker (xdist_group, with --dist loadgroup from pyproject's addopts).
PYTEST_WORKERS ?= 2
LOCALNET_TOKEN := aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa

.DEFAULT_GOAL := help

.PHONY: help install algokit system-deps build lint format test test-fast test-localnet mutation demo deploy devnet-start devnet-stop sim experiment experiment-fullstack ui analyze bench lock clean

help:  ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk 'BEGIN{FS=":.*## "}{printf "  make %-20s %s\n", $$1, $$2}'

# pip byte-compiles what it installs: with PYTHONDONTWRITEBYTECODE set (as on these machines)
# nothing else would, and every process would compile its imports again (puyapy's start: 3 s -> 7 s).
$(STAMP): pyproject.toml requirements.lock scripts/find-python.sh
	@python=$$(scripts/find-python.sh) || exit 1; \
	if [ ! -x $(PY) ]; then echo "creating $(VENV) with $$python"; "$$python" -m venv $(VENV) || exit 1; fi
	$(PY) -m pip install --quiet --disable-pip-version-check --require-hashes -r requirements.lock
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	@touch $@

install: $(STAMP)  ## create .venv and install the locked dependencies

$(ALGOKIT_STAMP): scripts/algokit/requirements.lock scripts/find-python.sh
	@python=$$(scripts/find-python.sh) || exit 1; \
	if [ ! -x $(ALGOKIT_VENV)/bin/python ]; then "$$python" -m venv $(ALGOKIT_VENV) || exit 1; fi
	$(ALGOKIT_VENV)/bin/python -m pip install --quiet --disable-pip-version-check --require-hashes -r scripts/algokit/requirements.lock
	@touch $@

algokit: $(ALGOKIT_STAMP)  ## install the AlgoKit CLI (locked) into .venv-algokit: .venv-algokit/bin/algokit

build: $(STAMP)  ## compile every contract (puyapy, AVM 10) into contracts/artifacts/ with typed clients
	$(PY) -m contracts.build

lint: $(STAMP)  ## ruff check and format check
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: $(STAMP)  ## apply ruff's fixes and formatting
	$(VENV)/bin/ruff check --fix .
	$(VENV)/bin/ruff format .

system-deps:  ## the Debian packages the tests cross-check against (ipfs-cid, chromium)
	@scripts/system-deps.sh

# The committed artifacts are checked against a fresh build once, by tests/test_build.py.
# The two venvs and the Debian packages are independent: they install side by side (-j3).
# Two runs: the dashboard sandbox (its devnet, block clock and robots) is a session fixture, up only
# while the second runs; one run of everything kept it busy through the whole suite.
test:  ## install, lint, run every test (stale contract artifacts fail tests/test_build.py); the slowest are listed
	@$(MAKE) --no-print-directory -j3 $(STAMP) $(ALGOKIT_STAMP) system-deps
	@$(MAKE) --no-print-directory lint
	$(PY) -m pytest -n $(PYTEST_WORKERS) --durations=15 --ignore=tests/ui --ignore=tests/agents --ignore=tests/contracts/test_market_tealer.py $(PYTEST_ARGS)
	@echo "the UI and agent tests, in a random order (pytest-randomly prints its seed; replay an order with PYTEST_ARGS=--randomly-seed=N):"
	$(PY) -m pytest -n $(PYTEST_WORKERS) --durations=15 -p randomly tests/ui tests/agents $(PYTEST_ARGS)

test-fast: $(STAMP)  ## the tests that need no chain
	$(PY) -m pytest -n $(PYTEST_WORKERS) -m "not devnet" $(PYTEST_ARGS)

test-localnet: $(STAMP)  ## the on-chain tests against AlgoKit LocalNet (run `algokit localnet start` first)
	ALGOD_SERVER=http://localhost ALGOD_PORT=4001 ALGOD_TOKEN=$(LOCALNET_TOKEN) \
	INDEXER_SERVER=http://localhost INDEXER_PORT=8980 INDEXER_TOKEN=$(LOCALNET_TOKEN) \
	KMD_PORT=4002 $(PY) -m pytest -n $(PYTEST_WORKERS) -m devnet $(PYTEST_ARGS)

mutation: $(STAMP)  ## mutation testing of the pure rules (mutmut): score per module, every survivor killed or explained
	$(PY) scripts/mutation.py $(MUTATION_ARGS)

DEMO_ARGS ?=
demo: $(STAMP)  ## the main job: the end-to-end demo on the embedded devnet (DEMO_ARGS=--keep-running leaves the market live)
	$(PY) -m fleet.demo $(DEMO_ARGS)

# The artifacts are rebuilt only when a contract's source is newer (deploy twice: one build).
ARTIFACTS := contracts/artifacts/mapping_market/MappingMarket.arc56.json
$(ARTIFACTS): $(wildcard contracts/*/*.py) contracts/build.py | $(STAMP)
	$(PY) -m contracts.build

deploy: $(ARTIFACTS) | $(STAMP)  ## deploy the market idempotently to the network the environment names (devnet by default)
	$(PY) -m deploy

devnet-start: $(STAMP)  ## start the embedded devnet in the background (LocalNet ports 4001/4002/8980)
	$(PY) -m devnet start

devnet-stop: $(STAMP)  ## stop the embedded devnet
	$(PY) -m devnet stop

sim: $(STAMP)  ## map the paper's 7 hexagons with 2 simulated robots into out/sim (no chain)
	$(PY) -m sim.run --out out/sim

experiment: $(STAMP)  ## the paper's experiment off chain, then the sweeps, into out/experiments/ (about 25 min on 2 cores)
	$(PY) -m experiments.paper
	$(PY) -m experiments.sweep

experiment-fullstack: $(STAMP)  ## the paper's protocol on the real market (devnet, robot processes) into out/experiments/fullstack/ (about 25 min)
	$(PY) -m experiments.paper --scenario sim/scenarios/paper_grid.toml --workers 1 --draws 2 \
		--methods random,auction_sequential,auction_sequential_append,auction_all_at_once_award_order,optimal,auction_fullstack,auction_fullstack_parallel,auction_fullstack_hold \
		--out out/experiments/fullstack

ui: $(STAMP)  ## the orderer's web dashboard on a private live market (http://127.0.0.1:8000)
	$(PY) -m ui --sandbox out/ui/sandbox $(UI_ARGS)

# Tealer walks every path of the 6.8 KB approval program: minutes, so not part of `make test`.
analyze: $(STAMP)  ## Tealer static analysis of the compiled TEAL against the committed baseline (slow)
	$(PY) -m pytest -p no:randomly tests/contracts/test_market_tealer.py

bench: $(STAMP)  ## every benchmark script (figures printed, nothing asserted)
	$(PY) benchmarks/devnet_bench.py
	$(PY) benchmarks/grid_bench.py
	$(PY) benchmarks/sim_bench.py
	$(PY) benchmarks/market_costs.py
	$(PY) benchmarks/ipfs_bench.py
	$(PY) benchmarks/box_bench.py
	$(PY) benchmarks/pricing_bench.py
	$(PY) benchmarks/market_scale.py
	$(PY) benchmarks/dispute_costs.py
	$(PY) benchmarks/company_host.py
	$(PY) benchmarks/history_requests.py
	$(PY) benchmarks/mainnet_model.py

lock:  ## re-resolve requirements.lock from pyproject.toml (needs network to PyPI)
	@python=$$(scripts/find-python.sh) || exit 1; scripts/lock.sh "$$python"

clean:  ## remove the venv, caches and outputs (keeps committed artifacts)
	rm -rf $(VENV) $(ALGOKIT_VENV) .pytest_cache .ruff_cache out .devnet build *.egg-info
