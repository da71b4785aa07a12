# mk/pil.mk -- processor-in-the-loop (docs/pil.md): the PIL image (mk/stm32.mk, stm32-pil) in QEMU's
# netduinoplus2 closes the loop with the pymunk arm and the emulated drives over python-can's slcan
# interface, one firmware tick per simulated millisecond (host/pil.py, host/pil_target.py).
# Included by the top-level Makefile; uses STAMP_SETUP, PY and BUILD from there.
#
# Variables: PIL_BUILD=float|fixed|both (default both), PIL_SCENARIO=tuned-90-minus,
#            PIL_DURATION= (simulated s; default the scenario's 6 s), PIL_ARGS= (extra arguments),
#            PIL_CASES= (pil-faults: matrix cases, default the drive silences, estop and the flood after it),
#            PIL_FLOOD_FRAMES=64 (pil-link-flood: foreign SLCAN lines a tick on the link).

PIL_BUILD ?= both
PIL_SCENARIO ?= tuned-90-minus
PIL_DURATION ?=
PIL_ARGS ?=
PIL_CASES ?=
PIL_FLOOD_FRAMES ?= 64

.PHONY: pil pil-fixed pil-float pil-compare pil-faults pil-link-flood

##@ pil
pil: $(STAMP_SETUP) ## PIL: the 90% scenario on the ARM image in QEMU, float and fixed (PIL_BUILD=float|fixed|both); out/pil/
	@$(MAKE) BRIEF=1 ports-sil stm32-pil
	$(Q)$(PY) -m host.pil run $(PIL_SCENARIO) --variant $(PIL_BUILD) $(if $(PIL_DURATION),--duration $(PIL_DURATION)) $(PIL_ARGS)

pil-float: ## PIL: make pil with the float image only
	@$(MAKE) --no-print-directory pil PIL_BUILD=float

pil-fixed: ## PIL: make pil with the fixed-point image only
	@$(MAKE) --no-print-directory pil PIL_BUILD=fixed

pil-compare: $(STAMP_SETUP) ## PIL: SIL vs PIL per tick (torque frames bit for bit, tracking error) -> out/pil/compare.json
	@$(MAKE) BRIEF=1 ports-sil stm32-pil
	$(Q)$(PY) -m host.pil compare $(PIL_SCENARIO) --variant $(PIL_BUILD) $(if $(PIL_DURATION),--duration $(PIL_DURATION)) $(PIL_ARGS)

pil-faults: $(STAMP_SETUP) ## PIL: fault-matrix cases (drive silences, estop, the bus flood after it; cleared over the link) on the ARM image vs the SIL -> out/pil/faults.json
	@$(MAKE) BRIEF=1 ports-sil stm32-pil
	$(Q)$(PY) -m host.pil faults --variant $(PIL_BUILD) $(if $(PIL_CASES),--cases $(PIL_CASES)) $(PIL_ARGS)

pil-link-flood: $(STAMP_SETUP) ## PIL: the link flooded (PIL_FLOOD_FRAMES=64 foreign SLCAN lines a tick, 15x a 921600-baud USART) after an estop: the image's tick, overruns, RX drops -> out/pil/link-flood.json
	@$(MAKE) BRIEF=1 ports-sil stm32-pil
	$(Q)$(PY) -m host.pil faults --cases flood-after-estop --variant $(PIL_BUILD) --duration 2.2 --no-clear --flood-frames $(PIL_FLOOD_FRAMES) $(PIL_ARGS)
