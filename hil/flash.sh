#!/usr/bin/env bash
# Program the STM32F405 controller board with an ELF built by
# firmware/ports/stm32f405/port.mk, then reset it.
#
#   hil/flash.sh build/stm32-float/nsmc-stm32f405.elf
#   FLASH_TOOL=pyocd hil/flash.sh ...      (pyocd from build/venv, or on PATH)
#   FLASH_TOOL=st-flash hil/flash.sh ...   (stlink-tools; writes the .bin next to the ELF)
#
# Environment:
#   FLASH_TOOL    openocd (default) | pyocd | st-flash
#   OPENOCD_CFG   OpenOCD options (default: -f interface/stlink.cfg -f target/stm32f4x.cfg)
#   PYOCD_TARGET  pyOCD target name (default: stm32f405rgtx, from the Keil.STM32F4xx_DFP pack:
#                 `pyocd pack install stm32f405rg` once; pyOCD has no built-in F405 target)
#   DRY_RUN=1     print the command instead of running it
set -euo pipefail

elf=${1:?usage: hil/flash.sh <image.elf>}
[[ -f $elf ]] || { echo "flash.sh: $elf not found (build it: make -f firmware/ports/stm32f405/port.mk stm32)" >&2; exit 2; }
tool=${FLASH_TOOL:-openocd}
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)

case $tool in
  openocd)
    # shellcheck disable=SC2206
    cfg=(${OPENOCD_CFG:--f interface/stlink.cfg -f target/stm32f4x.cfg})
    cmd=(openocd "${cfg[@]}" -c "program $elf verify reset exit")
    ;;
  pyocd)
    py=pyocd
    [[ -x $here/build/venv/bin/pyocd ]] && py=$here/build/venv/bin/pyocd
    cmd=("$py" flash --target "${PYOCD_TARGET:-stm32f405rgtx}" --format elf "$elf")
    ;;
  st-flash)
    bin=${elf%.elf}.bin
    [[ -f $bin ]] || arm-none-eabi-objcopy -O binary "$elf" "$bin"
    cmd=(st-flash --reset write "$bin" 0x08000000)
    ;;
  *)
    echo "flash.sh: FLASH_TOOL must be openocd, pyocd or st-flash (got '$tool')" >&2
    exit 2
    ;;
esac

if [[ ${DRY_RUN:-0} == 1 ]]; then
  printf '%q ' "${cmd[@]}"; echo
  exit 0
fi
command -v "${cmd[0]}" >/dev/null || { echo "flash.sh: ${cmd[0]} not installed (Debian: apt-get install openocd / stlink-tools; or FLASH_TOOL=pyocd: pyOCD is in build/venv)" >&2; exit 127; }
exec "${cmd[@]}"
