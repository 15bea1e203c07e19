#!/usr/bin/env bash
# On the device machine after scripts/gpu-check.sh has unpacked (.gpu/bin, loader, wheel in /tmp/site):
# fixed vs per-frame cost of the GPU rpict sequence (N = 1, 10, 120 views) and the same with -aa 0.
set -uo pipefail
export PATH=/tmp/site/pyradiance/bin:$PATH PYTHONPATH=/tmp/site
C=$PWD/.gpu/corpus/tutorial_room
for n in 1 10 120; do
  CANDELA_AMB_STATS=1 CANDELA_RPICT_STATS=1 N=$n CANDELA=$PWD/.gpu/bin/candela BACKENDS="-g+" OUTD=/tmp/s$n bash scripts/seq-bench.sh "$C" | grep -v Radiance
  grep -E "amb passes|stats" /tmp/s$n/err.txt | tail -2 | cut -c1-260
done
N=120 CANDELA=$PWD/.gpu/bin/candela BACKENDS="-g+ -g-" OPTS="-x 128 -y 128 -ps 4 -ab 1 -ad 256 -as 64 -aa 0 -lw 1e-3" OUTD=/tmp/t bash scripts/seq-bench.sh "$C" | sed 's/$/ [-aa 0]/'
