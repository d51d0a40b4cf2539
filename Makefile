# zennav: `make demo` and `make test` install into .venv first if needed.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: install demo table1 test lint bench clean

install: $(STAMP)

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; assert sys.version_info >= (3, 11), "zennav needs Python >= 3.11"'
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip >/dev/null
	$(BIN)/pip install -e ".[dev,bench,viz]"
	touch $(STAMP)

# The full stack, one process per service over Zenoh, on the paper's fusion scenario.
demo: $(STAMP)
	$(BIN)/zennav up --headless --until-goal --out out/demo

# The paper's Table 1 and Figure 5 (the global planner alone).
table1: $(STAMP)
	$(BIN)/zennav experiment table1 --out out/table1

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/zennav bench astar

clean:
	rm -rf $(VENV) out .pytest_cache .mypy_cache .ruff_cache

# docker-compose.yml for real, to the goal (dockerd, a debootstrapped base, no registry):
# see scripts/compose_test.sh. Skips (exit 0, one line) where dockerd cannot start.
.PHONY: compose-test
compose-test: $(STAMP)
	PYTHON=$(CURDIR)/$(BIN)/python scripts/compose_test.sh
