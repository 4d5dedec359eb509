# SPDX-License-Identifier: GPL-3.0-or-later
# The two commands of the README are `make demo` and `make test`; both install their Debian
# packages first. Everything else here is what they are made of.

BUILD_DIR ?= build
BUILD_TYPE ?= Release
JOBS ?= $(shell nproc)
PYTHON := /usr/bin/python3
BLENDER ?= blender

.PHONY: all deps configure build test test-native test-python test-blender demo extension \
        assets check-assets bench format clean

all: build

deps:
	scripts/install-deps.sh

$(BUILD_DIR)/CMakeCache.txt:
	cmake -S . -B $(BUILD_DIR) -DCMAKE_BUILD_TYPE=$(BUILD_TYPE)

configure: $(BUILD_DIR)/CMakeCache.txt

build: deps configure
	cmake --build $(BUILD_DIR) -j $(JOBS)

# Every layer runs even when an earlier one fails; the run fails if any layer failed.
test: build
	scripts/run-tests.sh $(BUILD_DIR)

test-native: build
	ctest --test-dir $(BUILD_DIR) --output-on-failure -j $(JOBS)

test-python: build
	$(PYTHON) -m pytest tests/python

test-blender: build
	$(BLENDER) -b --factory-startup --python-exit-code 1 --python tests/blender/run.py

demo: build
	bin/verdant demo-site --out out/demo/site
	bin/verdant render examples/demo_park.toml --out out/demo

# The plant asset library is committed; these make it again from its seed, or check that the
# committed file holds what its seed makes.
assets: deps
	$(BLENDER) -b --factory-startup --python-exit-code 1 --python assets/plants/generate.py

check-assets: deps
	$(BLENDER) -b --factory-startup --python-exit-code 1 --python assets/plants/generate.py \
		-- --check assets/plants/plants.blend

extension: build
	$(PYTHON) scripts/build_extension.py --out dist

bench: build
	bin/verdant bench ingest --json out/bench/ingest.json
	bin/verdant bench registration --json out/bench/registration.json
	bin/verdant bench surface --json out/bench/surface.json
	bin/verdant bench layout --json out/bench/layout.json
	bin/verdant bench dxf --json out/bench/dxf.json

format:
	clang-format -i $$(git ls-files 'native/*.cpp' 'native/*.hpp' 'tests/*.cpp' 'tests/*.hpp' 'benchmarks/*.cpp')

clean:
	rm -rf $(BUILD_DIR) out dist addon/verdant/_native*.so
