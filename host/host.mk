# host/host.mk -- software-in-the-loop targets (docs/sil.md). Included by the top-level Makefile
# (`-include host/host.mk`); uses STAMP_SETUP, PY and BUILD from there and ports-host from
# firmware/ports/host.mk.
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

sil: $(STAMP_SETUP) ports-host ## Lockstep SIL: the 90% experiment, tuned NSMC vs baselines vs paper gains (outputs in out/)
	$(PY) -m host.sil compare --variant $(SIL_VARIANT) $(SIL_ARGS)

sil-realtime: $(STAMP_SETUP) ports-host ## Two-process real-time SIL (nsm_linux + plant over slcan-pty): jitter, overruns
	$(PY) -m host.sil realtime $(SIL_RT_SCENARIO) --transport $(SIL_RT_TRANSPORT) --duration $(SIL_RT_DURATION)

bench-sil: $(STAMP_SETUP) ports-sil ## Lockstep SIL speed: ratio to real time, cost per tick (plant, bus, firmware)
	$(PY) -m host.bench_sil

test-sil: $(STAMP_SETUP) ports-host ## Run the SIL tests (tests/python/test_sil_*.py)
	$(PY) -m pytest tests/python -q -k "sil"

sil-list: $(STAMP_SETUP) ## List the SIL scenarios (scenarios/*.toml)
	$(PY) -m host.sil list
