#!/usr/bin/env bash
# Installs the Debian 12 packages that building and testing roadfuse need. Does nothing when they are there.
# Arguments name extra packages to install the same way (scripts/fuzz.sh: clang and its runtimes).
set -euo pipefail

# chromium: tests/cli/report_html.sh opens report.html in it, headless (skipped without it).
packages=(g++ cmake make libeigen3-dev libopencv-dev nlohmann-json3-dev catch2 libcli11-dev
          libopenmpi-dev openmpi-bin libonnx-dev libprotobuf-dev protobuf-compiler chromium "$@")

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0

sudo=""
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { echo "setup.sh: need root or sudo to install: ${missing[*]}" >&2; exit 1; }
  sudo="sudo"
fi
echo "setup.sh: installing ${missing[*]}" >&2
$sudo apt-get update -qq
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
