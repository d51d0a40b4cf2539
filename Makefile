# zennav: `make demo` and `make test` install into .venv first if needed.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
LOCK   := requirements.lock
LATEST := .venv-latest

.PHONY: install demo table1 test test-latest lint lock bench docs clean

install: $(STAMP)

# Exact versions with their hashes from the lock, so an install next month gets the same
# packages; then zennav itself (editable, no dependencies: the lock has them all).
$(STAMP): pyproject.toml $(LOCK)
	@$(PYTHON) -c 'import sys; assert sys.version_info >= (3, 11), "zennav needs Python >= 3.11"'
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --require-hashes --no-deps -r $(LOCK)
	$(BIN)/pip install --no-deps --no-build-isolation -e .
	touch $(STAMP)

# The full stack, one process per service over Zenoh, on the paper's fusion scenario.
demo: $(STAMP)
	$(BIN)/zennav up --headless --until-goal --out out/demo

# The paper's Table 1 and Figure 5 (the global planner alone).
table1: $(STAMP)
	$(BIN)/zennav experiment table1 --out out/table1

test: $(STAMP)
	$(MAKE) --no-print-directory checks BIN=$(BIN)

# The same checks on the newest release of every dependency (a venv of its own, no lock):
# an upstream change is seen here before a user meets it.
test-latest:
	rm -rf $(LATEST)
	$(PYTHON) -m venv $(LATEST)
	$(LATEST)/bin/pip install --upgrade pip
	$(LATEST)/bin/pip install --upgrade --upgrade-strategy eager -e ".[dev,bench,viz]"
	$(LATEST)/bin/pip freeze --exclude-editable
	$(MAKE) --no-print-directory checks BIN=$(LATEST)/bin

.PHONY: checks
checks:
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

# Resolve the newest versions that pyproject.toml allows into the lock, with every hash
# (setuptools too: the editable install builds without isolation, from the lock alone).
lock: $(STAMP)
	printf 'setuptools>=68\n' | $(BIN)/uv pip compile pyproject.toml - \
	    --extra dev --extra bench --extra viz --generate-hashes --upgrade \
	    --python-version 3.11 --python-platform x86_64-unknown-linux-gnu \
	    --no-header --quiet -o $(LOCK).new
	(printf '# Written by `make lock` (uv pip compile, hashes of every file); installed by\n'; \
	 printf '# `make install`. Edit pyproject.toml, then run `make lock`.\n'; \
	 cat $(LOCK).new) > $(LOCK)
	rm -f $(LOCK).new

bench: $(STAMP)
	$(BIN)/zennav bench astar

# docs/configuration.md from the config classes (a test fails when it differs from them).
docs: $(STAMP)
	$(BIN)/python -m zennav.docs_gen

clean:
	rm -rf $(VENV) $(LATEST) out .pytest_cache .mypy_cache .ruff_cache

# docker-compose.yml for real, to the goal (dockerd, a debootstrapped base, no registry), on
# one image: plain; plain with world_sim and then local_planner SIGKILLed mid-run (compose's
# restart policy brings them back); the secure profile, with the same kills. See
# scripts/compose_test.sh. Skips (exit 0, one line) where dockerd cannot start.
.PHONY: compose-test
compose-test: $(STAMP)
	PYTHON=$(CURDIR)/$(BIN)/python scripts/compose_test.sh plain plain+kill secure+kill
