#!/usr/bin/env bash
# Fetch Unity (ThrowTheSwitch) into build/unity, never into the source tree.
# Source: the copy of Unity 2.4.3 inside Debian's cjson source package
# (tests/unity/), via apt's deb-src support in a private apt directory, so the
# machine's apt configuration is not changed. The archive is pinned by SHA-256.
# Override: UNITY_DIR=/path/to/unity (a tree with src/unity.c) skips the fetch.
set -euo pipefail
dest=${1:-build/unity}
CJSON_ORIG_SHA256=${CJSON_ORIG_SHA256:-5308fd4bd90cef7aa060558514de6a1a4a0819974a26e6ed13973c5f624c24b2}
if [ -f "$dest/src/unity.c" ]; then exit 0; fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p "$work/parts" "$work/lists/partial"
src_list=/etc/apt/sources.list.d/debian.sources
if [ -f "$src_list" ]; then
  sed 's/^Types: deb$/Types: deb-src/' "$src_list" > "$work/parts/src.sources"
elif [ -f /etc/apt/sources.list ]; then
  sed -n 's/^deb /deb-src /p' /etc/apt/sources.list > "$work/parts/src.list"
else
  echo "fetch_unity: no apt sources found; set UNITY_DIR=/path/to/unity" >&2; exit 1
fi
O="-o Dir::Etc::SourceList=/dev/null -o Dir::Etc::SourceParts=$work/parts -o Dir::State::Lists=$work/lists"
echo "fetch_unity: downloading Debian source package cjson (carries Unity 2.4.3)"
# shellcheck disable=SC2086
apt-get $O -qq update >/dev/null 2>&1 || { echo "fetch_unity: apt-get update failed (no Debian mirror reachable?); set UNITY_DIR=/path/to/unity" >&2; exit 1; }
# shellcheck disable=SC2086
(cd "$work" && apt-get $O -qq source --download-only cjson >/dev/null 2>&1)
orig=$(ls "$work"/cjson_*.orig.tar.gz | head -n 1)
sum=$(sha256sum "$orig" | cut -d' ' -f1)
if [ "$CJSON_ORIG_SHA256" != "$sum" ]; then
  echo "fetch_unity: checksum mismatch for $(basename "$orig"): got $sum, want $CJSON_ORIG_SHA256" >&2
  exit 1
fi
tar -xzf "$orig" -C "$work"
top=$(find "$work" -maxdepth 1 -type d -name 'cJSON-*' | head -n 1)
mkdir -p "$dest"
cp -r "$top/tests/unity/." "$dest/"
echo "fetch_unity: Unity $(cat "$dest/release/version.info" 2>/dev/null) in $dest ($(basename "$orig") sha256 $sum)"
