#!/usr/bin/env bash
# System libraries for headless rendering: Mesa EGL (default) and OSMesa (fallback, MUJOCO_GL=osmesa).
# With --test also what the viewer smoke tests need: a virtual display (Xvfb) and ImageMagick for screenshots; and what
# the browser tests of the study server drive (tests/web): Debian's chromium and its chromedriver.
# Installs only what is missing; as root directly, otherwise through sudo when it is available.
set -euo pipefail
PKGS=(libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri libosmesa6)
if [ "${1:-}" = "--test" ]; then PKGS+=(xvfb imagemagick chromium chromium-driver); fi
if ! command -v dpkg-query >/dev/null 2>&1 || ! command -v apt-get >/dev/null 2>&1; then
  echo "cosurgeon: not a Debian/Ubuntu system; install Mesa EGL (or OSMesa) with your package manager for rendering" >&2
  exit 0
fi
missing=()
for p in "${PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
SUDO=()
if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null 2>&1; then SUDO=(sudo); else
    echo "cosurgeon: rendering needs: ${missing[*]} (run: sudo apt-get install ${missing[*]})" >&2
    exit 0
  fi
fi
echo "cosurgeon: installing ${missing[*]}" >&2
"${SUDO[@]}" apt-get update -qq
DEBIAN_FRONTEND=noninteractive "${SUDO[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
