# MuscleRig developer commands. `make demo` and `make test` do all set-up themselves.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
BIN := $(VENV)/bin
PYTHON_BASE ?= python3.11

# Eigen/OpenMesh/GoogleTest for the native core, and the X/GL runtime libraries `import bpy` needs.
APT_PACKAGES := build-essential libeigen3-dev libopenmesh-dev libgtest-dev \
  libx11-6 libxext6 libxrender1 libxxf86vm1 libxfixes3 libxi6 libxkbcommon0 libsm6 libice6 \
  libgl1 libegl1 libglu1-mesa libgomp1

NATIVE_SOURCES := $(shell find native python addon -type f \( -name '*.cpp' -o -name '*.h' -o -name '*.py' \) 2>/dev/null) \
  CMakeLists.txt pyproject.toml

.PHONY: setup apt venv native test test-cpp test-py demo bench package docs-images fuzz clean

setup: apt $(VENV)/.native.stamp

apt:
	@missing=""; for p in $(APT_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -q && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -q $$missing; \
	fi

$(VENV)/bin/python:
	$(PYTHON_BASE) -m venv $(VENV)

$(VENV)/.requirements.stamp: requirements.txt | $(VENV)/bin/python
	$(PIP) install -q --upgrade pip
	$(PIP) install -q -r requirements.txt
	touch $@

$(VENV)/.native.stamp: $(VENV)/.requirements.stamp $(NATIVE_SOURCES)
	PATH="$(abspath $(BIN)):$$PATH" $(PIP) install -q --no-build-isolation --no-deps .
	touch $@

native: setup

test-cpp: setup
	PATH="$(abspath $(BIN)):$$PATH" cmake -S . -B build/cpp -G Ninja -DMUSCLERIG_BUILD_TESTS=ON -DCMAKE_BUILD_TYPE=Release >/dev/null
	PATH="$(abspath $(BIN)):$$PATH" cmake --build build/cpp -j2
	PATH="$(abspath $(BIN)):$$PATH" ctest --test-dir build/cpp --output-on-failure -j2

test-py: setup
	$(PY) -m pytest tests -q

test: test-cpp test-py

demo: setup
	$(PY) tools/demo.py --out out/demo

bench: setup
	$(PY) tools/bench.py
	$(PY) tools/bench_blender.py

package: setup
	$(PY) tools/package.py --out dist

# Every picture in docs/images/ and the docs' parameter tables, from the repository (bpy, matplotlib).
docs-images: setup
	$(PY) tools/docs_tables.py
	$(PY) tools/docs_images.py --out docs/images

# Fuzz every reader for FUZZ_SECONDS under ASan/UBSan (needs Debian's clang-14 and libclang-rt-14-dev;
# not part of `make test`). Crashes are written to build/fuzz/ as crash-* files.
FUZZ_SECONDS ?= 120
fuzz: setup
	@dpkg-query -W -f='$${Status}' clang-14 libclang-rt-14-dev 2>/dev/null | grep -c "install ok installed" | grep -q 2 || \
	  { SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); $$SUDO apt-get install -y -q clang-14 libclang-rt-14-dev; }
	PATH="$(abspath $(BIN)):$$PATH" cmake -S . -B build/fuzz -G Ninja -DCMAKE_CXX_COMPILER=clang++-14 \
	  -DMUSCLERIG_BUILD_FUZZ=ON -DMUSCLERIG_BUILD_TESTS=OFF -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
	PATH="$(abspath $(BIN)):$$PATH" cmake --build build/fuzz -j2 --target fuzz_inputs
	mkdir -p build/fuzz/corpus build/fuzz/samples
	# The samples as seeds: the first byte picks the reader (see native/fuzz/fuzz_inputs.cpp).
	for pair in 0:newton.tpl 1:newton.jts 2:muscles/biceps.mms 5:muscles/triceps_longhead.iv; do \
	  { printf "\\$$(printf %o $${pair%%:*})"; cat samples/$${pair#*:}; } > build/fuzz/samples/$$(basename $${pair#*:}); \
	done
	cd build/fuzz && ./fuzz_inputs -max_total_time=$(FUZZ_SECONDS) -timeout=10 -rss_limit_mb=4096 \
	  corpus samples $(abspath native/fuzz/seeds)

clean:
	rm -rf build dist out
