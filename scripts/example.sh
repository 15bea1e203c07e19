#!/usr/bin/env bash
# Render the bundled example, examples/room, with candela on the CPU (-g-):
#   1. rtrace -I on a 0.5 m work-plane sensor grid -> examples/room/out/sensors.txt
#      and an illuminance table (lux) on the terminal;
#   2. rpict of the view room.vf -> examples/room/out/room.hdr and room.png
#      (skipped with a note while `candela rpict` is not implemented).
# Needs scripts/setup.sh first (release build, pyradiance for RAYPATH's rayinit.cal
# and skybright.cal).  Extra arguments are passed to both renderers (e.g. -ab 3).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
. "$root/scripts/env.sh"
candela=${CANDELA:-${CARGO_TARGET_DIR:-$root/target}/release/candela}
[ -x "$candela" ] || { echo "no $candela: run scripts/setup.sh (or cargo build --release)" >&2; exit 1; }
cd "$root/examples/room"
mkdir -p out
scene="sky.rad materials.rad room.rad"
params="-ab 2 -ad 512 -as 128 -aa 0.15 -ar 64 -lw 1e-3"

echo "== candela rtrace -h -I -ov $params -g- $* $scene < sensors.pts"
start=$(date +%s.%N)
# shellcheck disable=SC2086
"$candela" rtrace -h -I -ov $params -g- "$@" $scene < sensors.pts > out/sensors.txt
end=$(date +%s.%N)
echo "illuminance at 0.8 m (lux), south wall with the window at the top, rows y = 0.5 .. 3.5 m:"
awk '{ printf "%7.0f", 179 * (0.265 * $1 + 0.670 * $2 + 0.065 * $3) } NR % 11 == 0 { print "" }' out/sensors.txt
awk -v s="$start" -v e="$end" 'END { printf "%d sensors in %.2f s -> examples/room/out/sensors.txt\n", NR, e - s }' out/sensors.txt

if "$candela" rpict -defaults >/dev/null 2>&1; then
    echo "== candela rpict -vf room.vf -x 512 -y 410 -ps 4 $params -g- $* $scene > out/room.hdr"
    # shellcheck disable=SC2086
    "$candela" rpict -vf room.vf -x 512 -y 410 -ps 4 $params -g- "$@" $scene > out/room.hdr
    "$candela" topng out/room.hdr out/room.png -e auto
    echo "picture: examples/room/out/room.hdr, examples/room/out/room.png"
else
    echo "== candela rpict is not implemented yet: no picture (this step renders out/room.hdr once it is)"
fi
