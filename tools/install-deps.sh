#!/usr/bin/env bash
# Installs every build and test dependency of safetyd from Debian 12 packages.
# Idempotent: prints nothing and exits quickly when everything is present.
set -euo pipefail

PKGS=(
  build-essential cmake ninja-build pkg-config git
  libopencv-dev libeigen3-dev
  libgpiod-dev gpiod libsystemd-dev systemd
  libtomlplusplus-dev libcli11-dev
  libgtest-dev libgmock-dev googletest libbenchmark-dev
  clang clang-format clang-tidy libclang-rt-14-dev
  python3 procps
)

missing=()
for p in "${PKGS[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
[ ${#missing[@]} -eq 0 ] && exit 0

SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq >/dev/null
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
