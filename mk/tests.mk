# mk/tests.mk -- the test suites: Unity (C, both variants), pytest, the SocketCAN tests, and
# `make test`, which runs every gate and prints the summary line CI reads
# ("Tests: N passed, M failed", scripts/test_summary.py). The binaries come from mk/host.mk,
# the ports from mk/ports.mk; the sanitizer, analysis and coverage gates from mk/quality.mk.

.PHONY: test test-unity test-python test-vcan test-flake

##@ tests
# A module that does not compile leaves no result (scripts/test_summary.py counts it as a
# failure) and does not keep the others from running: every binary that builds is run.
test-unity: $(UNITY_DIR)/src/unity.c ## Build and run the Unity tests (float and fixed builds)
	@mkdir -p $(BUILD)/results
	@rm -f $(BUILD)/results/unity-*.txt
	@$(MAKE) -k unity-bins || echo "test-unity: some tests did not build (errors above)"
	@rc=0; for t in $(UNITY_BINS); do \
	  v=$$(basename $$(dirname $$(dirname $$t))); n=$$(basename $$t); \
	  out=$(BUILD)/results/unity-$$v-$$n.txt; \
	  if ! $(MAKE) -q $$t 2>/dev/null; then rc=1; echo "FAILED: $$v/$$n did not build (no result)"; continue; fi; \
	  if ! $$t > $$out 2>&1; then rc=1; echo "FAILED: $$v/$$n"; grep -E ':FAIL' $$out | head -20; fi; \
	  tail -n 3 $$out | grep -E 'Tests' | sed "s|^|  $$v/$$n: |"; \
	done; exit $$rc

# Host programs the pytest suite runs besides the ports: the closed-loop benchmark (fixed vs float RMS)
# and the one-step controller tool (fixed vs float torques on the same inputs).
PYTEST_HOST_BINS := $(foreach v,$(VARIANTS),$(BUILD)/host-$(v)/tune $(BUILD)/host-$(v)/ctrl_io)
test-python: $(STAMP_SETUP) ports-host $(PYTEST_HOST_BINS) ## Run the pytest suite (builds the host ports and programs it tests first)
	@mkdir -p $(BUILD)/results
	$(call say,PYTEST,tests/python)
	$(Q)$(PY) -m pytest tests/python -q --junitxml=$(BUILD)/results/pytest.xml

test-vcan: $(STAMP_SETUP) ## Run the SocketCAN (vcan0) tests; they fail instead of skipping when vcan0 is missing
	$(call say,PYTEST,tests/python -k vcan)
	$(Q)NSM_REQUIRE_VCAN=1 $(PY) -m pytest tests/python -q -k vcan

CI_FUZZ_SECONDS ?= 60
test-flake: $(STAMP_SETUP) ## Flake check: the pytest suite N (10) times in a fresh clone beside LOAD (2) busy processes
	$(Q)FLAKE_TESTS="$(FLAKE_TESTS)" bash tests/flake/flake_check.sh $(or $(N),10) $(or $(LOAD),2) $(BUILD)/flake

test: $(STAMP_SETUP) ## Set up if needed, run every test (Unity, pytest, sanitizers, analysers, coverage, 60 s fuzzing), print one summary line
	@rm -rf $(BUILD)/results; mkdir -p $(BUILD)/results; rc=0; \
	gate() { if $(MAKE) "$$@"; then echo "PASS $$1" >> $(BUILD)/results/gates.txt; \
	         else echo "FAIL $$1" >> $(BUILD)/results/gates.txt; rc=1; fi; }; \
	gate check-portable; gate cross; gate stm32; \
	$(MAKE) test-unity || rc=1; \
	$(MAKE) test-python || rc=1; \
	gate test-sanitize; gate analyse; gate coverage; \
	gate fuzz FUZZ_SECONDS=$(CI_FUZZ_SECONDS) FUZZ_JOBS=2; \
	$(PY) scripts/test_summary.py $(BUILD)/results --unity-tests tests/unity --variants "$(VARIANTS)" || rc=1; exit $$rc
