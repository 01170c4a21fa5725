PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo test lint bench clean test-lerobot mutation

install: $(STAMP)
	@# Debian's bubblewrap (the verified-policy sandbox) and postgresql (the store's second
	@# test backend), where missing and apt can run; otherwise their tests skip, saying why.
	@missing=""; command -v bwrap >/dev/null 2>&1 || missing="bubblewrap"; \
	ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1 || missing="$$missing postgresql"; \
	if [ -n "$$missing" ]; then \
		if [ "$$(id -u)" -eq 0 ]; then sudo=""; else sudo="sudo -n"; fi; \
		{ $$sudo apt-get update -qq && $$sudo apt-get install -y -qq $$missing; } >/dev/null 2>&1 \
			|| echo "could not apt-get install$$missing (needs root or sudo); install it by hand"; \
	fi

# Rebuilt only when the dependency files change, so repeated calls are no-ops.
$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	# torch first, pinned, so nothing resolves a multi-GB CUDA build.
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -c constraints.txt -e ".[dev,train,server]"
	touch $(STAMP)

# The main job: score the open-loop baseline on Insert-v0 and print the scorecard.
demo: install
	OMP_NUM_THREADS=1 $(BIN)/contactbench eval --env contactbench/Insert-v0 --policy open-loop \
		--episodes 20 --out build/demo-results.json

test: install
	$(BIN)/ruff check contactbench tests benchmarks
	$(BIN)/python -m pytest -q

bench: install
	$(BIN)/contactbench bench geometry --json benchmarks/results/geometry.json

# LeRobot pins torch < 2.11, so it gets its own venv (under the ignored build/), without
# constraints.txt (which pins the main venv's torch); the test skips where lerobot is absent.
LEROBOT_VENV := build/venv-lerobot
test-lerobot:
	test -x $(LEROBOT_VENV)/bin/python || $(PY) -m venv $(LEROBOT_VENV)
	$(LEROBOT_VENV)/bin/pip install -q --upgrade pip
	$(LEROBOT_VENV)/bin/pip install -q "lerobot==0.4.4" pytest -e .
	OMP_NUM_THREADS=1 $(LEROBOT_VENV)/bin/python -m pytest -q -p no:cacheprovider \
		tests/datasets/test_lerobot.py

# Mutation testing with mutmut (not part of CI: hours for every module on 2 cores). Each
# module is mutated alone against its tests in a snapshot under build/mutation/; the
# survivors go to benchmarks/results/mutation.md. MODULES= picks modules (default: all
# of benchmarks/mutation_report.py's list, `$(BIN)/python benchmarks/mutation_report.py --list`).
MODULES ?=
MUTATION_JOBS ?= 2
mutation: install
	OMP_NUM_THREADS=1 $(BIN)/python benchmarks/mutation_report.py $(MODULES) \
		--max-children $(MUTATION_JOBS) --out benchmarks/results/mutation.md

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
