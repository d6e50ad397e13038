# Thin front end over CMake. `make demo` and `make test` install missing packages and build first.
BUILD_DIR ?= build
JOBS ?= $(shell nproc 2>/dev/null || echo 2)
CMAKE_FLAGS ?=

.PHONY: deps configure build demo test test-all configure-sanitize test-sanitize fuzz bench install clean

deps:
	@bash scripts/install-deps.sh

configure: deps
	@cmake -S . -B $(BUILD_DIR) -DCMAKE_BUILD_TYPE=Release $(CMAKE_FLAGS) >/dev/null

build: configure
	@cmake --build $(BUILD_DIR) -j $(JOBS)

demo: build
	@bash scripts/demo.sh $(BUILD_DIR)

test: build
	@cd $(BUILD_DIR) && ctest --output-on-failure -j $(JOBS) --label-exclude slow

test-all: build
	@cd $(BUILD_DIR) && ctest --output-on-failure -j $(JOBS)

# One clang-14 build in build-sanitize/ serves both `make test-sanitize` and `make fuzz`: the
# whole suite under AddressSanitizer and UndefinedBehaviorSanitizer, plus the libFuzzer targets
# (coverage instrumentation on every object). -O1 -g1 compiles faster than RelWithDebInfo and
# still gives ASan's stacks file and line. The Interop tests only run Blender and node on files
# charsim wrote (`make test` runs them).
SANITIZE_DIR := build-sanitize
SANITIZE_FLAGS := -DCMAKE_CXX_COMPILER=clang++-14 -DCMAKE_BUILD_TYPE=None "-DCMAKE_CXX_FLAGS=-O1 -g1" \
  -DCHARSIM_SANITIZE=ON -DCHARSIM_BUILD_FUZZ=ON -DCHARSIM_BUILD_BENCH=OFF

configure-sanitize:
	@bash scripts/install-deps.sh --fuzz
	@cmake -S . -B $(SANITIZE_DIR) $(SANITIZE_FLAGS) >/dev/null

test-sanitize: configure-sanitize
	@cmake --build $(SANITIZE_DIR) -j $(JOBS)
	@cd $(SANITIZE_DIR) && UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 ctest --output-on-failure -j $(JOBS) -E '^Interop[.]'

# The libFuzzer targets for the BVH, keyframe, config and experiment readers, each run FUZZ_SECONDS.
# FUZZ_TARGETS names a subset to build and run: CI runs `bvh keyframe`, which need only the model
# library built with the sanitizers (the whole sanitized tree, for config and experiment, does not
# fit CI's 20 minutes on a slow host beside `make test`).
FUZZ_SECONDS ?= 60
FUZZ_TARGETS ?=
fuzz: configure-sanitize
	@cmake --build $(SANITIZE_DIR) -j $(JOBS) --target $(if $(strip $(FUZZ_TARGETS)),$(addsuffix _fuzz,$(FUZZ_TARGETS)),fuzzers)
	@bash scripts/fuzz.sh $(FUZZ_SECONDS) $(SANITIZE_DIR) $(FUZZ_TARGETS)

bench: build
	@bash scripts/bench.sh $(BUILD_DIR)

install: build
	@cmake --install $(BUILD_DIR) $(if $(PREFIX),--prefix $(PREFIX),)

clean:
	@rm -rf $(BUILD_DIR) build-sanitize build-fuzz
