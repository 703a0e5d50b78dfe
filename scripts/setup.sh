#!/usr/bin/env bash
# Set up graspkit on a fresh Debian/Ubuntu machine (as root, or with sudo available):
# system libraries for Open3D, Mesa's software Vulkan and OSMesa, a virtual environment in .venv,
# graspkit (editable, with the test and OSMesa extras) and the example plugin package.
set -euo pipefail
cd "$(dirname "$0")/.."
SUDO=""
if [ "$(id -u)" != 0 ]; then SUDO="sudo"; fi
PKGS="libusb-1.0-0 libgl1 libegl1 libx11-6 libgomp1 libvulkan1 mesa-vulkan-drivers libosmesa6 xvfb xauth"
missing=""
for p in $PKGS; do dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"; done
if ! python3 -c "import venv, ensurepip" >/dev/null 2>&1; then missing="$missing python3-venv"; fi
if [ -n "$missing" ]; then
  echo "setup: installing system packages:$missing"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq $missing >/dev/null
fi
python3 -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "graspkit needs Python >= 3.11")'
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e ".[test,osmesa]" -e plugins/graspkit-isotropy
.venv/bin/graspkit warm
echo "setup: ready (.venv/bin/graspkit)"
