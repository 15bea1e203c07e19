#!/usr/bin/env bash
# The gates issues 6 and 7 still need on a card, in one device call (after scripts/gpu-pack.sh
# here; carry .gpu .gl .whl). Each part has its own timeout and writes one file under $OUT
# (at most 8 files come back), so a call cut short keeps what finished:
#   compile.txt  house_pool's kernel build, cold and cached (scripts/gpu-compile.sh)
#   render.log   the GPU-vs-CPU render tests, house_pool's included
#   passes.log   the cache-in-passes tests one at a time, each with its exit status
#   radcheck.txt house_pool's accurate set and picture on the GPU (radcheck.py, -g+)
#   presets.txt  Radiance's defaults and the honeybee presets on the GPU (scripts/presets-check.py)
#   env.txt      card, driver, start and end times
#   run(carry=[".gpu", ".gl", ".whl"], command="OUT=$OUT bash scripts/gpu-gates.sh")
# Parts and subsets: PARTS="render presets" (default all), RENDER_FILTER=office_classic (test
# names), PRESETS="office_classic:low cornell_box:low" (case:preset).
set -uo pipefail
ROOT=$(pwd)
OUTD=${OUT:-/tmp/gpu-gates}; mkdir -p "$OUTD"
{ date -u; nvidia-smi -L 2>&1; nvidia-smi --query-gpu=driver_version --format=csv,noheader 2>&1; } > "$OUTD/env.txt"
# unpacks .gpu, the Vulkan loader and the pyradiance wheel (no stage runs)
STAGES=none OUT=/tmp/gates-setup bash scripts/gpu-check.sh > /dev/null 2>&1   # (SKIP_GL=1 off the card)
NV=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
[ -f $NV ] && export VK_DRIVER_FILES=${VK_DRIVER_FILES:-$NV}
export CANDELA_GPU_ADAPTER=${CANDELA_GPU_ADAPTER:-nvidia} CANDELA_CORPUS=$ROOT/.gpu/corpus CANDELA_FULL_GPU=1
export PATH=/tmp/site/pyradiance/bin:$PATH PYTHONPATH=/tmp/site RAYPATH=.:$ROOT/.gpu/corpus/radlib
B=$ROOT/.gpu/bin
on() { case " ${PARTS:-compile render passes radcheck presets} " in *" $1 "*) return 0;; *) return 1;; esac; }

on compile && CANDELA=$B/candela CAP=${COMPILE_CAP:-150} timeout 320 bash scripts/gpu-compile.sh house_pool > "$OUTD/compile.txt" 2>&1
echo "compile done $(date -u +%T)" >> "$OUTD/env.txt"
on render && timeout "${RENDER_TIMEOUT:-300}" "$B/test_render" ${RENDER_FILTER:-} --test-threads "${TEST_THREADS:-8}" > "$OUTD/render.log" 2>&1; echo "render exit $? $(date -u +%T)" >> "$OUTD/env.txt"
if on passes; then
  : > "$OUTD/passes.log"
  for t in gpu_samples_match_cpu passes_cornell_box gpu_lookups_match_host gpu_lookups_match_host_in_serial_order; do
    timeout "${PASSES_TIMEOUT:-150}" "$B/test_passes" --exact "$t" --nocapture >> "$OUTD/passes.log" 2>&1
    echo "== $t: exit $?" >> "$OUTD/passes.log"
  done
fi
echo "passes done $(date -u +%T)" >> "$OUTD/env.txt"
if on radcheck; then
  : > "$OUTD/radcheck.txt"
  CANDELA_AMB_STATS=1 timeout "${RADCHECK_TIMEOUT:-240}" python3 .gpu/radcheck.py rtrace "$CANDELA_CORPUS/house_pool" --bin "$B/candela rtrace" \
    --set accurate --kind irr --opts=-g+ >> "$OUTD/radcheck.txt" 2>&1 || echo "(exit $?)" >> "$OUTD/radcheck.txt"
  timeout 120 python3 .gpu/radcheck.py rpict "$CANDELA_CORPUS/house_pool" --bin "$B/candela rpict" --opts=-g+ >> "$OUTD/radcheck.txt" 2>&1 || echo "(exit $?)" >> "$OUTD/radcheck.txt"
fi
echo "radcheck done $(date -u +%T)" >> "$OUTD/env.txt"
if on presets; then
  : > "$OUTD/presets.txt"
  for cp in ${PRESETS:-office_classic:low tutorial_room:defaults tutorial_room:low tutorial_room:medium cornell_box:defaults cornell_box:low}; do
    set -- ${cp/:/ }
    RADCHECK=$ROOT/.gpu/radcheck.py timeout 150 python3 scripts/presets-check.py "$CANDELA_CORPUS/$1" "$2" --bin "$B/candela rtrace" --opts=-g+ --rn "${PRESET_RN:-16}" \
      >> "$OUTD/presets.txt" 2>&1 || echo "$1 $2: (exit $?)" >> "$OUTD/presets.txt"
  done
fi
date -u >> "$OUTD/env.txt"
cat "$OUTD/env.txt" "$OUTD/compile.txt" 2>/dev/null
grep -h "test result\|FAILED\|panicked\|^== " "$OUTD/render.log" "$OUTD/passes.log" 2>/dev/null
cat "$OUTD/radcheck.txt" "$OUTD/presets.txt" 2>/dev/null | grep -v "^amb passes"
