# genexplore — the two commands a newcomer needs are `make demo` and `make test`.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
# Two installs into the one venv: `make demo` needs only genexplore's own dependencies (no
# extra; tests/cli/test_demo_cli.py runs the demo with every other package hidden), while setup,
# test, lint and bench need the `dev` extra (test tools plus ray, onnx, openvino, transformers,
# playwright...: about 117 packages and 3 GB against 74 and 1.8 GB).  Each has its own stamp;
# the dev install also satisfies the demo, so it touches both.
STAMP := $(VENV)/.installed-stamp
DEMO_STAMP := $(VENV)/.demo-stamp
OUT ?= out

.PHONY: setup demo test test-fast lint bench reproduce clean mutate

define new_venv
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "error: $(PYTHON) not found (set PYTHON=...)"; exit 1; }
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
endef

$(STAMP): pyproject.toml
	$(new_venv)
	$(PY) -m pip install -q -e ".[dev]"
	touch $(DEMO_STAMP) $(STAMP)

$(DEMO_STAMP): pyproject.toml
	$(new_venv)
	$(PY) -m pip install -q -e .
	touch $(DEMO_STAMP)

setup: $(STAMP)

demo: $(DEMO_STAMP)
	$(VENV)/bin/genexplore demo --out $(OUT)/demo

# A crash of the test process itself (a signal, exit status > 128; not a failed test) has been
# seen in about one run in ten, from a native thread at a random test: the suite then runs once
# more, saying so, with the fault handler's traceback kept in the log.  Failed tests fail at once.
test: $(STAMP)
	@PYTHONFAULTHANDLER=1 $(PY) -m pytest -q || { rc=$$?; \
	  if [ $$rc -gt 128 ]; then \
	    echo "pytest died of signal $$((rc - 128)) (a crash, not a failed test); running the suite once more"; \
	    PYTHONFAULTHANDLER=1 $(PY) -m pytest -q; \
	  else exit $$rc; fi; }

# style and structure: ruff (pyflakes, pycodestyle, import order) and the layering contract
lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks examples
	$(VENV)/bin/lint-imports

test-fast: $(STAMP)
	$(PY) -m pytest -q -m "not slow"

# every benchmark: a table with each target and whether it is met, and a JSON file of the rows
# (date, git commit, machine) in benchmarks/results/, then each row beside the newest earlier
# results file there that has it (old, new, ratio, worse/better), so a slowdown shows the day
# it lands; BENCH_ARGS="mission --compare OLD.json" runs a part and compares with that file,
# BENCH_ARGS="--profile mission --setting prior" profiles one trial, BENCH_ARGS=limits the
# limit table of docs/speed.md (benchmarks/limits.py)
BENCH_ARGS ?=
bench: $(STAMP)
	OMP_NUM_THREADS=1 $(PY) benchmarks/run.py --compare-last $(BENCH_ARGS)

# Mutation testing of the core modules with the fast tests that cover them (which ones:
# [tool.mutmut] in pyproject.toml); not part of `make test` or CI: a full run takes a while on
# two cores.  MUTATE_ARGS picks mutants by name pattern, e.g.
# MUTATE_ARGS='genexplore.uncertainty.scores.*'; survivors are listed at the end
# (`$(VENV)/bin/mutmut show NAME` shows one).
MUTATE_ARGS ?=
mutate: $(STAMP)
	OMP_NUM_THREADS=1 $(VENV)/bin/mutmut run $(MUTATE_ARGS)
	$(VENV)/bin/mutmut results

# The paper's experiment on 20 towns: the paper's three reward settings (its generative entropy
# literally, as generative-paper), this project's generative setting and the field's baselines
# (nearest and coordinated frontier), with the default predictor (resumable: rerun the same
# command after a kill). Results land in $(OUT)/reproduce.
reproduce: $(STAMP)
	$(VENV)/bin/genexplore experiment \
		--rewards constant,visible,generative-paper,generative,nearest-frontier,coordinated-frontier \
		--trials 20 --predictor default --workers 2 --out $(OUT)/reproduce

clean:
	rm -rf $(OUT) .pytest_cache
