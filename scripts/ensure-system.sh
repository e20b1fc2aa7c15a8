#!/usr/bin/env bash
# Makes sure this machine has what viewatlas needs outside Python:
#   - python3 with venv support (Debian: python3-venv),
#   - the system libraries open3d loads (libEGL, libGL, libX11, libusb-1.0).
# As root it installs what is missing with apt-get; otherwise it names the packages to install.
set -euo pipefail

missing=()
python3 -c 'import ensurepip, venv' 2>/dev/null || missing+=(python3-venv)
declare -A libs=(
  [libEGL.so.1]=libegl1
  [libGL.so.1]=libgl1
  [libX11.so.6]=libx11-6
  [libusb-1.0.so.0]=libusb-1.0-0
)
cache=$(ldconfig -p 2>/dev/null || /sbin/ldconfig -p 2>/dev/null || true)
for lib in "${!libs[@]}"; do
  grep -q "$lib" <<<"$cache" || missing+=("${libs[$lib]}")
done

[ ${#missing[@]} -eq 0 ] && exit 0

if [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "Installing system packages viewatlas needs: ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  exit 0
fi
echo "viewatlas needs these system packages; install them, then run make again: sudo apt-get install ${missing[*]}" >&2
exit 1
