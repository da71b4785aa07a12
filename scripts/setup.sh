#!/usr/bin/env bash
# One-time set-up for a fresh Debian/Ubuntu machine: missing apt packages, the
# pinned Python venv, Unity. Safe to run again. Usage: setup.sh VENV UNITY_DIR PKG...
set -euo pipefail
venv=$1; unity=$2; shift 2
missing=()
for p in "$@"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: apt packages: all $# present"
else
  echo "setup: installing apt packages: ${missing[*]}"
  sudo_cmd=""; [ "$(id -u)" -eq 0 ] || sudo_cmd="sudo"
  $sudo_cmd apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
# libFuzzer's runtime must match the installed clang's major version (14 on Debian 12, 18 on Ubuntu 24.04)
if command -v clang >/dev/null 2>&1; then
  clang_major=$(clang --version | sed -n 's/.*clang version \([0-9][0-9]*\).*/\1/p' | head -n 1)
  rt="libclang-rt-${clang_major}-dev"
  if [ -n "$clang_major" ] && ! dpkg -s "$rt" >/dev/null 2>&1; then
    echo "setup: installing $rt (libFuzzer runtime of clang $clang_major)"
    sudo_cmd=""; [ "$(id -u)" -eq 0 ] || sudo_cmd="sudo"
    DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq --no-install-recommends "$rt" >/dev/null
  fi
fi
if [ ! -x "$venv/bin/python" ]; then
  echo "setup: creating Python venv in $venv"
  python3 -m venv "$venv"
fi
if cmp -s requirements.txt "$venv/.requirements.txt"; then
  echo "setup: Python venv $venv: pinned packages (requirements.txt) present"
else
  echo "setup: installing pinned Python packages (requirements.txt)"
  "$venv/bin/pip" install -q --disable-pip-version-check -r requirements.txt
  # the package itself (console scripts nsm-sil, nsm-plot, ...), built with the pinned setuptools;
  # setuptools' egg_info output (nsmc_arm.egg-info) goes to the build directory, not the source tree
  egg_cfg="$venv/.setuptools-egg-base.cfg"
  printf '[egg_info]\negg_base = %s\n' "$(cd "$(dirname "$venv")" && pwd)" > "$egg_cfg"
  DIST_EXTRA_CONFIG="$egg_cfg" "$venv/bin/pip" install -q --disable-pip-version-check --no-deps --no-build-isolation -e .
  cp requirements.txt "$venv/.requirements.txt"
fi
if [ -n "${UNITY_DIR_OVERRIDE:-}" ]; then unity=$UNITY_DIR_OVERRIDE; fi
if [ -f "$unity/src/unity.c" ]; then echo "setup: Unity in $unity"; fi
bash scripts/fetch_unity.sh "$unity"
echo "setup: done"
