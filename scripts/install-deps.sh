#!/usr/bin/env bash
# Installs the Debian packages charsim needs to build and test, and only those that are missing.
# Idempotent and quiet when everything is present; uses sudo when not run as root.
set -euo pipefail

packages=(
  build-essential cmake pkg-config
  libeigen3-dev libyaml-cpp-dev libmujoco-dev libmujoco-samples libglfw3-dev libqhull-dev
  googletest libgtest-dev libgmock-dev libbenchmark-dev
  libcli11-dev nlohmann-json3-dev libfmt-dev
  libegl-dev libgl-dev libegl-mesa0 libgl1-mesa-dri libpng-dev xvfb xauth libassimp-dev
)

# `install-deps.sh --fuzz` adds clang and its fuzzer/sanitizer runtimes for `make fuzz`;
# `--video` adds ffmpeg for `charsim render --video` (many packages on a bare machine).
for arg in "$@"; do
  case "$arg" in
    --fuzz) packages+=(clang-14 libclang-rt-14-dev) ;;
    --video) packages+=(ffmpeg) ;;
    *) echo "install-deps: unknown option $arg (expected --fuzz or --video)" >&2; exit 2 ;;
  esac
done

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
[ ${#missing[@]} -eq 0 ] && exit 0

SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null 2>&1 || { echo "install-deps: need root or sudo to install: ${missing[*]}" >&2; exit 1; }
  SUDO="sudo"
fi
echo "install-deps: installing ${missing[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq >/dev/null
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
