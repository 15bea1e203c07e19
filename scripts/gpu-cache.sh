#!/usr/bin/env bash
# Issue 7 on the device machine: the corpus accurate set (Radiance's cache settings) on the GPU
# through radcheck.py, once per level-0 group rule (CANDELA_AMB_GROUP: all = one group per
# batch, as before session 7; double = groups of 1, 1, 2, 4, ... queries in ray order), with
# the pass statistics of each run. Run after scripts/gpu-check.sh has unpacked .gpu and the
# Vulkan loader (same call or an earlier one on the same machine).
#   CASES="cornell_box office_classic" RULES="double all" bash scripts/gpu-cache.sh
set -uo pipefail
ROOT=$(pwd)
OUTD=${OUT:-/tmp/gpu-cache}; mkdir -p "$OUTD"
[ -f .gpu/bin.tar.xz ] && [ ! -d .gpu/bin ] && tar -xJf .gpu/bin.tar.xz -C .gpu
export CANDELA_CORPUS=$ROOT/.gpu/corpus RAYPATH=.:$ROOT/.gpu/corpus/radlib
export CANDELA_GPU_ADAPTER=${CANDELA_GPU_ADAPTER:-nvidia}
# generators (xform, gensky) from the pyradiance wheel that gpu-check.sh installed
[ -d /tmp/site/pyradiance/bin ] && export PATH=/tmp/site/pyradiance/bin:$PATH PYTHONPATH=/tmp/site
for c in ${CASES:-cornell_box}; do
  for g in ${RULES:-double all}; do
    CANDELA_AMB_GROUP=$g CANDELA_AMB_STATS=1 timeout "${TIMEOUT:-120}" python3 .gpu/radcheck.py rtrace "$CANDELA_CORPUS/$c" \
      --bin "$ROOT/.gpu/bin/candela rtrace" --set accurate --kind irr --opts=-g+ 2> "$OUTD/cache_${c}_$g.err" \
      | sed "s/^/[$g] /" || echo "[$g] $c accurate irr: no result (exit $?)"
    grep -h "amb passes" "$OUTD/cache_${c}_$g.err" | sed "s/^/[$g]   /"
  done
done
