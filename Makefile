# knitshell: `make run` and `make test` are the two commands of the quick start.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
# the service's runtime packages alone (make run), then the development tools beside them (make test, check)
RUN_STAMP := $(VENV)/.installed-run
STAMP := $(VENV)/.installed
# make run PORT=8100; the catalog and the local API key live in DATA_DIR (KNITSHELL_DATA_DIR)
PORT ?= 8000
DATA_DIR ?= $(CURDIR)/data

DAT_VENV := .venv-dat
DAT_STAMP := $(DAT_VENV)/.installed
# knitout-to-dat-python works only with these exact versions (service/export/datconvert.py): its own venv
DAT_PINS := knitout-to-dat-python==0.0.4 knitout-interpreter==0.1.2 virtual-knitting-machine==0.0.22 \
	knit-graphs==0.0.11 parglare==0.19.0

.PHONY: run test check lint bench bench-resolution clean dat-env chromium dashboard lapack

# a .venv without its interpreter (a half-copied checkout) is made again and reinstalled
$(PY):
	$(PYTHON) -m venv $(VENV)

# OpenSees (the structure tests' finite-element peer) loads Debian's BLAS and LAPACK
lapack:
	ldconfig -p | grep -q liblapack.so.3 || (DEBIAN_FRONTEND=noninteractive apt-get install -y -q libblas3 liblapack3 \
	  || (apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q libblas3 liblapack3))

$(RUN_STAMP): pyproject.toml $(PY)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e .
	touch $(RUN_STAMP)

$(STAMP): $(RUN_STAMP) | lapack
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

$(DAT_STAMP):
	test -x $(DAT_VENV)/bin/python || $(PYTHON) -m venv $(DAT_VENV)
	$(DAT_VENV)/bin/python -m pip install --quiet $(DAT_PINS)
	touch $(DAT_STAMP)

dat-env: $(DAT_STAMP)

# the dashboard's plotting libraries (ECharts, plotly.js partial bundles), pinned by the lock file
DASH_STAMP := service/dashboard/node_modules/.installed
$(DASH_STAMP): service/dashboard/package.json service/dashboard/package-lock.json
	command -v npm >/dev/null || (DEBIAN_FRONTEND=noninteractive apt-get install -y -q npm \
	  || (apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q npm))
	cd service/dashboard && npm ci --no-audit --no-fund --loglevel=error
	touch $(DASH_STAMP)

dashboard: $(DASH_STAMP)

# the dashboard tests drive Debian's chromium (Playwright downloads no browser here)
chromium:
	command -v chromium >/dev/null || (DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium \
	  || (apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium))

# the engine's compiled kernels, cached in a directory keyed by the engine's source (core/engine/jit.py): compiled once here (about 25 s), not
# in the first job a worker claims or the first test that solves
WARM_STAMP := $(VENV)/.warm
$(WARM_STAMP): $(RUN_STAMP) $(wildcard core/engine/*.py core/engine/*/*.py)
	$(VENV)/bin/knitshell warm
	touch $(WARM_STAMP)

$(VENV)/.bench: $(STAMP)
	$(PY) -m pip install --quiet -e '.[dev,bench]'
	touch $(VENV)/.bench

run: $(RUN_STAMP) $(WARM_STAMP) $(DAT_STAMP) $(DASH_STAMP)
	KNITSHELL_DATA_DIR=$${KNITSHELL_DATA_DIR:-$(DATA_DIR)} $(VENV)/bin/knitshell run --port $(PORT)

lint: $(STAMP)
	$(VENV)/bin/ruff check core service workers tests benchmarks
	$(VENV)/bin/mypy
	$(VENV)/bin/lint-imports

# the contributor's loop (under a minute with warm caches): lint, types, import contracts, the unit tests not
# marked slow (no server, no database server); make test runs the slow ones too
check: lint $(WARM_STAMP)
	$(PY) -m pytest -q -m "not slow" tests/unit

# everything: unit, integration (SQLite and PostgreSQL, real processes) and e2e (chromium, compose, DAT)
# every test: those not marked serial on every core (a test file to a process), then the serial ones alone (timing
# bounds, a CPU hog, fixed ports)
TEST_PROCESSES ?= $(shell nproc 2>/dev/null || echo 2)
test: lint $(WARM_STAMP) $(DAT_STAMP) $(DASH_STAMP) chromium
	$(PY) -m pytest -q -m "not serial" -n $(TEST_PROCESSES) --dist loadfile --durations=15
	$(PY) -m pytest -q -m serial --durations=10

bench: $(VENV)/.bench
	$(PY) -m benchmarks.formfind --sizes 1,10
	$(PY) -m benchmarks.generic
	$(PY) -m benchmarks.physics --n 0
	$(PY) -m benchmarks.footings
	$(PY) -m benchmarks.throughput --physical --n 2 --workers 2

# the membrane convergence study (about 40 minutes here): levels up to 28,000 nodes on three shells
bench-resolution: $(VENV)/.bench
	$(PY) -m benchmarks.resolution

clean:
	rm -rf $(VENV) $(DAT_VENV) service/dashboard/node_modules .pytest_cache .mypy_cache .ruff_cache .hypothesis \
	  .import_linter_cache
