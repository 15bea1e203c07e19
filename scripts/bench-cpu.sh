#!/usr/bin/env bash
# Reproduce docs/performance.md: candela rtrace (release, CPU, -g-) vs Radiance 6.0a rtrace
# (pyradiance, -n 2) on every corpus case's irradiance sensors, mc set; accurate set too for
# the cheap cases (cornell_box, tutorial_room).  Uses ../shared/tools/radcheck.py speed:
# Radiance runs on an octree made beforehand (untimed), candela on the .rad files with
# scene loading included.  Run it on an otherwise idle machine.
#
#   scripts/bench-cpu.sh                 all cases, mc + the accurate pair
#   scripts/bench-cpu.sh cornell_box     chosen cases (mc, plus accurate when in the pair)
#   BENCH_REPEAT=3 scripts/bench-cpu.sh  best of 3 runs per row
# Prints a markdown table (paste into docs/performance.md).
set -uo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
. "$root/scripts/env.sh"
shared=${CANDELA_SHARED:-$root/../shared}
corpus=$shared/corpus
candela=${CANDELA:-${CARGO_TARGET_DIR:-$root/target}/release/candela}
[ -x "$candela" ] || { echo "no $candela: cargo build --release" >&2; exit 1; }
command -v rtrace >/dev/null || { echo "Radiance rtrace not on PATH: scripts/setup.sh" >&2; exit 1; }
repeat=${BENCH_REPEAT:-1}
accurate_cases=" cornell_box tutorial_room "
if [ $# -gt 0 ]; then cases="$*"; else
    cases=$(for d in "$corpus"/*/case.toml; do basename "$(dirname "$d")"; done)
fi

echo "<!-- $(date -u +%Y-%m-%dT%H:%MZ), $(nproc) cores: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), candela $(git -C "$root" rev-parse --short HEAD 2>/dev/null), $(rtrace -version) -->"
echo "| case | set | sensors | Radiance rtrace -n 2 (s) | candela rtrace -g- (s) | ratio (Radiance / candela) |"
echo "|---|---|---|---|---|---|"
for c in $cases; do
    n=$(grep -c . "$corpus/$c/sensors_irr.pts")
    sets="mc"
    case "$accurate_cases" in *" $c "*) sets="mc accurate" ;; esac
    for s in $sets; do
        best_r="" best_c="" line=""
        for _ in $(seq "$repeat"); do
            line=$(python3 "$shared/tools/radcheck.py" speed "$corpus/$c" --bin "$candela rtrace" \
                   --radiance rtrace --set "$s" --opts="-g-" --ropts="-n 2" 2>/dev/null | tail -1)
            r=$(sed -n 's/.*radiance \([0-9.]*\)s candidate.*/\1/p' <<<"$line")
            k=$(sed -n 's/.*candidate \([0-9.]*\)s.*/\1/p' <<<"$line")
            [ -n "$r" ] || break
            if [ -z "$best_r" ] || awk "BEGIN{exit !($r < $best_r)}"; then best_r=$r; fi
            if [ -z "$best_c" ] || awk "BEGIN{exit !($k < $best_c)}"; then best_c=$k; fi
        done
        if [ -n "$best_r" ] && [ -n "$best_c" ]; then
            ratio=$(awk "BEGIN{printf \"%.2fx\", $best_r / $best_c}")
            echo "| $c | $s | $n | $best_r | $best_c | $ratio |"
        else
            echo "| $c | $s | $n | - | - | did not run: ${line#*: } |"
        fi
    done
done
