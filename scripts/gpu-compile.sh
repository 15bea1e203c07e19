#!/usr/bin/env bash
# Kernel build cost on the device machine: for each corpus case, one sensor through
# `candela rtrace -g+ -I -ab 1 -aa 0`, twice: the first run compiles the scene's kernel
# (the driver's disk cache empty for it), the second finds it in the driver's cache.
# Prints wall seconds and candela's own "GPU kernel" line (CANDELA_VERBOSE).
#   scripts/gpu-compile.sh [CASE...]   (after gpu-check.sh has unpacked .gpu; CAP seconds per run)
set -uo pipefail
ROOT=$(pwd)
BIN=${CANDELA:-$ROOT/.gpu/bin/candela}
CORPUS=${CANDELA_CORPUS:-$ROOT/.gpu/corpus}
CAP=${CAP:-120}
CASES=${*:-"cornell_box tutorial_room room_jugs manhattan rt_mesh rt_inst rt_trans office_classic rt_mirror"}
printf "%-15s %-6s %8s  %s\n" case run wall_s "kernel"
for c in $CASES; do
  d=$CORPUS/$c; [ -d "$d" ] || { echo "$c: not carried"; continue; }
  files=$(cd "$d" && python3 -c "import tomllib;print(' '.join(tomllib.load(open('case.toml','rb'))['scene']['files']))")
  for run in cold warm; do
    s=$(date +%s.%N)
    out=$(cd "$d" && head -1 sensors_irr.pts | RAYPATH=.:../radlib CANDELA_VERBOSE=1 timeout "$CAP" "$BIN" rtrace -g+ -h -I -ab 1 -aa 0 $files 2>&1 >/dev/null); rc=$?
    e=$(date +%s.%N)
    k=$(echo "$out" | grep -o "GPU kernel: .*" | head -1)
    printf "%-15s %-6s %8.2f  %s\n" "$c" "$run" "$(python3 -c "print($e - $s)")" "${k:-rc=$rc $(echo "$out" | grep -v XDG | tail -1)}"
  done
done
