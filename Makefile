# Every target brings .venv up to date with pyproject.toml first, so a fresh clone needs
# nothing but Python 3.11 on the PATH.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench fuzz soak clean system

# Debian packages the tests start for real: the PostgreSQL server of the store tests, the
# gRPC load balancer of the deployment test, the browser of the page tests. Installed when
# missing (as root, or through sudo); elsewhere the tests that need them skip and say why
# (in CI they fail: see test).
DEBIAN_PACKAGES := postgresql nginx chromium
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

$(STAMP): pyproject.toml setup.py robots/native/statecheck.cpp
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/cellseq demo

# ruff, the layer contracts of pyproject.toml's [tool.importlinter], and mypy over robots/
# and sequencing/ ([tool.mypy]).
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports
	$(BIN)/mypy robots sequencing

# The suite on every core (pytest-xdist), a test file (or the files that share a server,
# tests/conftest.py's SHARED) to a worker so that the servers and stores its fixtures start
# are started once, the longest first (LONGEST_FIRST there); TEST_WORKERS=0 runs it in one
# process.
TEST_WORKERS ?= auto

# In CI ($CI set) a test whose system package is missing fails instead of skipping
# (tests/systempkgs.py): the system target above has installed them. Bytecode is written
# even where $PYTHONDONTWRITEBYTECODE is set: without it each worker rewrote the asserts of
# every test module (2 CPU s at load 12) and every process, the CLI's and servers' ones too,
# compiled again each module edited since its bytecode was last written.
test: lint system
	PYTHONDONTWRITEBYTECODE= CELLSEQ_REQUIRE_SYSTEM=$(if $(CI),1,0) \
		$(BIN)/pytest -n $(TEST_WORKERS) --dist loadgroup --no-loadscope-reorder

system:
	@missing=$$(for p in $(DEBIAN_PACKAGES); do \
		dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q 'ok installed' || echo $$p; \
	done); \
	if [ -z "$$missing" ]; then exit 0; fi; \
	if ! command -v apt-get >/dev/null; then \
		echo "not a Debian system: install $$missing yourself (tests that need them skip)"; exit 0; fi; \
	echo "installing Debian packages: $$missing"; \
	$(SUDO) apt-get update -qq && \
	DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq --no-install-recommends $$missing

# The long fuzz run (docs/benchmarks/fuzz.md): FUZZ_CASES fresh cases per file parser, 5 % of
# that per RPC; the default test run has a derandomized few of each.
FUZZ_CASES ?= 10000
fuzz: $(STAMP)
	CELLSEQ_FUZZ_CASES=$(FUZZ_CASES) $(BIN)/pytest tests/fuzz -p no:cacheprovider -q \
		--hypothesis-show-statistics --durations=0

# The soak test for its full minute (tests/grpc/test_grpc_soak.py); the default test run
# gives it 15 s, every client making every kind of call.
SOAK_SECONDS ?= 60
soak: $(STAMP)
	CELLSEQ_SOAK_SECONDS=$(SOAK_SECONDS) $(BIN)/pytest tests/grpc/test_grpc_soak.py -m soak \
		-p no:cacheprovider -q --durations=0

# Every section of docs/benchmarks/ measured again with the command it records.
bench: $(STAMP)
	$(BIN)/python tests/bench/run.py

clean:
	rm -rf $(VENV) .pytest_cache
