# mk/sil.mk -- software-in-the-loop targets (docs/sil.md). Included by the top-level Makefile;
# uses STAMP_SETUP, PY and BUILD from there and the ports-* targets of mk/ports.mk.
#
# `make sil` builds its libraries in a BRIEF=1 sub-make (link lines only, mk/quiet.mk): on a
# fresh clone it prints the set-up, four link lines and the results, not fifty objects.
#
# Variables: SIL_VARIANT=float|fixed|both (compare), SIL_ARGS=... (extra arguments of compare, e.g.
#            --no-plots or --set drive.cpr=1048576), SIL_RT_SCENARIO=realtime-smoke,
#            SIL_RT_TRANSPORT=slcan-pty|vcan, SIL_RT_DURATION=10, SIL_RT_TOLERATE=$(SOAK_TOLERATE) (missed ticks
#            counted and reported but not latched, as the soak; 0: the board's rule); soak-realtime: SOAK_S=600 (plant
#            seconds), LOAD=2 (busy processes at nice 19 beside it), SOAK_TOLERATE=5000 (missed ticks
#            nsm_linux counts but does not report to the firmware: this shared VM's vCPU stalls miss
#            400 - 520 ticks in 600 s, see docs/results.md "Real time"; 0: each one latches TICK_OVERRUN,
#            the board's rule), SOAK_TRANSPORT=slcan-tcp|slcan-pty (default slcan-tcp: a pty's bytes wait for
#            the kernel's normal-priority tty worker, which this shared VM's load starves past the board's
#            feedback timeout; docs/sil.md "Real time"), SOAK_ARGS= (more host.soak_realtime options),
#            BENCH_TRACE_ARGS=... (host/bench_trace.py, e.g. --src /tmp/before --label before: time another
#            checkout's tools), BENCH_SIL_ARGS=... (host/bench_sil.py, e.g. --instructions: the instructions
#            per tick under callgrind, the figure a busy machine does not change; --repeat 9).

SIL_VARIANT ?= both
SIL_ARGS ?=
SIL_RT_SCENARIO ?= realtime-smoke
SIL_RT_TRANSPORT ?= slcan-pty
SIL_RT_DURATION ?= 10
SIL_RT_TOLERATE ?= $(SOAK_TOLERATE)
SOAK_S ?= 600
LOAD ?= 2
SOAK_TOLERATE ?= 5000
SOAK_TRANSPORT ?= slcan-tcp
SOAK_ARGS ?=
BENCH_TRACE_ARGS ?=
BENCH_SIL_ARGS ?=

.PHONY: sil sil-paper sil-realtime soak-realtime bench-sil bench-sweep bench-trace map test-sil sil-list envelope envelope-ci montecarlo figures results results-all faults-matrix

# Sweeps (host/sweep.py, sweeps/*.toml): cached under out/sweeps/<name>/cells, so a rerun only runs
# what changed (a new firmware reruns everything). JOBS=N local processes (default: all cores).
JOBS ?= 0
MC_SAMPLES ?= 500

##@ sil
sil: $(STAMP_SETUP) ## Lockstep SIL: the 90% experiment, tuned NSMC vs baselines vs paper gains (outputs in out/)
	@$(MAKE) BRIEF=1 ports-host
	$(call say,SIL,$(strip compare --variant $(SIL_VARIANT) $(SIL_ARGS)))
	$(Q)$(PY) -m host.sil compare --variant $(SIL_VARIANT) $(SIL_ARGS)

sil-paper: $(STAMP_SETUP) ## The paper's two experiments (75% set A, 90% set B) with every law, both builds (outputs in out/)
	@$(MAKE) BRIEF=1 ports-host
	$(Q)$(PY) -m host.sil compare paper --variant both --no-plots

sil-realtime: $(STAMP_SETUP) ## Two-process real-time SIL (nsm_linux + plant over slcan-pty): jitter, missed ticks (SIL_RT_TOLERATE of them not latched, as the soak)
	@$(MAKE) BRIEF=1 ports-host
	$(call say,SIL,realtime $(SIL_RT_SCENARIO) --transport $(SIL_RT_TRANSPORT) --duration $(SIL_RT_DURATION) --overruns-tolerated $(SIL_RT_TOLERATE))
	$(Q)$(PY) -m host.sil realtime $(SIL_RT_SCENARIO) --transport $(SIL_RT_TRANSPORT) --duration $(SIL_RT_DURATION) --overruns-tolerated $(SIL_RT_TOLERATE)

soak-realtime: $(STAMP_SETUP) ## Real-time soak, not CI: SOAK_S (600) s of nsm_linux + plant over SOAK_TRANSPORT (slcan-tcp) beside LOAD (2) niced busy processes: jitter, missed ticks, error over time (out/soak-realtime/soak.json)
	@$(MAKE) BRIEF=1 ports-linux
	$(call say,SOAK,realtime $(SOAK_S) s over $(SOAK_TRANSPORT) beside $(LOAD) busy processes)
	$(Q)$(PY) -m host.soak_realtime --duration $(SOAK_S) --load $(LOAD) --overruns-tolerated $(SOAK_TOLERATE) --transport $(SOAK_TRANSPORT) $(SOAK_ARGS)

bench-sil: $(STAMP_SETUP) ports-sil ## Lockstep SIL speed: ratio to 40x real time (wall and CPU time), cost per tick split, load (out/bench-sil/bench.json; BENCH_SIL_ARGS=--instructions)
	$(Q)nice -n 10 $(PY) -m host.bench_sil --json out/bench-sil/bench.json $(BENCH_SIL_ARGS)

bench-sweep: $(STAMP_SETUP) ports-sil ## Sweep throughput: cells per minute on 1 and 2 processes, interleaved (out/bench-sil/throughput.json)
	$(Q)nice -n 10 $(PY) -m host.bench_sil --throughput --repeat 3 --json out/bench-sil/throughput.json

map: $(STAMP_SETUP) ## The map: k 0.1-1.9 x payload 0-2 kg, tuned NSMC vs PD vs JT-PD, 10 s runs (sweeps/map.toml, out/sweeps/map)
	@$(MAKE) BRIEF=1 ports-sil
	$(call say,SWEEP,map: k x payload x law)
	$(Q)nice -n 10 $(PY) -m host.sweep --spec sweeps/map.toml --jobs $(JOBS) --out out/sweeps/map

bench-trace: $(STAMP_SETUP) ports-sil ## nsm-analyze / nsm-plot on a 200 MB candump trace (made in /tmp): wall time, peak memory -> out/bench/
	$(Q)nice -n 10 $(PY) -m host.bench_trace $(BENCH_TRACE_ARGS)

envelope: $(STAMP_SETUP) ## The envelope, cell by cell: k x 13 cases (3 corners) x both builds x {envelope, tuned} presets, 60 s (sweeps/envelope.toml)
	@$(MAKE) BRIEF=1 ports-sil
	$(call say,SWEEP,envelope: preset envelope vs tuned)
	$(Q)$(PY) -m host.sweep --spec sweeps/envelope.toml --grid firmware.preset=envelope,tuned --jobs $(JOBS) \
	  --out out/sweeps/envelope

envelope-ci: $(STAMP_SETUP) ## The reduced envelope of CI (sweeps/envelope-ci.toml), both presets, 12 s runs
	@$(MAKE) BRIEF=1 ports-sil
	$(Q)$(PY) -m host.sweep --spec sweeps/envelope-ci.toml --grid firmware.preset=envelope,tuned --jobs $(JOBS) \
	  --out out/sweeps/envelope-ci

montecarlo: $(STAMP_SETUP) ## Monte Carlo over the envelope: MC_SAMPLES (500) random cells x 60 s, envelope preset (sweeps/montecarlo.toml)
	@$(MAKE) BRIEF=1 ports-sil
	$(Q)$(PY) -m host.sweep --spec sweeps/montecarlo.toml --set firmware.preset=envelope --samples $(MC_SAMPLES) \
	  --jobs $(JOBS) --out out/sweeps/montecarlo

faults-matrix: $(STAMP_SETUP) ## The fault matrix (every fault type in the 90% scenario, float) as Markdown in out/faults/matrix.md
	@$(MAKE) BRIEF=1 ports-sil
	@mkdir -p out/faults
	$(Q)$(PY) -m host.sil faults matrix --quiet > out/faults/matrix.md.tmp && mv out/faults/matrix.md.tmp out/faults/matrix.md

figures: $(STAMP_SETUP) ## Rerun the cheap figures the README cites (make tune, coverage, fuzz, stm32-size/-stack/-test, bench-native, the plant check, sil-realtime) into out/figures/ (ONLY=name,... for some; ~10 min)
	$(Q)$(PY) -m host.figures $(if $(ONLY),--only $(ONLY))

RESULTS_RUNS ?= envelope montecarlo map sil sil-paper faults-matrix bench-sil bench-sweep stm32-bench-all \
                pil-compare pil-faults bench-trace soak-realtime bench-slcan-flood figures
results-all: $(STAMP_SETUP) ## Every run the results page reads (RESULTS_RUNS; several hours on 2 cores; a failed run is kept going past, -k), then make results
	@rc=0; $(MAKE) --no-print-directory -k $(RESULTS_RUNS) || rc=$$?; $(MAKE) --no-print-directory results; exit $$rc

results: $(STAMP_SETUP) ## Write docs/results.md from the runs' JSON in out/ (run make envelope / montecarlo / map / bench-sil first)
	$(Q)$(PY) -m host.results --out docs/results.md

sil-list: $(STAMP_SETUP) ## List the SIL scenarios (scenarios/*.toml)
	$(Q)$(PY) -m host.sil list

##@ tests
test-sil: $(STAMP_SETUP) ports-host ## Run the SIL tests (tests/python/test_sil_*.py)
	$(call say,PYTEST,tests/python -k sil)
	$(Q)$(PY) -m pytest tests/python -q -k "sil"
