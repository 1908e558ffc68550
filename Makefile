# MuscleRig developer commands. `make demo` and `make test` do all set-up themselves.
SHELL := /bin/bash
# Two environments, one per Blender the extension supports (docs/install.md):
#   .venv     CPython 3.11, bpy 4.5 LTS (requirements.txt): demo, bench, docs-images, fuzzing, package
#   .venv313  CPython 3.13, bpy 5.2     (requirements-bpy5.txt)
# `make setup` makes both and builds the native module once into each; `make test` runs pytest in both.
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
BIN := $(VENV)/bin
PYTHON_BASE ?= python3.11
VENV313 := .venv313
# pyenv installs python3.13 without putting it on PATH unless it is a global version: look there too.
PYTHON_BASE_313 ?= $(or $(shell command -v python3.13 >/dev/null 2>&1 && python3.13 -c 'print(1)' >/dev/null 2>&1 && echo python3.13),$(lastword $(sort $(wildcard $(HOME)/.pyenv/versions/3.13.*/bin/python3.13))),python3.13)
# The venvs `make test-py` runs the whole pytest suite in (one after the other).
TEST_VENVS ?= $(VENV) $(VENV313)

# Eigen/GoogleTest for the native core, the X/GL runtime libraries `import bpy` needs, and Node.js, which
# runs the Flamenco job type `musclerig farm` writes against a stand-in of the Manager's API (tests/io/test_farm.py).
APT_PACKAGES := build-essential ccache libeigen3-dev libgtest-dev \
  libx11-6 libxext6 libxrender1 libxxf86vm1 libxfixes3 libxi6 libxkbcommon0 libsm6 libice6 \
  libgl1 libegl1 libglu1-mesa libgomp1 nodejs

# ccache (in build/ccache) lets the core's objects, the same for every Python, be compiled once for both
# wheels and the C++ tests: CMake takes the launcher from the environment when it configures a build folder.
# Expanded per recipe (=, not :=), so that a first run finds the ccache `apt` has just installed.
export CMAKE_CXX_COMPILER_LAUNCHER = $(shell command -v ccache 2>/dev/null)
export CCACHE_DIR := $(abspath build/ccache)

NATIVE_SOURCES := $(shell find native python addon -type f \( -name '*.cpp' -o -name '*.h' -o -name '*.py' -o -name '*.js' \) 2>/dev/null) \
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

setup: apt $(VENV)/.native.stamp $(VENV313)/.native.stamp

apt:
	@$(call apt_install,$(APT_PACKAGES))

# $(call venv_rules,VENV,PYTHON,REQUIREMENTS,WHEEL_DIR): a venv made by PYTHON with the pinned REQUIREMENTS,
# and the native module built once for that Python as a wheel in WHEEL_DIR (which `make package` and the
# tests' extension zip take as they are) and installed into the venv.
define venv_rules
$(1)/bin/python:
	$(2) -m venv $(1)

$(1)/.requirements.stamp: $(3) | $(1)/bin/python
	$(1)/bin/pip install -q --upgrade pip
	$(1)/bin/pip install -q -r $(3)
	touch $$@

$(1)/.native.stamp: $(1)/.requirements.stamp $(NATIVE_SOURCES)
	rm -rf $(4)
	PATH="$(abspath $(1)/bin):$$$$PATH" $(1)/bin/pip wheel -q --no-build-isolation --no-deps -w $(4) .
	$(1)/bin/pip install -q --no-deps --force-reinstall $(4)/musclerig-*.whl
	touch $$@
endef
$(eval $(call venv_rules,$(VENV),$(PYTHON_BASE),requirements.txt,build/wheels/cp311))
$(eval $(call venv_rules,$(VENV313),$(PYTHON_BASE_313),requirements-bpy5.txt,build/wheels/cp313))

native: setup

test-cpp: setup
	PATH="$(abspath $(BIN)):$$PATH" cmake -S . -B build/cpp -G Ninja -DMUSCLERIG_BUILD_TESTS=ON -DCMAKE_BUILD_TYPE=Release >/dev/null
	PATH="$(abspath $(BIN)):$$PATH" cmake --build build/cpp -j2
	PATH="$(abspath $(BIN)):$$PATH" ctest --test-dir build/cpp --output-on-failure -j2

# The whole pytest suite in each of TEST_VENVS (bpy 4.5 on CPython 3.11 and bpy 5.2 on CPython 3.13), the
# two at once (each is mostly one busy core: together they take about as long as one alone on 2 cores);
# each one's output is printed when both are done, and the closing line says how each went.
test-py: setup
	@mkdir -p build/pytest; for v in $(TEST_VENVS); do \
	  ( bpy=$$($$v/bin/python -c "import importlib.metadata as m, sys; print(f'bpy {m.version(\"bpy\")}, CPython {sys.version_info[0]}.{sys.version_info[1]}')"); \
	    start=$$(date +%s); log=build/pytest/$$(basename $$v).log; \
	    if $$v/bin/python -m pytest tests -q > $$log 2>&1; then r=passed; else r=FAILED; fi; \
	    echo "$$v ($$bpy): $$r in $$(( $$(date +%s) - start )) s;" > build/pytest/$$(basename $$v).result ) & \
	done; wait; rc=0; summary=""; for v in $(TEST_VENVS); do \
	  echo "== pytest in $$v =="; cat build/pytest/$$(basename $$v).log; \
	  res=$$(cat build/pytest/$$(basename $$v).result); summary="$$summary $$res"; \
	  case "$$res" in *FAILED*) rc=1;; esac; \
	done; echo "pytest:$$summary"; exit $$rc

# ctest and fuzz-smoke do not depend on Python or bpy (the fuzz-smoke atheris targets run in .venv only);
# fuzz-smoke comes before pytest, so that pytest's summaries are the run's closing lines.
test: test-cpp fuzz-smoke test-py

demo: setup
	$(PY) tools/demo.py --out out/demo

bench: setup
	$(PY) tools/bench.py
	$(PY) tools/bench_blender.py

package: setup
	$(PY) tools/package.py --out dist --wheels build/wheels/cp311 build/wheels/cp313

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
