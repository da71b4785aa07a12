#!/usr/bin/env bash
# Fetch Unity (ThrowTheSwitch) into build/unity, never into the source tree.
#
# Source: the copy of Unity 2.4.3 inside Debian's cjson 1.7.15 source package
# (cjson_1.7.15.orig.tar.gz, directory tests/unity/), downloaded from a Debian
# mirror's pool and checked against a pinned SHA-256. It does not depend on the
# machine's apt configuration (deb-src entries, distribution, deb822 or one-line
# sources) and does not change it: the same file comes from any Debian mirror.
#
# Mirrors tried, in order: $DEBIAN_MIRROR (if set), the Debian mirrors of this
# machine's apt sources (/etc/apt/sources.list.d/*.sources, *.list and
# /etc/apt/sources.list: URIs ending in /debian), http://deb.debian.org/debian,
# and snapshot.debian.org (permanent, for when 1.7.15 leaves the pool).
# Downloader: curl, else wget, else apt's own /usr/lib/apt/apt-helper.
#
# Usage: fetch_unity.sh [DEST]   (default build/unity; nothing to do if DEST/src/unity.c exists)
# Override: `make UNITY_DIR=/path/to/unity ...` (a tree with src/unity.c) skips the fetch.
set -euo pipefail
dest=${1:-build/unity}
CJSON_ORIG=${CJSON_ORIG:-cjson_1.7.15.orig.tar.gz}
CJSON_ORIG_SHA256=${CJSON_ORIG_SHA256:-5308fd4bd90cef7aa060558514de6a1a4a0819974a26e6ed13973c5f624c24b2}
POOL=pool/main/c/cjson
SNAPSHOT=https://snapshot.debian.org/archive/debian/20250520T000000Z
if [ -f "$dest/src/unity.c" ]; then exit 0; fi

say() { echo "fetch_unity: $*" >&2; }

# Debian archive roots from apt's sources (deb822 "URIs:" fields and one-line "deb URI suite ..." entries)
apt_mirrors() {
    local f
    for f in /etc/apt/sources.list.d/*.sources; do
        [ -f "$f" ] && sed -n 's/^URIs:[[:space:]]*//p' "$f" | tr ' \t' '\n\n'
    done
    for f in /etc/apt/sources.list /etc/apt/sources.list.d/*.list; do
        [ -f "$f" ] && sed -n 's/^[[:space:]]*deb\(-src\)\?[[:space:]]\+\(\[[^]]*\][[:space:]]\+\)\?\([^[:space:]]\+\).*/\3/p' "$f"
    done
    return 0
}

download() { # url file
    if command -v curl >/dev/null 2>&1; then
        curl -fsSL --retry 3 --connect-timeout 20 -o "$2" "$1"
    elif command -v wget >/dev/null 2>&1; then
        wget -q --tries=3 --timeout=20 -O "$2" "$1"
    elif [ -x /usr/lib/apt/apt-helper ]; then
        /usr/lib/apt/apt-helper download-file "$1" "$2" "SHA256:$CJSON_ORIG_SHA256"
    else
        say "no downloader (curl, wget or apt-helper)"; return 1
    fi
}

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
orig="$work/$CJSON_ORIG"

mirrors=()
[ -n "${DEBIAN_MIRROR:-}" ] && mirrors+=("${DEBIAN_MIRROR%/}")
while read -r m; do
    m=${m%/}
    case "$m" in http://*/debian | https://*/debian) mirrors+=("$m") ;; esac
done < <(apt_mirrors)
mirrors+=(http://deb.debian.org/debian "$SNAPSHOT")

ok=0; tried=" "
for m in "${mirrors[@]}"; do
    case "$tried" in *" $m "*) continue ;; esac
    tried="$tried$m "
    url="$m/$POOL/$CJSON_ORIG"
    say "downloading $url (Debian's cjson source, carries Unity 2.4.3)"
    rm -f "$orig"
    if ! download "$url" "$orig"; then
        say "download failed: $url"
        continue
    fi
    sum=$(sha256sum "$orig" | cut -d' ' -f1)
    if [ "$sum" != "$CJSON_ORIG_SHA256" ]; then
        say "checksum mismatch for $url: got $sum, want $CJSON_ORIG_SHA256"
        continue
    fi
    ok=1
    break
done
if [ "$ok" != 1 ]; then
    say "could not get $CJSON_ORIG with sha256 $CJSON_ORIG_SHA256 from:${tried% }"
    say "set DEBIAN_MIRROR=http://<a Debian mirror>/debian, or use another Unity copy: make UNITY_DIR=/path/to/unity ..."
    exit 1
fi

tar -xzf "$orig" -C "$work"
top=$(find "$work" -mindepth 1 -maxdepth 1 -type d -name 'cJSON-*' | head -n 1)
if [ -z "$top" ] || [ ! -f "$top/tests/unity/src/unity.c" ]; then
    say "$CJSON_ORIG has no tests/unity/src/unity.c"; exit 1
fi
mkdir -p "$dest"
cp -r "$top/tests/unity/." "$dest/"
echo "fetch_unity: Unity $(cat "$dest/release/version.info" 2>/dev/null) in $dest ($CJSON_ORIG sha256 $sum)"
