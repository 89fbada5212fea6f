# ubot: `make demo`, `make test` (and `make test-fast`, `make demo-twin`). All first install what is
# missing: Debian packages (apt-get, as root or through sudo), a .venv at the repo root,
# and the ubot package with its compiled C++ core.

SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
JOBS ?= 2

APT_PKGS := build-essential cmake libeigen3-dev nlohmann-json3-dev libgtest-dev googletest \
            gcc-avr avr-libc arduino-core-avr simavr libsimavr-dev clang libclang-rt-14-dev
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

# One BLAS/OpenMP thread per process: on a small machine shared with other jobs,
# oversubscribed BLAS threads make numpy and scikit-learn up to 10x slower.
export OMP_NUM_THREADS ?= 1
export OPENBLAS_NUM_THREADS ?= 1
export MKL_NUM_THREADS ?= 1

PY_SOURCES := $(shell find python cpp_core -type f \( -name '*.py' -o -name '*.pyi' -o -name '*.cpp' -o -name '*.hpp' -o -name 'CMakeLists.txt' \) 2>/dev/null)

# demo-twin: the same experiment through the whole chain (firmware in simavr, ~10 min)
.PHONY: all setup deps demo demo-twin test test-fast test-python test-cpp test-cpp-asan bench clean
all: setup

deps: .stamp-apt
.stamp-apt: Makefile
	@missing=$$(for p in $(APT_PKGS); do dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q 'install ok installed' || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages: $$missing"; \
	  $(SUDO) apt-get update -qq && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq $$missing >/dev/null; \
	fi
	@touch $@

$(VENV)/bin/activate:
	$(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip

.stamp-venv: $(VENV)/bin/activate pyproject.toml
	$(PIP) install -q "scikit-build-core>=0.10" "pybind11>=2.12" cmake ninja pytest
	@touch $@

.stamp-install: .stamp-apt .stamp-venv $(PY_SOURCES) pyproject.toml CMakeLists.txt
	$(PIP) install -q --no-build-isolation -C cmake.define.UBOT_NATIVE=ON ".[test]"
	@touch $@

setup: .stamp-install

demo: setup
	$(VENV)/bin/ubot demo

demo-twin: setup firmware-build
	$(VENV)/bin/ubot demo --twin

test: setup test-python test-cpp test-cpp-asan firmware-test

# For development (under 3 minutes here): the Python tests not marked slow, no firmware
# build, no sanitised C++ build. `make test` stays the full gate.
test-fast: setup
	$(PY) -m pytest -q -m "not slow" tests/python tests/vision

# Every Python suite but the two that other targets run (the core parity suite runs from
# ctest, the firmware suite from firmware-test, which first builds the firmware).
# `pytest tests` runs them all at once.
test-python: setup
	$(PY) -m pytest -q tests --ignore=tests/firmware --ignore=tests/python/test_core_parity.py

CMAKE := $(VENV)/bin/cmake
CMAKE_GEN := -G Ninja -DCMAKE_MAKE_PROGRAM=$(abspath $(VENV)/bin/ninja)

test-cpp: setup
	$(CMAKE) -S . -B build/ctest $(CMAKE_GEN) -DBUILD_TESTING=ON -DUBOT_PYTHON=$(abspath $(PY)) >/dev/null
	$(CMAKE) --build build/ctest -j $(JOBS)
	cd build/ctest && ../../$(VENV)/bin/ctest --output-on-failure -j $(JOBS)

test-cpp-asan: setup
	$(CMAKE) -S . -B build/ctest-asan $(CMAKE_GEN) -DBUILD_TESTING=ON -DUBOT_SANITIZE=ON -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
	$(CMAKE) --build build/ctest-asan -j $(JOBS)
	cd build/ctest-asan && ../../$(VENV)/bin/ctest --output-on-failure -j $(JOBS)

include firmware/firmware.mk

bench: setup firmware-build
	$(PY) bench/bench_solve.py
	$(PY) bench/bench_batch.py
	$(PY) bench/vision/bench_tracking.py
	$(MAKE) firmware-bench

clean:
	rm -rf build .stamp-* reports
