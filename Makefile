PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo test lint bench clean

install: $(STAMP)

# Rebuilt only when the dependency files change, so repeated calls are no-ops.
$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	# torch first, pinned, so nothing resolves a multi-GB CUDA build.
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -c constraints.txt -e ".[dev]"
	touch $(STAMP)

demo: install
	$(BIN)/contactbench bench geometry

test: install
	$(BIN)/ruff check contactbench tests benchmarks
	$(BIN)/python -m pytest -q

bench: install
	$(BIN)/contactbench bench geometry --json benchmarks/results/geometry.json

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
