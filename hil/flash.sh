#!/usr/bin/env bash
# Program the STM32F405 controller board with an ELF built by
# mk/stm32.mk, then reset it.
#
#   hil/flash.sh build/stm32-float/nsmc-stm32f405.elf
#   hil/flash.sh --dry-run build/stm32-float/nsmc-stm32f405.elf   (print the command, run nothing)
#   FLASH_TOOL=pyocd hil/flash.sh ...      (pyocd from build/venv, or on PATH)
#   FLASH_TOOL=st-flash hil/flash.sh ...   (stlink-tools; writes the .bin next to the ELF)
#
# Environment:
#   FLASH_TOOL    openocd (default) | pyocd | st-flash
#   OPENOCD_CFG   OpenOCD options (default: -f interface/stlink.cfg -f target/stm32f4x.cfg)
#   PYOCD_TARGET  pyOCD target name (default: stm32f405rgtx, from the Keil.STM32F4xx_DFP pack:
#                 `pyocd pack install stm32f405rg` once; pyOCD has no built-in F405 target)
#   DRY_RUN=1     as --dry-run
set -euo pipefail

usage() {
  cat <<'USAGE'
usage: hil/flash.sh [--dry-run] [--help] IMAGE.elf

Program the STM32F405 controller board with IMAGE.elf (built by
`make -f mk/stm32.mk stm32`), verify, and reset it.

options:
  -n, --dry-run   print the flash command and run nothing (also DRY_RUN=1);
                  with st-flash the .bin is not written either
  -h, --help      show this help and exit

environment:
  FLASH_TOOL    openocd (default) | pyocd | st-flash
  OPENOCD_CFG   OpenOCD options (default: -f interface/stlink.cfg -f target/stm32f4x.cfg)
  PYOCD_TARGET  pyOCD target (default stm32f405rgtx; `pyocd pack install stm32f405rg` once)
  DRY_RUN=1     as --dry-run

exit: 0 flashed (or printed), 2 usage error or missing ELF, 127 tool not installed,
otherwise the flash tool's status. See hil/README.md.
USAGE
}

dry=${DRY_RUN:-0}
elf=
while (($#)); do
  case $1 in
    -h | --help) usage; exit 0 ;;
    -n | --dry-run) dry=1 ;;
    --) shift; break ;;
    -*) echo "flash.sh: unknown option '$1' (see hil/flash.sh --help)" >&2; exit 2 ;;
    *)
      [[ -z $elf ]] || { echo "flash.sh: one image only (got '$elf' and '$1'; see --help)" >&2; exit 2; }
      elf=$1
      ;;
  esac
  shift
done
if (($#)); then
  [[ -z $elf && $# -eq 1 ]] || { echo "flash.sh: one image only (see --help)" >&2; exit 2; }
  elf=$1
fi
[[ -n $elf ]] || { echo "usage: hil/flash.sh [--dry-run] IMAGE.elf (see --help)" >&2; exit 2; }
[[ -f $elf ]] || { echo "flash.sh: $elf not found (build it: make -f mk/stm32.mk stm32)" >&2; exit 2; }
tool=${FLASH_TOOL:-openocd}
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)

pre=()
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
    [[ -f $bin ]] || pre=(arm-none-eabi-objcopy -O binary "$elf" "$bin")
    cmd=(st-flash --reset write "$bin" 0x08000000)
    ;;
  *)
    echo "flash.sh: FLASH_TOOL must be openocd, pyocd or st-flash (got '$tool')" >&2
    exit 2
    ;;
esac

if [[ $dry == 1 ]]; then
  if ((${#pre[@]})); then printf '%q ' "${pre[@]}"; echo; fi
  printf '%q ' "${cmd[@]}"; echo
  exit 0
fi
if ((${#pre[@]})); then "${pre[@]}"; fi
command -v "${cmd[0]}" >/dev/null || { echo "flash.sh: ${cmd[0]} not installed (Debian: apt-get install openocd / stlink-tools; or FLASH_TOOL=pyocd: pyOCD is in build/venv)" >&2; exit 127; }
exec "${cmd[@]}"
