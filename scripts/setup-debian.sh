#!/usr/bin/env bash
# Installs what scage needs on a fresh Debian 12 (or Ubuntu) machine:
# the software Vulkan driver (Mesa llvmpipe/lavapipe), the Vulkan loader,
# a C toolchain, and Rust (via rustup) when cargo is missing.
# On Debian 12 it takes Mesa from bookworm-backports when reachable
# (Mesa 25 runs scage's compute kernels ~1.7x faster than bookworm's 22.3),
# and falls back to the stable Mesa otherwise. Safe to run twice.
set -euo pipefail

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive

$SUDO apt-get update
base_pkgs=(libvulkan1 ca-certificates curl build-essential pkg-config)
$SUDO apt-get install -y "${base_pkgs[@]}"

mesa_from_backports=0
if grep -q 'VERSION_CODENAME=bookworm' /etc/os-release 2>/dev/null; then
  list=/etc/apt/sources.list.d/scage-bookworm-backports.list
  if ! grep -rqs 'bookworm-backports' /etc/apt/sources.list /etc/apt/sources.list.d/; then
    echo "deb http://deb.debian.org/debian bookworm-backports main" | $SUDO tee "$list" >/dev/null
  fi
  if $SUDO apt-get update && $SUDO apt-get install -y -t bookworm-backports mesa-vulkan-drivers; then
    mesa_from_backports=1
  else
    echo "setup: bookworm-backports unavailable; using Debian 12's Mesa" >&2
  fi
fi
if [ "$mesa_from_backports" = 0 ]; then
  $SUDO apt-get install -y mesa-vulkan-drivers
fi

if ! command -v cargo >/dev/null 2>&1; then
  if [ -x "$HOME/.cargo/bin/cargo" ]; then
    echo "setup: cargo found in ~/.cargo/bin; add it to PATH (source ~/.cargo/env)" >&2
  else
    curl --proto '=https' --tlsv1.2 -sSf https://sh.rustup.rs | sh -s -- -y --profile minimal --default-toolchain 1.95.0
  fi
fi
echo "setup: done (Mesa $(dpkg-query -W -f='${Version}' mesa-vulkan-drivers))"
