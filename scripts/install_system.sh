#!/usr/bin/env bash
# Installs the Debian 12 system packages gflab needs. Idempotent: exits quickly when all is present.
#  - libusb-1.0-0: open3d's shared library links against it.
#  - mesa-vulkan-drivers (lavapipe) >= 25 from bookworm-backports + libvulkan1: SAPIEN's renderer on a CPU.
#  - libgl1, libgomp1, libegl1: runtime libraries of open3d / torch / sapien wheels.
#  - chromium: the browser the tests drive with Playwright to check `gflab view` (Playwright's own browser
#    download is not available offline).
set -euo pipefail
SUDO=""
if [ "$(id -u)" != "0" ]; then SUDO="sudo"; fi

need=()
for pkg in libusb-1.0-0 libvulkan1 libgl1 libegl1 libgomp1 vulkan-tools chromium; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
mesa_ver=$(dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null || echo "0")
mesa_major=$(echo "$mesa_ver" | sed -E 's/^([0-9]+:)?([0-9]+).*/\2/')
if [ "${#need[@]}" = "0" ] && [ "${mesa_major:-0}" -ge 25 ]; then
  echo "[gflab] system packages already installed (mesa-vulkan-drivers $mesa_ver)"
  exit 0
fi

if [ ! -f /etc/apt/sources.list.d/bookworm-backports.sources ]; then
  $SUDO tee /etc/apt/sources.list.d/bookworm-backports.sources >/dev/null <<'SRC'
Types: deb
URIs: http://deb.debian.org/debian
Suites: bookworm-backports
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
SRC
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
$SUDO apt-get install -y -qq --no-install-recommends -t bookworm-backports mesa-vulkan-drivers libvulkan1 >/dev/null
echo "[gflab] installed system packages; mesa-vulkan-drivers $(dpkg-query -W -f='${Version}' mesa-vulkan-drivers)"
