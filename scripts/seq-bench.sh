#!/usr/bin/env bash
# The glare-analysis workload: N hemispherical fisheye views (view direction
# rotated 360/N degrees per frame about +Z) rendered in one run with `-S`,
# the scene loaded once, by candela on each backend in BACKENDS and by
# Radiance's rpict (if on PATH). Prints one line per run: wall seconds.
#   scripts/seq-bench.sh [CASE_DIR]        (default: the corpus tutorial_room)
# Environment: CANDELA (binary, default candela on PATH), N (120), BACKENDS ("-g-" ; e.g. "-g+ -g-"),
# OPTS (render options), OUTD (frames; default a temporary folder).
set -uo pipefail
CASE=${1:-${CANDELA_CORPUS:-/work/shared/corpus}/tutorial_room}
BIN=${CANDELA:-candela}
N=${N:-120}
BACKENDS=${BACKENDS:-"-g-"}
OPTS=${OPTS:-"-x 128 -y 128 -ps 4 -ab 1 -ad 256 -as 64 -aa 0.2 -ar 64 -lw 1e-3"}
OUTD=${OUTD:-$(mktemp -d)}
mkdir -p "$OUTD"
cd "$CASE" || exit 1
files=$(python3 -c "import tomllib;print(' '.join(tomllib.load(open('case.toml','rb'))['scene']['files']))")
export RAYPATH=.:../radlib${RAYPATH:+:$RAYPATH}
python3 - "$N" > "$OUTD/views.txt" <<'PY'
import math, sys
n = int(sys.argv[1])
for k in range(n):
    a = 2 * math.pi * k / n
    print(f"rvu -vth -vp 3.145377 1.5 1.2 -vd {math.cos(a):.6f} {math.sin(a):.6f} 0 -vu 0 0 1 -vh 180 -vv 180")
PY
t() { local s e; s=$(date +%s.%N); "$@" < "$OUTD/views.txt" 2> "$OUTD/err.txt"; local rc=$?; e=$(date +%s.%N); python3 -c "print('%.2f' % ($e - $s))"; return $rc; }
for b in $BACKENDS; do
  rm -f "$OUTD"/c*.hdr
  sec=$(t "$BIN" rpict $b -S 1 -o "$OUTD/c%03d.hdr" $OPTS $files) || { echo "candela rpict $b: failed: $(tail -2 "$OUTD/err.txt")"; continue; }
  echo "candela rpict $b -S, $N views, one run: $sec s ($(ls "$OUTD"/c*.hdr | wc -l) frames)"
done
if command -v rpict >/dev/null && command -v oconv >/dev/null; then
  oconv $files > "$OUTD/scene.oct" 2>/dev/null
  rm -f "$OUTD"/r*.hdr
  sec=$(t rpict -S 1 -o "$OUTD/r%03d.hdr" $OPTS "$OUTD/scene.oct") && echo "Radiance rpict -S, $N views, one run: $sec s ($(ls "$OUTD"/r*.hdr | wc -l) frames)"
fi
