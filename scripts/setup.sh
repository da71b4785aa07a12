#!/usr/bin/env bash
# One-time set-up for a fresh Debian/Ubuntu machine: missing apt packages, the
# pinned Python venv, Unity. Safe to run again. Usage: setup.sh VENV UNITY_DIR PKG...
set -euo pipefail
venv=$1; unity=$2; shift 2
missing=()
for p in "$@"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing apt packages: ${missing[*]}"
  sudo_cmd=""; [ "$(id -u)" -eq 0 ] || sudo_cmd="sudo"
  $sudo_cmd apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
if [ ! -x "$venv/bin/python" ]; then
  echo "setup: creating Python venv in $venv"
  python3 -m venv "$venv"
fi
if ! cmp -s requirements.txt "$venv/.requirements.txt"; then
  echo "setup: installing pinned Python packages (requirements.txt)"
  "$venv/bin/pip" install -q --disable-pip-version-check -r requirements.txt
  # the package itself (console scripts nsm-sil, nsm-plot, ...), built with the pinned setuptools
  "$venv/bin/pip" install -q --disable-pip-version-check --no-deps --no-build-isolation -e .
  cp requirements.txt "$venv/.requirements.txt"
fi
if [ -n "${UNITY_DIR_OVERRIDE:-}" ]; then unity=$UNITY_DIR_OVERRIDE; fi
bash scripts/fetch_unity.sh "$unity"
echo "setup: done"
