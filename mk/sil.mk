# mk/sil.mk -- software-in-the-loop targets (docs/sil.md). Included by the top-level Makefile;
# uses STAMP_SETUP, PY and BUILD from there and the ports-* targets of mk/ports.mk.
#
# `make sil` builds its libraries in a BRIEF=1 sub-make (link lines only, mk/quiet.mk): on a
# fresh clone it prints the set-up, four link lines and the results, not fifty objects.
#
# Variables: SIL_VARIANT=float|fixed|both (compare), SIL_ARGS=... (extra arguments of compare, e.g.
#            --no-plots or --set drive.cpr=1048576), SIL_RT_SCENARIO=realtime-smoke,
#            SIL_RT_TRANSPORT=slcan-pty|vcan, SIL_RT_DURATION=10.

SIL_VARIANT ?= both
SIL_ARGS ?=
SIL_RT_SCENARIO ?= realtime-smoke
SIL_RT_TRANSPORT ?= slcan-pty
SIL_RT_DURATION ?= 10

.PHONY: sil sil-realtime bench-sil test-sil sil-list

##@ sil
sil: $(STAMP_SETUP) ## Lockstep SIL: the 90% experiment, tuned NSMC vs baselines vs paper gains (outputs in out/)
	@$(MAKE) BRIEF=1 ports-host
	$(call say,SIL,$(strip compare --variant $(SIL_VARIANT) $(SIL_ARGS)))
	$(Q)$(PY) -m host.sil compare --variant $(SIL_VARIANT) $(SIL_ARGS)

sil-realtime: $(STAMP_SETUP) ## Two-process real-time SIL (nsm_linux + plant over slcan-pty): jitter, overruns
	@$(MAKE) BRIEF=1 ports-host
	$(call say,SIL,realtime $(SIL_RT_SCENARIO) --transport $(SIL_RT_TRANSPORT) --duration $(SIL_RT_DURATION))
	$(Q)$(PY) -m host.sil realtime $(SIL_RT_SCENARIO) --transport $(SIL_RT_TRANSPORT) --duration $(SIL_RT_DURATION)

bench-sil: $(STAMP_SETUP) ports-sil ## Lockstep SIL speed: ratio to real time, cost per tick (plant, bus, firmware)
	$(Q)$(PY) -m host.bench_sil

sil-list: $(STAMP_SETUP) ## List the SIL scenarios (scenarios/*.toml)
	$(Q)$(PY) -m host.sil list

##@ tests
test-sil: $(STAMP_SETUP) ports-host ## Run the SIL tests (tests/python/test_sil_*.py)
	$(call say,PYTEST,tests/python -k sil)
	$(Q)$(PY) -m pytest tests/python -q -k "sil"
