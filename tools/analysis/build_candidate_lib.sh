#!/bin/sh
# Build two private float SIL libraries from the committed firmware (git HEAD, or $REV):
#   $OUT/base/libnsm_sil.so       the firmware as committed
#   $OUT/cand/libnsm_sil.so       the same with tools/analysis/candidate_ctrl.patch (env knobs NSMX_*)
# Nothing in the work tree is touched. Usage: sh tools/analysis/build_candidate_lib.sh [OUT=/tmp/envelope/lib]
set -eu
OUT=${OUT:-/tmp/envelope/lib}
REV=${REV:-929724f}  # the firmware commit the patch and the figures of docs/envelope-analysis.md are of
ROOT=$(git rev-parse --show-toplevel)
for v in base cand; do
  d=$OUT/$v/src
  rm -rf "$d"; mkdir -p "$d"
  git -C "$ROOT" archive "$REV" firmware/core firmware/ports/sil firmware/ports/common | tar -x -C "$d"
  if [ $v = cand ]; then (cd "$d/firmware/core" && patch -s nsm_ctrl.c < "$ROOT/tools/analysis/candidate_ctrl.patch" && patch -s nsm_app.c < "$ROOT/tools/analysis/candidate_app.patch"); fi
  objs=""
  for c in "$d"/firmware/core/*.c "$d/firmware/ports/sil/nsm_sil.c" "$d/firmware/ports/common/nsm_params.c"; do
    o="$d/$(basename "$c" .c).o"
    gcc -std=c11 -O2 -fPIC -I"$d/firmware/core" -c "$c" -o "$o"
    objs="$objs $o"
  done
  gcc -shared -Wl,--version-script="$d/firmware/ports/sil/nsm_sil.map" -Wl,-z,defs $objs -lm -o "$OUT/$v/libnsm_sil.so"
  echo "$OUT/$v/libnsm_sil.so ($v, firmware of $REV)"
done
