#!/usr/bin/env bash
# Set up a Debian/Ubuntu machine for Candela: system packages, Rust (if missing),
# Radiance 6 through the pyradiance wheel (reference binaries + library .cal files,
# used by the example's RAYPATH and by the tests), lavapipe (Mesa's software Vulkan
# driver, for the GPU tests to come), then a release build of candela.
#
#   scripts/setup.sh            everything
#   SKIP_APT=1 scripts/setup.sh  no apt-get (packages already there / not root)
set -euo pipefail
cd "$(dirname "$0")/.."

sudo=""
if [ "$(id -u)" != 0 ] && command -v sudo >/dev/null; then sudo=sudo; fi

if [ -z "${SKIP_APT:-}" ] && command -v apt-get >/dev/null; then
    if [ "$(id -u)" = 0 ] || [ -n "$sudo" ]; then
        echo "== apt-get: mesa-vulkan-drivers (lavapipe), python3, build tools"
        $sudo apt-get update -qq
        pkgs="mesa-vulkan-drivers"
        command -v python3 >/dev/null || pkgs="$pkgs python3"
        python3 -m pip --version >/dev/null 2>&1 || pkgs="$pkgs python3-pip"
        command -v cc >/dev/null || pkgs="$pkgs build-essential"
        command -v curl >/dev/null || pkgs="$pkgs curl ca-certificates"
        DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq $pkgs
    else
        echo "== not root and no sudo: skipping apt-get (need mesa-vulkan-drivers, python3-pip)" >&2
    fi
fi

if ! command -v cargo >/dev/null; then
    if [ -x "$HOME/.cargo/bin/cargo" ]; then
        export PATH=$HOME/.cargo/bin:$PATH
    else
        echo "== installing Rust with rustup (the toolchain is pinned by rust-toolchain.toml)"
        curl --proto '=https' --tlsv1.2 -sSf https://sh.rustup.rs | sh -s -- -y --profile minimal --default-toolchain none
        export PATH=$HOME/.cargo/bin:$PATH
    fi
fi

if python3 -c "import pyradiance" 2>/dev/null; then
    echo "== pyradiance already installed"
else
    echo "== pip install pyradiance (Radiance 6 binaries and library)"
    # Debian 12+ marks the system Python as externally managed: fall back to --user
    python3 -m pip install -q pyradiance ||
        python3 -m pip install -q --user --break-system-packages pyradiance
fi
. scripts/env.sh
echo "   Radiance: $RADIANCE_DIR ($(rtrace -version 2>/dev/null || echo '?'))"

echo "== cargo build --release"
cargo build --release
echo "== done: target/release/candela"
echo "   next: scripts/example.sh      (render examples/room)"
echo "         cargo test --release --workspace --no-fail-fast"
