# ubot: two commands for users, `make demo` and `make test`. Both first install what is
# missing: Debian packages (apt-get, as root or through sudo), a .venv at the repo root,
# and the ubot package with its compiled C++ core.

SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
JOBS ?= 2

APT_PKGS := build-essential cmake libeigen3-dev libgtest-dev googletest \
            gcc-avr avr-libc arduino-core-avr simavr libsimavr-dev clang libclang-rt-14-dev
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

PY_SOURCES := $(shell find python cpp_core -type f \( -name '*.py' -o -name '*.pyi' -o -name '*.cpp' -o -name '*.hpp' -o -name 'CMakeLists.txt' \) 2>/dev/null)

.PHONY: all setup deps demo test test-python test-cpp bench clean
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
	$(PIP) install -q --no-build-isolation ".[test]"
	@touch $@

setup: .stamp-install

demo: setup
	$(VENV)/bin/ubot demo

test: setup test-python test-cpp

test-python: setup
	$(PY) -m pytest -q tests

test-cpp: setup
	$(VENV)/bin/cmake -S . -B build/ctest -G Ninja -DBUILD_TESTING=ON -DCMAKE_MAKE_PROGRAM=$(abspath $(VENV)/bin/ninja) >/dev/null
	$(VENV)/bin/cmake --build build/ctest -j $(JOBS)
	cd build/ctest && ../../$(VENV)/bin/ctest --output-on-failure -j $(JOBS)

bench: setup
	$(PY) bench/bench_solve.py

clean:
	rm -rf build .stamp-* reports
