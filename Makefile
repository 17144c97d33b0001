# The two commands: `make run` (default job) and `make test` (whole suite).
# Each creates .venv and installs .[dev] when missing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test docs gallery lint bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/gearpi paper --quick -o out/
	@echo "report: out/report.html (figures out/figNN_*.png, results cached in out/results/)"

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/lint-imports
	$(BIN)/python -m pytest

docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict
	@echo "site: site/index.html"

gallery: $(STAMP)
	for f in examples/gallery/*.py; do $(BIN)/python $$f || exit 1; done

bench: $(STAMP)
	$(BIN)/python -m pytest -n 0 -m slow benchmarks tests

clean:
	rm -rf $(VENV) out build site *.egg-info
