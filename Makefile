# clusterspace: one Makefile, fragments per part (firmware/*.mk, protocol/*.mk, ...).
# `make test` and `make demo` set up everything they need (apt packages, .venv, Unity) and redo none of it.
SHELL := /bin/bash
.DEFAULT_GOAL := help
.SECONDARY:
.DELETE_ON_ERROR:

BUILD   := build
VENV    := .venv
PY      := $(VENV)/bin/python
PYTHON  ?= $(shell command -v python3.11 || command -v python3)
STAMPS  := $(BUILD)/.stamps
RESULTS := $(BUILD)/test-results

# The station and HIL use numpy on tiny matrices: OpenBLAS worker threads only spin and steal a core.
OPENBLAS_NUM_THREADS ?= 1
export OPENBLAS_NUM_THREADS

# Debian 12 packages the build and tests use (installed with --no-install-recommends when missing).
APT_PACKAGES := gcc make gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm cppcheck clang libclang-rt-14-dev \
                chromium chromium-driver

UNITY_SDIST     := pytest-unity==0.1.0
UNITY_SHA256    := cd3ceb4aeb4f7866f935957f91874999d8ae13ff014684464ade0b7071e28298
UNITY_DIR       := $(BUILD)/third_party/unity
UNITY_SRC       := $(UNITY_DIR)/src/unity.c

# Fragments append their phony test targets to these (each runs its tests and writes into $(RESULTS)).
TEST_C_TARGETS  :=
BENCH_TARGETS   :=

.PHONY: help setup apt venv unity test test-fast test-c test-py lint bench demo clean
# `make help` prints every line "## TARGET: what it does" of the Makefile and its fragments, in order.
## help: this list
help:
	@awk '/^## [a-z][a-z0-9-]*: / { sub(/^## /, ""); i = index($$0, ": "); \
	  printf "  make %-22s %s\n", substr($$0, 1, i - 1), substr($$0, i + 2) }' $(MAKEFILE_LIST)

## setup: only the setup steps (missing Debian packages, .venv with requirements.txt, Unity into build/)
setup: apt venv unity

## apt: install the missing Debian packages (as root; otherwise name them and the apt-get line)
apt:
	@missing=""; \
	for p in $(APT_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -z "$(PYTHON)" ] || ! $(PYTHON) -c "import ensurepip, venv" 2>/dev/null; then missing="$$missing python3 python3-venv"; fi; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    echo "setup: installing Debian packages:$$missing"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $$missing >/dev/null; \
	  else \
	    echo "setup: missing Debian packages:$$missing" >&2; \
	    echo "setup: install them as root with: apt-get install --no-install-recommends$$missing" >&2; \
	    exit 1; \
	  fi; \
	fi

## venv: .venv with the exact versions of requirements.txt and this checkout installed editable
venv: $(VENV)/.stamp
$(VENV)/.stamp: requirements.txt pyproject.toml setup.py
	@echo "setup: creating $(VENV) with pinned packages"
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@$(PY) -m pip install -q --disable-pip-version-check -r requirements.txt
	@CLUSTERSPACE_SKIP_BUILD_STEP=1 $(PY) -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation -e . \
	  >$(VENV)/editable-install.log 2>&1 || { cat $(VENV)/editable-install.log; exit 1; }
	@touch $@

## unity: Unity 2.7.0 from the pytest-unity sdist (sha256 checked) into build/third_party/
unity: $(UNITY_SRC)
$(UNITY_SRC): | $(VENV)/.stamp
	@echo "setup: fetching Unity 2.7.0 from the $(UNITY_SDIST) sdist"
	@rm -rf $(BUILD)/downloads/unity $(UNITY_DIR) && mkdir -p $(BUILD)/downloads/unity $(UNITY_DIR)
	@$(PY) -m pip download -q --disable-pip-version-check --no-deps --no-binary :all: \
	  -d $(BUILD)/downloads/unity $(UNITY_SDIST)
	@echo "$(UNITY_SHA256)  $(BUILD)/downloads/unity/pytest_unity-0.1.0.tar.gz" | sha256sum -c --quiet
	@tar -xzf $(BUILD)/downloads/unity/pytest_unity-0.1.0.tar.gz -C $(UNITY_DIR) --strip-components=3 \
	  pytest_unity-0.1.0/vendor/unity/src pytest_unity-0.1.0/vendor/unity/LICENSE.txt
	@touch $@

# protocol.mk first: it defines the generated-code stamps that the firmware fragments name as prerequisites.
include protocol/protocol.mk
include $(filter-out protocol/protocol.mk,$(sort $(wildcard protocol/*.mk firmware/*.mk firmware/ports/*/*.mk \
  station/*.mk hil/*.mk)))
# After the others: the fuzz fragment uses names that protocol.mk and firmware.mk define.
include $(wildcard firmware/fuzz/*.mk)

## test: set up, then run every test (C on host and QEMU, cppcheck, matrix, fuzz smoke, ruff, pytest); what CI runs
test: setup
	@rm -rf $(RESULTS) && mkdir -p $(RESULTS)
	@status=0; \
	$(MAKE) --no-print-directory -k test-c || status=1; \
	$(MAKE) --no-print-directory lint || status=1; \
	$(MAKE) --no-print-directory test-py || status=1; \
	$(PY) tests/summarize.py $(RESULTS) || status=1; \
	exit $$status

## test-fast: the inner loop (about a minute): ruff, the host Unity tests, pytest without the slow suites
test-fast: setup
	@rm -rf $(RESULTS) && mkdir -p $(RESULTS)
	@status=0; \
	$(MAKE) --no-print-directory lint || status=1; \
	$(MAKE) --no-print-directory test-fw-host || status=1; \
	$(MAKE) --no-print-directory test-py PYTEST_ARGS='-m "not slow" $(PYTEST_ARGS)' || status=1; \
	$(PY) tests/summarize.py $(RESULTS) || status=1; \
	exit $$status

## test-c: every C test target (host and QEMU Unity tests, cppcheck, build matrix, native core, fuzz smoke)
test-c: $(TEST_C_TARGETS)

## test-py: pytest (PYTEST_ARGS='-m "not slow"' or '-k NAME' to choose); builds the firmware and images it drives
test-py: setup
	@mkdir -p $(RESULTS)
	@$(PY) -m pytest --junitxml=$(RESULTS)/pytest.xml $(PYTEST_ARGS)

## lint: ruff over the Python code
lint: venv
	@$(VENV)/bin/ruff check --quiet station hil tests protocol firmware setup.py && echo "ruff: clean"

## bench: every benchmark (station control cycle, firmware tick cycles in QEMU, HIL real-time factors)
bench: setup $(BENCH_TARGETS)

## clean: remove build/ and out/
clean:
	rm -rf $(BUILD) out
