#!/usr/bin/env bash
# Installs the system libraries the factory needs and pip cannot provide:
# EGL/Mesa (CPU rendering through llvmpipe), OSMesa (rendering fallback), FFmpeg (torchcodec video decoding), and
# headless Chromium with its WebDriver (the browser tests of the Prefect UI).
# Installs them with apt when running as root; otherwise prints the exact command and stops.
set -euo pipefail
packages=(ffmpeg libegl1 libegl-mesa0 libgbm1 libgl1-mesa-dri libopengl0 libosmesa6 chromium chromium-driver)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
if [ "$(id -u)" -ne 0 ]; then
  echo "Missing system packages: ${missing[*]}" >&2
  echo "Install them with:  sudo apt-get update && sudo apt-get install -y ${missing[*]}" >&2
  exit 1
fi
echo "Installing system packages: ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}" > /dev/null
