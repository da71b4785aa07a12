# mk/stm32.mk -- build of the STM32F405 controller board (sources: firmware/ports/stm32f405/).
#
# A GNU make fragment: the top-level Makefile includes it; it also works alone
# from the repository root:  make -f mk/stm32.mk stm32
# Output: one "  CC  file.o" line per object (mk/quiet.mk); V=1 shows the commands.
#
# Targets (all prefixed stm32-; size/stack/flash are recipe-less aliases):
#   stm32            ELF + .bin of every variant (float, fixed)
#   stm32-float      build/stm32-float/nsmc-stm32f405.{elf,bin,map}
#   stm32-fixed      build/stm32-fixed/...  (-DNSM_FIXED=1, -mfloat-abi=soft: no FPU at all)
#   stm32-size       flash and RAM use of each variant (arm-none-eabi-size)
#   stm32-stack      worst-case stack of the interrupt paths (.su files + call graph; tools/stm32/stack_depth.py)
#   stm32-flash      program a board: FLASH_TOOL=openocd (default) | pyocd | st-flash
#   stm32-qemu       run STM32_VARIANT in qemu-system-arm -M netduinoplus2 (Ctrl-A X quits)
#   stm32-test       the STM32 pytest files (SVD, images, SPSC ring, QEMU boot, tick cost)
#   stm32-bench      instructions and estimated cycles per tick in unicorn (tools/stm32/bench_tick.py,
#                    cycle model tools/stm32/cycles.py; image: build/stm32-<v>/bench/)
#   stm32-bench-all  stm32-bench of float (M4F), fixed (M4, no FPU) and fixed-m3 (Cortex-M3), with
#                    --profile 100; writes out/stm32-bench/<v>.json (make results)
#   stm32-bench-elf-<v>  just the benchmark image of variant <v> (float, fixed, fixed-m3)
#   stm32-pil        the PIL images of both variants (docs/pil.md): the board image with can.c
#                    swapped for can_pil.c (SLCAN on USART2, one tick per host clock frame)
#   stm32-pil-<v>    build/stm32-<v>/pil/nsmc-stm32f405-pil.elf (v = float, fixed)
#   stm32-clean      remove build/stm32-*
# Variables (override on the command line):
#   BUILD=build            output root (build/stm32-<variant>/)
#   ARM_CC=arm-none-eabi-gcc  cross compiler (size/objcopy/objdump from the same prefix)
#   STM32_VARIANT=float    variant for stm32-flash / stm32-qemu / stm32-bench (stm32-bench also: fixed-m3)
#   STM32_DEFS=            extra -D options (board_config.h macros, e.g. -DNSM_STM32_CAN_PINS=1)
#   STM32_OPT=-O2          optimisation level
#   BENCH_ARGS=            extra bench_tick.py options for stm32-bench (e.g. --profile 100)
#   FLASH_TOOL=openocd     openocd | pyocd | st-flash
#   OPENOCD_CFG=-f interface/stlink.cfg -f target/stm32f4x.cfg
#   PYOCD_TARGET=stm32f405rgtx (needs `pyocd pack install stm32f405rg` once)
#   QEMU=qemu-system-arm   PY=build/venv/bin/python (stm32-test, stm32-bench)
# Linked: the port's sources plus every firmware/core/*.c (the application is
# firmware/core/nsm_app.c); --gc-sections drops what the image does not use.

STM32_MK := $(lastword $(MAKEFILE_LIST))
include $(dir $(STM32_MK))quiet.mk

ifeq ($(.DEFAULT_GOAL),)
.DEFAULT_GOAL := stm32
endif

BUILD ?= build
ARM_CC ?= arm-none-eabi-gcc
PY ?= $(BUILD)/venv/bin/python
QEMU ?= qemu-system-arm
STM32_VARIANT ?= float
STM32_DEFS ?=
# -O2: at -O3 the benchmark image's nsm_app_init returned NSM_ERR_CONFIG on 7fea6d5's tree (to be found out;
# docs/ports.md, "Checking the model")
STM32_OPT ?= -O2
FLASH_TOOL ?= openocd
OPENOCD_CFG ?= -f interface/stlink.cfg -f target/stm32f4x.cfg
PYOCD_TARGET ?= stm32f405rgtx

STM32_PREFIX := $(patsubst %gcc,%,$(ARM_CC))
STM32_SIZE := $(STM32_PREFIX)size
STM32_OBJCOPY := $(STM32_PREFIX)objcopy
STM32_OBJDUMP := $(STM32_PREFIX)objdump

STM32_DIR := firmware/ports/stm32f405
STM32_TOOLS := tools/stm32
STM32_CORE_DIR := firmware/core
STM32_VARIANTS := float fixed
# fixed-m3: the fixed-point core for a Cortex-M3 (no DSP extension, no FPU), benchmark image only
STM32_BENCH_VARIANTS := $(STM32_VARIANTS) fixed-m3
STM32_IMAGE := nsmc-stm32f405

STM32_PORT_SRC := $(STM32_DIR)/startup.c $(STM32_DIR)/main.c $(STM32_DIR)/clock.c $(STM32_DIR)/gpio.c \
                  $(STM32_DIR)/can.c $(STM32_DIR)/log.c $(STM32_DIR)/hal.c $(STM32_DIR)/flash_store.c
STM32_CORE_SRC := $(wildcard $(STM32_CORE_DIR)/*.c)
STM32_SRC := $(STM32_PORT_SRC) $(STM32_CORE_SRC)
# The PIL image (processor-in-the-loop in QEMU, docs/pil.md): the same objects, can.c swapped for
# can_pil.c, plus the SLCAN codec the host ports share.
STM32_PIL_SRC := $(filter-out $(STM32_DIR)/can.c,$(STM32_SRC)) $(STM32_DIR)/can_pil.c firmware/ports/common/slcan.c

STM32_WARN := -std=c11 -Wall -Wextra -Werror -pedantic -Wdouble-promotion -Wconversion -Wshadow
STM32_CPU_float := -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard
STM32_CPU_fixed := -mcpu=cortex-m4 -mthumb -mfloat-abi=soft
# -mslow-flash-data: constants from MOVW/MOVT, not literal pools: an F103-class flash has no data cache, so
# every literal load waits its wait states (the F405's ART caches them: there literal pools are cheaper)
STM32_CPU_fixed-m3 := -mcpu=cortex-m3 -mthumb -mfloat-abi=soft -mslow-flash-data
STM32_VDEFS_float :=
STM32_VDEFS_fixed := -DNSM_FIXED=1
STM32_VDEFS_fixed-m3 := -DNSM_FIXED=1
STM32_CFLAGS = $(STM32_WARN) $(STM32_OPT) -g3 -ffunction-sections -fdata-sections -fno-common \
               -fstack-usage -fcallgraph-info=su -MMD -MP \
               -I$(STM32_DIR) -I$(STM32_CORE_DIR) $(STM32_DEFS)
STM32_LDFLAGS = --specs=nano.specs -nostartfiles -T$(STM32_DIR)/stm32f405.ld -Wl,--gc-sections \
                -Wl,--no-warn-rwx-segments

.PHONY: stm32 stm32-float stm32-fixed $(foreach v,$(STM32_BENCH_VARIANTS),stm32-bench-elf-$(v)) stm32-size stm32-stack \
        stm32-flash stm32-qemu stm32-test stm32-bench stm32-bench-all stm32-clean size stack flash \
        stm32-pil $(foreach v,$(STM32_VARIANTS),stm32-pil-$(v))

##@ board
stm32: $(foreach v,$(STM32_VARIANTS),stm32-$(v)) ## STM32F405: build the float and fixed images (ELF + .bin)

# $(1) = variant: objects and the benchmark image (every variant, fixed-m3 included)
define stm32_bench_rules
$(BUILD)/stm32-$(1)/obj/%.o: %.c $(STM32_MK)
	@mkdir -p $$(@D)
	$(call say_obj,CC,$$@)
	$(Q)$(ARM_CC) $$(STM32_CPU_$(1)) $$(STM32_VDEFS_$(1)) $$(STM32_CFLAGS) -c $$< -o $$@

# Benchmark image: bench/bench_main.c + the same core objects as the board image.
$(BUILD)/stm32-$(1)/bench/nsmc-bench.elf: $(BUILD)/stm32-$(1)/obj/$(STM32_DIR)/bench/bench_main.o \
    $$(patsubst %.c,$(BUILD)/stm32-$(1)/obj/%.o,$(STM32_CORE_SRC)) $(STM32_DIR)/stm32f405.ld
	@mkdir -p $$(@D)
	$(call say,LD,$$@)
	$(Q)$(ARM_CC) $$(STM32_CPU_$(1)) $$(STM32_LDFLAGS) -Wl,-u,bench_tick -Wl,-u,bench_housekeeping -Wl,-u,bench_state -Wl,-u,bench_fault \
	  -Wl,-u,bench_ctrl_copy -Wl,-u,bench_ctrl_step -Wl,-u,bench_path_setup -Wl,-u,bench_path_reconfigure \
	  -Wl,-u,bench_path_scan_setup -Wl,-u,bench_path_scan_step -Wl,-u,bench_path_apply_scanned \
	  $$(filter %.o,$$^) -lm -o $$@

stm32-bench-elf-$(1): $(BUILD)/stm32-$(1)/bench/nsmc-bench.elf

-include $$(patsubst %.c,$(BUILD)/stm32-$(1)/obj/%.d,$(STM32_SRC) $(STM32_DIR)/can_pil.c firmware/ports/common/slcan.c) \
  $(BUILD)/stm32-$(1)/obj/$(STM32_DIR)/bench/bench_main.d
endef
$(foreach v,$(STM32_BENCH_VARIANTS),$(eval $(call stm32_bench_rules,$(v))))

# $(1) = variant: the board image (float, fixed)
define stm32_variant_rules
STM32_OUT_$(1) := $(BUILD)/stm32-$(1)
STM32_OBJ_$(1) := $$(patsubst %.c,$(BUILD)/stm32-$(1)/obj/%.o,$(STM32_SRC))
STM32_ELF_$(1) := $(BUILD)/stm32-$(1)/$(STM32_IMAGE).elf

$$(STM32_ELF_$(1)): $$(STM32_OBJ_$(1)) $(STM32_DIR)/stm32f405.ld
	$(call say,LD,$$@)
	$(Q)$(ARM_CC) $$(STM32_CPU_$(1)) $$(STM32_LDFLAGS) -Wl,-Map=$(BUILD)/stm32-$(1)/$(STM32_IMAGE).map \
	  $$(STM32_OBJ_$(1)) -lm -o $$@

$(BUILD)/stm32-$(1)/$(STM32_IMAGE).bin: $$(STM32_ELF_$(1))
	$(call say,OBJCOPY,$$@)
	$(Q)$(STM32_OBJCOPY) -O binary $$< $$@

stm32-$(1): $(BUILD)/stm32-$(1)/$(STM32_IMAGE).bin

# The PIL image: the board image's objects and link line, can.o replaced by can_pil.o + slcan.o.
$(BUILD)/stm32-$(1)/pil/$(STM32_IMAGE)-pil.elf: $$(patsubst %.c,$(BUILD)/stm32-$(1)/obj/%.o,$(STM32_PIL_SRC)) \
    $(STM32_DIR)/stm32f405.ld
	@mkdir -p $$(@D)
	$(call say,LD,$$@)
	$(Q)$(ARM_CC) $$(STM32_CPU_$(1)) $$(STM32_LDFLAGS) -Wl,-Map=$(BUILD)/stm32-$(1)/pil/$(STM32_IMAGE)-pil.map \
	  $$(filter %.o,$$^) -lm -o $$@

stm32-pil-$(1): $(BUILD)/stm32-$(1)/pil/$(STM32_IMAGE)-pil.elf
endef
$(foreach v,$(STM32_VARIANTS),$(eval $(call stm32_variant_rules,$(v))))

STM32_ELFS := $(foreach v,$(STM32_VARIANTS),$(BUILD)/stm32-$(v)/$(STM32_IMAGE).elf)

stm32-size: stm32 ## STM32F405: flash/RAM use per variant (text+data in flash; data+bss in SRAM; CCM)
	@for v in $(STM32_VARIANTS); do \
	  elf=$(BUILD)/stm32-$$v/$(STM32_IMAGE).elf; \
	  $(STM32_SIZE) -A $$elf | awk -v v=$$v ' \
	    $$1==".isr_vector"||$$1==".text"||$$1==".ARM.exidx"||$$1==".ARM.extab" {fl+=$$2} \
	    $$1==".data" {fl+=$$2; ram+=$$2} $$1==".bss" {ram+=$$2} $$1==".stack" {st=$$2} \
	    $$1==".ccm_bss" {ccm+=$$2} \
	    END {printf "stm32-%-5s flash %6d B (%.1f%% of the 768 KiB image area)  sram %6d B = data+bss %d + stack %d (%.1f%% of 128 KiB)  ccm %d B\n", \
	         v, fl, 100*fl/786432, ram+st, ram, st, 100*(ram+st)/131072, ccm}'; \
	done
	@$(STM32_SIZE) -B $(STM32_ELFS)

stm32-stack: stm32 ## STM32F405: worst-case stack depth of the interrupt paths (from .su + call graph)
	@for v in $(STM32_VARIANTS); do \
	  echo "== stm32-$$v"; \
	  python3 $(STM32_TOOLS)/stack_depth.py --elf $(BUILD)/stm32-$$v/$(STM32_IMAGE).elf \
	    --su-dir $(BUILD)/stm32-$$v/obj --objdump $(STM32_OBJDUMP) --variant $$v || exit 1; \
	done

stm32-flash: stm32-$(STM32_VARIANT) ## STM32F405: program a board (FLASH_TOOL=openocd|pyocd|st-flash, STM32_VARIANT=float|fixed)
	FLASH_TOOL=$(FLASH_TOOL) OPENOCD_CFG="$(OPENOCD_CFG)" PYOCD_TARGET=$(PYOCD_TARGET) \
	  bash hil/flash.sh $(BUILD)/stm32-$(STM32_VARIANT)/$(STM32_IMAGE).elf

stm32-qemu: stm32-$(STM32_VARIANT) ## STM32F405: boot the image in QEMU (netduinoplus2), serial on stdio
	$(QEMU) -M netduinoplus2 -kernel $(BUILD)/stm32-$(STM32_VARIANT)/$(STM32_IMAGE).elf \
	  -nographic -icount shift=0,sleep=off

stm32-test: stm32 ## STM32F405: pytest of the register header (SVD), the images, the QEMU boot, the tick cost
	$(call say,PYTEST,tests/python/test_stm32_*.py)
	$(Q)$(PY) -m pytest -q tests/python/test_stm32_svd.py tests/python/test_stm32_build.py tests/python/test_stm32_qemu.py \
	  tests/python/test_stm32_spsc.py tests/python/test_stm32_bench.py tests/python/test_stm32_cycles.py

stm32-bench: stm32-bench-elf-$(STM32_VARIANT) ## STM32F405: instructions and estimated cycles per control tick in unicorn (STM32_VARIANT=float|fixed|fixed-m3)
	$(Q)$(PY) $(STM32_TOOLS)/bench_tick.py --variant $(STM32_VARIANT) $(BENCH_ARGS) \
	  --elf $(BUILD)/stm32-$(STM32_VARIANT)/bench/nsmc-bench.elf

stm32-bench-all: $(foreach v,$(STM32_BENCH_VARIANTS),stm32-bench-elf-$(v)) ## STM32F405: instructions and estimated cycles per tick of the three builds (float M4F, fixed M4, fixed Cortex-M3); JSON in out/stm32-bench/ for make results
	@set -e; for v in $(STM32_BENCH_VARIANTS); do \
	  $(PY) $(STM32_TOOLS)/bench_tick.py --variant $$v --elf $(BUILD)/stm32-$$v/bench/nsmc-bench.elf \
	    --profile 100 --json out/stm32-bench/$$v.json $(BENCH_ARGS); echo; done

stm32-pil: $(foreach v,$(STM32_VARIANTS),stm32-pil-$(v)) ## STM32F405: the PIL images (board image, can.c swapped for SLCAN on USART2; docs/pil.md)

stm32-clean: ## STM32F405: remove build/stm32-*
	rm -rf $(BUILD)/stm32-*

size: stm32-size ## Alias of stm32-size
stack: stm32-stack ## Alias of stm32-stack
flash: stm32-flash ## Alias of stm32-flash
