#!/usr/bin/env bash
# Issue 6's rpict goal: the largest corpus scene (rt_mesh, ~894k instanced triangles) at 512x512
# with the honeybee "medium" preset (rpict additions -ps 4 -pt .10 -pj .9), on each backend in
# BACKENDS and (if on PATH, capped by RAD_TIMEOUT seconds) Radiance's rpict. Prints wall seconds
# and the picture's mean and its relative RMS against the first backend's picture (128x128 blocks).
#   scripts/hb512.sh [CASE_DIR]   Environment: CANDELA, BACKENDS ("-g+ -g-"), RAD_TIMEOUT (300; 0 skips Radiance), OUTD.
set -uo pipefail
CASE=${1:-${CANDELA_CORPUS:-/work/shared/corpus}/rt_mesh}
BIN=${CANDELA:-candela}
BACKENDS=${BACKENDS:-"-g+ -g-"}
RAD_TIMEOUT=${RAD_TIMEOUT:-300}
SIZE=${SIZE:-512}
OUTD=${OUTD:-$(mktemp -d)}; mkdir -p "$OUTD"
HB="-ab 3 -ad 2048 -as 2048 -ar 64 -aa .2 -dj .5 -ds .25 -dt .25 -dc .5 -dr 1 -dp 256 -st .5 -lr 6 -lw .01 -ss .7 -ps 4 -pt .10 -pj .9"
cd "$CASE" || exit 1
files=$(python3 -c "import tomllib;print(' '.join(tomllib.load(open('case.toml','rb'))['scene']['files']))")
view=$(python3 -c "import tomllib;print(tomllib.load(open('case.toml','rb'))['view']['options'])")
export RAYPATH=.:../radlib${RAYPATH:+:$RAYPATH}
t() { local out=$1; shift; local s e; s=$(date +%s.%N); "$@" > "$out" 2> "$out.err"; local rc=$?; e=$(date +%s.%N); python3 -c "print('%.2f' % ($e - $s))"; return $rc; }
pics=()
for b in $BACKENDS; do
  p="$OUTD/hb${SIZE}$(echo "$b" | tr -d ' +-' )$([ "$b" = "-g+" ] && echo gpu || echo cpu).hdr"
  sec=$(t "$p" timeout "${CANDELA_TIMEOUT:-240}" "$BIN" rpict -t 5 $b $view -x $SIZE -y $SIZE $HB $files) || { echo "candela rpict $b: failed: $(tail -2 "$p.err")"; continue; }
  echo "candela rpict $b ${SIZE}x${SIZE} honeybee-medium: $sec s"; pics+=("$p")
done
if [ "$RAD_TIMEOUT" != 0 ] && command -v rpict >/dev/null && command -v oconv >/dev/null; then
  oconv $files > "$OUTD/scene.oct"
  if sec=$(t "$OUTD/radiance.hdr" timeout "$RAD_TIMEOUT" rpict -t 10 $view -x $SIZE -y $SIZE $HB "$OUTD/scene.oct"); then
    echo "Radiance rpict (1 process) ${SIZE}x${SIZE} honeybee-medium: $sec s"; pics+=("$OUTD/radiance.hdr")
  else echo "Radiance rpict: did not finish within ${RAD_TIMEOUT} s; its last progress report: $(grep -a done "$OUTD/radiance.hdr.err" | tail -1)"; fi
fi
# radcheck.py's picture reader: beside the corpus (../tools) or carried in .gpu/
if [ -z "${RADCHECK_DIR:-}" ]; then
  if [ -f "$CASE/../../tools/radcheck.py" ]; then RADCHECK_DIR=$(cd "$CASE/../../tools" && pwd); else RADCHECK_DIR=$(cd "$CASE/../.." && pwd); fi
fi
RADCHECK_DIR="$RADCHECK_DIR" python3 - "${pics[@]}" <<'PY'
import os, sys, math
sys.path.insert(0, os.environ["RADCHECK_DIR"])
from radcheck import read_hdr
def lum_rows(path):
    _, _, rows = read_hdr(path)
    return [[179 * (.265 * r + .670 * g + .065 * b) for r, g, b in row] for row in rows]
def reduce(rows, n=128):
    n = min(n, len(rows), len(rows[0]))
    h, w = len(rows), len(rows[0]); by, bx = h // n, w // n
    return [sum(rows[y*by+j][x*bx+i] for j in range(by) for i in range(bx)) / (by*bx) for y in range(n) for x in range(n)]
ims = [(p, reduce(lum_rows(p))) for p in sys.argv[1:]]
if not ims: sys.exit()
base = ims[0][1]; fl = 0.007 * sorted(base)[len(base)//2]
for p, v in ims:
    rms = math.sqrt(sum(((a-b)/max(b, fl))**2 for a, b in zip(v, base)) / len(v))
    print(f"{p.split('/')[-1]:<22} mean {sum(v)/len(v):10.3f} cd/m2  rel RMS vs {ims[0][0].split('/')[-1]}: {rms:.4f}")
PY
