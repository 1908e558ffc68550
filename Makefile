# MuscleRig developer commands. `make demo` and `make test` do all set-up themselves.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
BIN := $(VENV)/bin
PYTHON_BASE ?= python3.11

# Eigen/GoogleTest for the native core, and the X/GL runtime libraries `import bpy` needs.
APT_PACKAGES := build-essential libeigen3-dev libgtest-dev \
  libx11-6 libxext6 libxrender1 libxxf86vm1 libxfixes3 libxi6 libxkbcommon0 libsm6 libice6 \
  libgl1 libegl1 libglu1-mesa libgomp1

NATIVE_SOURCES := $(shell find native python addon -type f \( -name '*.cpp' -o -name '*.h' -o -name '*.py' \) 2>/dev/null) \
  CMakeLists.txt pyproject.toml

.PHONY: setup apt venv native test test-cpp test-py demo bench package docs-images fuzz fuzz-apt fuzz-build fuzz-smoke clean

# $(call apt_install,PACKAGES): installs those of the Debian PACKAGES that are missing (sudo unless root).
apt_install = missing=""; for p in $(1); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -q && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -q $$missing; \
	fi

setup: apt $(VENV)/.native.stamp

apt:
	@$(call apt_install,$(APT_PACKAGES))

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

# fuzz-smoke (docs/fuzzing.md) before pytest, so that pytest's summary is the run's closing line.
test: test-cpp fuzz-smoke test-py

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

# Fuzzing (docs/fuzzing.md): one libFuzzer target per reader family, built with clang, ASan and UBSan
# in build/fuzz (native/fuzz/targets), and atheris targets over the Python readers (tools/fuzz_python.py).
# `make fuzz-smoke` (part of `make test`) runs each target once over its seeds (native/fuzz/seeds/);
# `make fuzz FUZZ_SECONDS=600` fuzzes all of them for about that long in total. Both install what they
# need (Debian's clang and its runtime libraries, atheris into .venv).
FUZZ_SECONDS ?= 120
FUZZ_CLANG ?= 14
FUZZ_APT_PACKAGES := clang-$(FUZZ_CLANG) libclang-rt-$(FUZZ_CLANG)-dev

fuzz-apt:
	@$(call apt_install,$(FUZZ_APT_PACKAGES))

$(VENV)/.fuzz.stamp: requirements-fuzz.txt $(VENV)/.requirements.stamp
	$(PIP) install -q -r requirements-fuzz.txt
	touch $@

fuzz-build: setup fuzz-apt $(VENV)/.fuzz.stamp
	PATH="$(abspath $(BIN)):$$PATH" cmake -S . -B build/fuzz -G Ninja -DCMAKE_CXX_COMPILER=clang++-$(FUZZ_CLANG) \
	  -DMUSCLERIG_BUILD_FUZZ=ON -DMUSCLERIG_BUILD_TESTS=OFF -DMUSCLERIG_BUILD_PYTHON=OFF \
	  -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
	PATH="$(abspath $(BIN)):$$PATH" cmake --build build/fuzz -j2 --target fuzz_targets

fuzz-smoke: fuzz-build
	$(PY) tools/fuzz_run.py smoke

fuzz: fuzz-build
	nice -n 10 $(PY) tools/fuzz_run.py fuzz --seconds $(FUZZ_SECONDS)

clean:
	rm -rf build dist out
