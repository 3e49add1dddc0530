# Two commands a new user needs: `make run` and `make test`. Each builds the venv it needs.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
# The deps stamp names the pyproject's hash, so a changed dependency list reinstalls.
DEPS   := $(VENV)/.installed-$(shell $(PYTHON) -c "import hashlib;print(hashlib.sha1(open('pyproject.toml','rb').read()).hexdigest()[:10])")
# The install is editable in setuptools' strict mode: build/__editable__.*/olsf/ is a tree of
# links to the sources, on sys.path by a plain .pth entry, which type checkers and editors
# follow (the default mode's import hook they cannot). Edits show at once; a new or removed
# module needs its link: this stamp names the hash of the package folders' file list, so any
# target that needs the venv relinks first (a few seconds, no dependency is touched).
PACKAGE_DIRS := $(shell $(PYTHON) -c "import tomllib;print(' '.join(tomllib.load(open('pyproject.toml','rb'))['tool']['setuptools']['package-dir'].values()))")
STAMP  := $(VENV)/.linked-$(shell $(PYTHON) -c "import hashlib,pathlib,sys;print(hashlib.sha1(' '.join(sorted(str(p) for d in sys.argv[1:] for p in pathlib.Path(d).rglob('*.py*') if p.suffix in ('.py','.pyi'))).encode()).hexdigest()[:10])" $(PACKAGE_DIRS))
# mypy checks every package that holds code (the model store holds data only)
TYPED  := $(shell $(PYTHON) -c "import tomllib,pathlib;d=tomllib.load(open('pyproject.toml','rb'))['tool']['setuptools']['package-dir'];print(' '.join('-p '+p for p,f in d.items() if any(pathlib.Path(f).rglob('*.py'))))")
EXTRAS ?= env,solve,test,plot,train,ray,serve
EDITABLE := --config-settings editable_mode=strict

.PHONY: run test test-fast lint typecheck contracts api-docs format bench venv clean
NODE_OK := $(shell node -e 'const [a,b]=process.versions.node.split(".").map(Number);process.exit(a>20||(a==20&&b>=19)?0:1)' 2>/dev/null && command -v npm >/dev/null && echo yes)

$(DEPS): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt $(EDITABLE) -e '.[$(EXTRAS)]'
	rm -f $(VENV)/.installed-*
	touch $@

$(STAMP): $(DEPS)
	$(BIN)/python -m pip install --quiet --no-deps $(EDITABLE) -e .
	rm -f $(VENV)/.linked-*
	touch $@

venv: $(STAMP)

## The main job on embedded defaults: generate L-5, run the baselines and the learned policy on both systems, print the table.
run: $(STAMP)
	$(BIN)/olsf bench --instances L-5 --systems hai,exotec --policies r3,g3,csgh,bq-order,bq --seeds 1 --out runs/quickstart

## Lint and format check (ruff, configured in pyproject.toml).
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

## Type check (mypy, configured in pyproject.toml) of every package, as installed.
typecheck: $(STAMP)
	$(BIN)/mypy $(TYPED)

## The published contracts checked as API teams check them: Redocly on openapi.json, buf lint
## and buf breaking (against the committed v1 baseline) on proto/. The tools are pinned in
## contracts/package.json; without node >= 20.19 and npm the check says it was skipped.
contracts: $(STAMP)
ifeq ($(NODE_OK),yes)
	@[ -x contracts/node_modules/.bin/buf ] || npm ci --prefix contracts --no-audit --no-fund --loglevel=error
	@mkdir -p build && $(BIN)/python -m olsf.service.contract > build/openapi.json
	contracts/node_modules/.bin/redocly lint build/openapi.json --config contracts/redocly.yaml --format=stylish
	cd proto && ../contracts/node_modules/.bin/buf lint && ../contracts/node_modules/.bin/buf breaking --against baseline/olsf-v1.binpb
else
	@echo "contracts: SKIPPED, Redocly and buf need node >= 20.19 and npm (apt-get install nodejs npm, or nodesource)"
endif

## The REST API reference as one HTML page, from the published schema (Redocly): build/api.html.
api-docs: $(STAMP)
ifeq ($(NODE_OK),yes)
	@[ -x contracts/node_modules/.bin/redocly ] || npm ci --prefix contracts --no-audit --no-fund --loglevel=error
	@mkdir -p build && $(BIN)/python -m olsf.service.contract > build/openapi.json
	contracts/node_modules/.bin/redocly build-docs build/openapi.json -o build/api.html
else
	@echo "api-docs: needs node >= 20.19 and npm"
endif

## The whole test suite, after the lint, the type and the contract checks.
test: lint typecheck contracts
	$(BIN)/python -m pytest -n 2 -q

## The inner loop: the suite without the tests marked slow (servers, wheels, Ray, whole-shift sweeps); no lint, no contracts.
test-fast: $(STAMP)
	$(BIN)/python -m pytest -n 2 -q -m "not slow"

## The full baseline benchmark of issue 2 (docs/results/history.md); today's figures: BENCHMARKS.md.
bench: $(STAMP)
	$(BIN)/olsf bench --instances L-1..L-15 --systems hai,exotec --policies r3,g3,csgh --seeds 5 --out runs/bench

## Reformat the code and apply ruff's safe fixes.
format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

clean:
	rm -rf $(VENV) runs .pytest_cache .hypothesis .ruff_cache
