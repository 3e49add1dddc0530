# Two commands a new user needs: `make run` and `make test`. Each builds the venv it needs.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
# The stamp names the pyproject's hash, so a changed dependency list reinstalls.
STAMP  := $(VENV)/.installed-$(shell $(PYTHON) -c "import hashlib;print(hashlib.sha1(open('pyproject.toml','rb').read()).hexdigest()[:10])")
EXTRAS ?= env,solve,test,plot,train,ray,serve

.PHONY: run test lint format bench venv clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[$(EXTRAS)]'
	rm -f $(VENV)/.installed-*
	touch $@

venv: $(STAMP)

## The main job on embedded defaults: generate L-5, run the baselines and the learned policy on both systems, print the table.
run: $(STAMP)
	$(BIN)/olsf bench --instances L-5 --systems hai,exotec --policies r3,g3,csgh,bq-order,bq --seeds 1 --out runs/quickstart

## Lint and format check (ruff, configured in pyproject.toml).
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

## The whole test suite, after the lint.
test: lint
	$(BIN)/python -m pytest -n 2 -q

## The full baseline benchmark recorded in BENCHMARKS.md.
bench: $(STAMP)
	$(BIN)/olsf bench --instances L-1..L-15 --systems hai,exotec --policies r3,g3,csgh --seeds 5 --out runs/bench

## Reformat the code and apply ruff's safe fixes.
format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

clean:
	rm -rf $(VENV) runs .pytest_cache .hypothesis .ruff_cache
