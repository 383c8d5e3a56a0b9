# resilient-dsc: two commands on a fresh machine: `make run` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
OUT    ?= out
PYTEST_ARGS ?= -m "not slow" -n 2

.PHONY: run test test-all lint format bench clean docs

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

# one install of the package with every extra the tests and benchmarks use: by uv (its
# parallel downloads take ~20 s where pip takes ~130 s on a new machine), by pip when uv
# cannot be had. Both compile the bytecode at install: where PYTHONDONTWRITEBYTECODE is set
# (as on CI machines) Python never writes it, and every process (a CLI call, a test worker, a
# Dask worker) would compile NumPy, SciPy and Numba from source again: ~4 s each.
EXTRAS := test,fast,sweep,control,tune,docs
$(VENV)/.installed: pyproject.toml | $(BIN)/python
	( $(BIN)/python -m pip install -q uv && \
	  $(BIN)/uv pip install -q --compile-bytecode --python $(BIN)/python -e ".[$(EXTRAS)]" ) || \
	$(BIN)/python -m pip install -q -e ".[$(EXTRAS)]"
	touch $@

# the package's own bytecode (an editable install: its sources change), refreshed per command
PYC := $(BIN)/python -m compileall -q src

run: $(VENV)/.installed  ## reproduce the paper into out/
	@$(PYC)
	$(BIN)/resilient-dsc reproduce --out $(OUT)

test: $(VENV)/.installed docs/node_modules/.installed  ## the test suite (slow tests deselected), both cores
	@$(PYC)
	$(BIN)/python -m pytest -q $(PYTEST_ARGS)

test-all: $(VENV)/.installed docs/node_modules/.installed
	@$(PYC)
	$(BIN)/python -m pytest -q -m "" -n 2

lint: $(VENV)/.installed
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks

format: $(VENV)/.installed
	$(BIN)/ruff format src tests benchmarks
	$(BIN)/ruff check --fix src tests benchmarks

bench: $(VENV)/.installed
	$(BIN)/resilient-dsc bench

# KaTeX (typesets the equations when the site is built; its CSS and fonts ship with the site),
# pinned by docs/package-lock.json. Errors only: commander, the CLI of KaTeX that the build does
# not use, declares a newer Node.js than katex.min.js needs.
NPM ?= npm
docs/node_modules/.installed: docs/package.json docs/package-lock.json
	$(NPM) ci --prefix docs --loglevel=error --no-audit --no-fund
	touch $@

docs: $(VENV)/.installed docs/node_modules/.installed  ## the site into docs/_build/html (warnings are errors)
	$(BIN)/sphinx-build -W --keep-going -b html docs docs/_build/html

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache .ruff_cache docs/node_modules docs/_build
