# nsmc-arm: firmware, plant simulation and tooling for the 2-DOF direct-drive arm.
# `make help` lists the targets. Every build goes under build/ (git-ignored).

SHELL := /bin/bash
.DEFAULT_GOAL := help

BUILD   ?= build
VENV    ?= $(BUILD)/venv
PY      := $(VENV)/bin/python
UNITY_DIR ?= $(BUILD)/unity
ifeq ($(origin CC),default)
CC := gcc
endif
ARM_CC  ?= arm-none-eabi-gcc

# Debian packages the project needs (installed by `make setup` when missing).
APT_PACKAGES := gcc make python3 python3-venv gcc-arm-none-eabi libnewlib-arm-none-eabi \
                qemu-system-arm clang cppcheck clang-tidy gcovr

CORE_DIR := firmware/core
CORE_SRC := $(wildcard $(CORE_DIR)/*.c)
CORE_HDR := $(wildcard $(CORE_DIR)/*.h)
SUPPORT_SRC := $(wildcard tests/support/*.c)
UNITY_TESTS := $(wildcard tests/unity/test_*.c)

WARN := -std=c11 -Wall -Wextra -Werror -pedantic -Wdouble-promotion -Wconversion -Wshadow
OPT  ?= -O2 -g
# Unity's double assertions (TEST_ASSERT_DOUBLE_*) need UNITY_INCLUDE_DOUBLE in Unity and in the tests: the
# copy in Debian's cjson sets it in its examples/unity_config.h (defined empty, so the same empty definition
# here is no redefinition), an upstream checkout (UNITY_DIR=...) does not.
UNITY_DEFS := -DUNITY_INCLUDE_DOUBLE=
HOST_CFLAGS := $(WARN) $(OPT) $(UNITY_DEFS) -I$(CORE_DIR) -Itests/support -Itests/vectors -I$(UNITY_DIR)/src \
               $(EXTRA_CFLAGS)
UNITY_CFLAGS := -std=c11 -O2 -g $(UNITY_DEFS) $(filter -fsanitize%,$(EXTRA_CFLAGS))
VARIANTS := float fixed
variant_flags = $(if $(filter fixed,$(1)),-DNSM_FIXED=1,)

ARM_WARN := $(WARN)
ARM_M4F := -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard
ARM_M3  := -mcpu=cortex-m3 -mthumb -mfloat-abi=soft -DNSM_FIXED=1

STAMP_SETUP := $(BUILD)/.setup-done

.SECONDARY:
.PHONY: help setup venv unity test test-unity test-python test-vcan cross check-portable tune bench-native clean

help: ## List the documented targets
	@echo "nsmc-arm make targets:"
	@grep -hE '^[a-zA-Z0-9_.-]+:.*## ' $(MAKEFILE_LIST) | sort | \
	  awk 'BEGIN {FS = ":.*## "}; {printf "  \033[36m%-16s\033[0m %s\n", $$1, $$2}'
	@echo "Variables: UNITY_DIR=<unity tree> (skip the fetch), BUILD=<dir>, EXTRA_CFLAGS=..."

# ---------------------------------------------------------------- set-up
setup: $(STAMP_SETUP) ## Install apt packages, the pinned Python venv and Unity (idempotent)

$(STAMP_SETUP): requirements.txt scripts/setup.sh
	@bash scripts/setup.sh "$(VENV)" "$(UNITY_DIR)" $(APT_PACKAGES)
	@touch $@

venv: $(STAMP_SETUP) ## Alias: the Python venv in build/venv

unity: $(UNITY_DIR)/src/unity.c ## Fetch Unity into build/unity (or use UNITY_DIR=...)
$(UNITY_DIR)/src/unity.c:
	@bash scripts/fetch_unity.sh "$(UNITY_DIR)"

# ---------------------------------------------------------------- host builds and Unity tests
# Each tests/unity/test_X.c is linked with the whole portable core, the test
# support code and Unity, once per variant (float, fixed).
define unity_rules
$(BUILD)/host-$(1)/unity.o: $(UNITY_DIR)/src/unity.c | $(STAMP_SETUP)
	@mkdir -p $$(@D)
	$(CC) $(UNITY_CFLAGS) -I$(UNITY_DIR)/src -c $$< -o $$@
$(BUILD)/host-$(1)/obj/%.o: %.c $(CORE_HDR) $(wildcard tests/support/*.h) $(wildcard tests/vectors/*.h) | $(STAMP_SETUP)
	@mkdir -p $$(@D)
	$(CC) $(HOST_CFLAGS) $(call variant_flags,$(1)) -c $$< -o $$@
$(BUILD)/host-$(1)/tests/%: $(BUILD)/host-$(1)/obj/tests/unity/%.o $(patsubst %.c,$(BUILD)/host-$(1)/obj/%.o,$(CORE_SRC) $(SUPPORT_SRC)) $(BUILD)/host-$(1)/unity.o
	@mkdir -p $$(@D)
	$(CC) $(EXTRA_CFLAGS) $$^ -lm -o $$@
$(BUILD)/host-$(1)/bench_step: $(BUILD)/host-$(1)/obj/tests/bench/bench_step.o $(patsubst %.c,$(BUILD)/host-$(1)/obj/%.o,$(CORE_SRC) $(SUPPORT_SRC))
	$(CC) $$^ -lm -o $$@
$(BUILD)/host-$(1)/tune: $(BUILD)/host-$(1)/obj/tests/bench/tune.o $(patsubst %.c,$(BUILD)/host-$(1)/obj/%.o,$(CORE_SRC) $(SUPPORT_SRC))
	$(CC) $$^ -lm -o $$@
$(BUILD)/host-$(1)/ctrl_io: $(BUILD)/host-$(1)/obj/tests/support/tools/ctrl_io.o $(patsubst %.c,$(BUILD)/host-$(1)/obj/%.o,$(CORE_SRC) $(SUPPORT_SRC))
	$(CC) $(EXTRA_CFLAGS) $$^ -lm -o $$@
endef
$(foreach v,$(VARIANTS),$(eval $(call unity_rules,$(v))))

UNITY_BINS := $(foreach v,$(VARIANTS),$(patsubst tests/unity/%.c,$(BUILD)/host-$(v)/tests/%,$(UNITY_TESTS)))
.PHONY: unity-bins
unity-bins: $(UNITY_BINS)
	@:

# A module that does not compile leaves no result (scripts/test_summary.py counts it as a
# failure) and does not keep the others from running: every binary that builds is run.
test-unity: $(UNITY_DIR)/src/unity.c ## Build and run the Unity tests (float and fixed builds)
	@mkdir -p $(BUILD)/results
	@rm -f $(BUILD)/results/unity-*.txt
	@$(MAKE) --no-print-directory -k unity-bins || echo "test-unity: some tests did not build (errors above)"
	@rc=0; for t in $(UNITY_BINS); do \
	  v=$$(basename $$(dirname $$(dirname $$t))); n=$$(basename $$t); \
	  out=$(BUILD)/results/unity-$$v-$$n.txt; \
	  if ! $(MAKE) --no-print-directory -q $$t 2>/dev/null; then rc=1; echo "FAILED: $$v/$$n did not build (no result)"; continue; fi; \
	  if ! $$t > $$out 2>&1; then rc=1; echo "FAILED: $$v/$$n"; grep -E ':FAIL' $$out | head -20; fi; \
	  tail -n 3 $$out | grep -E 'Tests' | sed "s|^|  $$v/$$n: |"; \
	done; exit $$rc

# Host programs the pytest suite runs besides the ports: the closed-loop benchmark (fixed vs float RMS)
# and the one-step controller tool (fixed vs float torques on the same inputs).
PYTEST_HOST_BINS := $(foreach v,$(VARIANTS),$(BUILD)/host-$(v)/tune $(BUILD)/host-$(v)/ctrl_io)
test-python: $(STAMP_SETUP) ports-host $(PYTEST_HOST_BINS) ## Run the pytest suite (builds the host ports and programs it tests first)
	@mkdir -p $(BUILD)/results
	$(PY) -m pytest tests/python -q --junitxml=$(BUILD)/results/pytest.xml

test-vcan: $(STAMP_SETUP) ## Run the SocketCAN (vcan0) tests; they fail instead of skipping when vcan0 is missing
	NSM_REQUIRE_VCAN=1 $(PY) -m pytest tests/python -q -k vcan

CI_FUZZ_SECONDS ?= 60
test: $(STAMP_SETUP) ## Set up if needed, run every test (Unity, pytest, sanitizers, analysers, coverage, 60 s fuzzing), print one summary line
	@rm -rf $(BUILD)/results; mkdir -p $(BUILD)/results; rc=0; \
	gate() { if $(MAKE) --no-print-directory "$$@"; then echo "PASS $$1" >> $(BUILD)/results/gates.txt; \
	         else echo "FAIL $$1" >> $(BUILD)/results/gates.txt; rc=1; fi; }; \
	gate check-portable; gate cross; gate stm32; \
	$(MAKE) --no-print-directory test-unity || rc=1; \
	$(MAKE) --no-print-directory test-python || rc=1; \
	gate test-sanitize; gate analyse; gate coverage; \
	gate fuzz FUZZ_SECONDS=$(CI_FUZZ_SECONDS) FUZZ_JOBS=2; \
	$(PY) scripts/test_summary.py $(BUILD)/results --unity-tests tests/unity --variants "$(VARIANTS)" || rc=1; exit $$rc

# ---------------------------------------------------------------- tuning benchmark
tune: $(BUILD)/host-float/tune $(BUILD)/host-fixed/tune $(if $(SEARCH),$(STAMP_SETUP)) ## Print the tuned preset's closed-loop metrics (float, fixed); SEARCH=1 runs the gain search
	@KS=0.1,0.3,0.6,1,1.4,1.9 $(BUILD)/host-float/tune
	@KS=0.1,0.3,0.6,1,1.4,1.9 $(BUILD)/host-fixed/tune
	@if [ -n "$(SEARCH)" ]; then $(PY) scripts/tune_search.py $(BUILD)/host-float/tune; fi

bench-native: $(STAMP_SETUP) $(BUILD)/host-float/bench_step $(BUILD)/host-fixed/bench_step ## Host cost of one controller step: C (float, fixed) vs a numpy implementation, as a ratio
	@$(PY) -m host.bench_native

# ---------------------------------------------------------------- cross builds of the portable core
cross: $(STAMP_SETUP) ## Compile the portable core for Cortex-M4F (float) and Cortex-M3 (fixed)
	@mkdir -p $(BUILD)/cross-m4f $(BUILD)/cross-m3
	@for f in $(CORE_SRC); do \
	  $(ARM_CC) $(ARM_WARN) -Os $(ARM_M4F) -I$(CORE_DIR) -c $$f -o $(BUILD)/cross-m4f/$$(basename $${f%.c}).o || exit 1; \
	  $(ARM_CC) $(ARM_WARN) -Os $(ARM_M3) -I$(CORE_DIR) -c $$f -o $(BUILD)/cross-m3/$$(basename $${f%.c}).o || exit 1; \
	done; echo "cross: core compiles for cortex-m4f (float) and cortex-m3 (fixed)"

# <...>: the C library headers only; "...": only headers of firmware/core itself (no path, file present),
# so neither a vendor/OS header nor a port's header can come in through quotes.
check-portable: ## Check that the portable core includes only the C library and its own headers
	@bad=$$(grep -hoE '^[[:space:]]*#[[:space:]]*include[[:space:]]*<[^>]+>' $(CORE_DIR)/*.[ch] | sed 's/.*</</' | sort -u | \
	  grep -vE '^<(stdint|stddef|stdbool|string|math|limits|float)\.h>$$' || true); \
	for f in $(CORE_DIR)/*.[ch]; do \
	  for h in $$(sed -nE 's/^[[:space:]]*#[[:space:]]*include[[:space:]]*"([^"]*)".*/\1/p' $$f); do \
	    case "$$h" in */*|..*) bad="$$bad $$f:\"$$h\"";; *) [ -f "$(CORE_DIR)/$$h" ] || bad="$$bad $$f:\"$$h\"";; esac; \
	  done; \
	done; \
	if grep -nE '^[[:space:]]*#[[:space:]]*include[[:space:]]*[^<"[:space:]]' $(CORE_DIR)/*.[ch]; then bad="$$bad (computed include above)"; fi; \
	if [ -n "$$bad" ]; then echo "non-portable includes in $(CORE_DIR):" $$bad; exit 1; fi; \
	echo "check-portable: ok ($$(ls $(CORE_DIR)/*.[ch] | wc -l) files: C library and firmware/core headers only)"

clean: ## Remove build outputs (keeps the venv and Unity)
	rm -rf $(BUILD)/host-* $(BUILD)/cross-* $(BUILD)/results $(BUILD)/stm32-* $(BUILD)/sil-* $(BUILD)/linux-* $(BUILD)/san $(BUILD)/coverage $(BUILD)/fuzz

-include firmware/ports/host.mk
-include firmware/ports/stm32f405/port.mk
-include host/host.mk
-include tests/quality.mk
