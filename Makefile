# Two entry points from a fresh clone: `make demo` and `make test`. Both create .venv when absent.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# The CPU build of torch must be installed before anything that depends on torch, or pip
# resolves a multi-GB CUDA build. Override on machines with other wheels: make TORCH_SPEC=torch
TORCH_SPEC ?= torch==2.13.0
DEMO_OUT ?= demo_out
PYTEST_WORKERS ?= 2

.PHONY: install test lint format demo bench golden clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q "$(TORCH_SPEC)"
	$(PY) -m pip install -q -e ".[dev,viz,hpc]"
	@touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q -n $(PYTEST_WORKERS) --dist loadfile --durations=15 tests

lint: $(STAMP)
	$(VENV)/bin/ruff check dogm_pipeline predictor cli data_schemas tests
	$(VENV)/bin/ruff format --check dogm_pipeline predictor cli data_schemas tests
	$(VENV)/bin/mypy

format: $(STAMP)
	$(VENV)/bin/ruff format dogm_pipeline predictor cli data_schemas tests
	$(VENV)/bin/ruff check --fix dogm_pipeline predictor cli data_schemas tests

# the schema's golden file changes only here, on purpose (review its diff)
golden: $(STAMP)
	$(PY) -m tests.data_schemas.write_golden

demo: $(STAMP)
	$(VENV)/bin/dogm demo --out $(DEMO_OUT)

bench: $(STAMP)
	$(VENV)/bin/dogm bench filter
	$(VENV)/bin/dogm bench loader
	$(VENV)/bin/dogm bench train

clean:
	rm -rf $(VENV) $(DEMO_OUT) .pytest_cache .mypy_cache .ruff_cache
