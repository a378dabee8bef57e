#!/usr/bin/env bash
# Installs what the project needs on a fresh Debian 12 machine (as root):
# LIGGGHTS 3.8, Open MPI, VTK 9, GoogleTest, and the Python package (curl and
# xz-utils fetch and unpack the LIGGGHTS source for tools/build_into_liggghts.sh).
# Idempotent: skips what is already there.
set -euo pipefail
APT_PACKAGES=(liggghts libliggghts-dev liggghts-doc libopenmpi-dev openmpi-bin
              libvtk9-dev libgtest-dev cmake g++ make curl xz-utils)
missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "installing: ${missing[*]}"
  SUDO=""; [[ $(id -u) -ne 0 ]] && SUDO=sudo
  $SUDO apt-get update -qq
  # --no-install-recommends: liggghts recommends paraview, whose dependencies
  # conflict with libvtk9-dev on Debian 12.
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# (Re)install the Python package in editable mode unless this checkout's copy
# is the one Python already imports.
installed="$(cd / && python3 -c 'import lbmdem, os; print(os.path.realpath(lbmdem.__file__))' 2>/dev/null || true)"
if [[ "$installed" != "$(realpath "$REPO/scripts/lbmdem/__init__.py")" ]]; then
  python3 -m pip install -q --disable-pip-version-check -e "$REPO[test]"
fi
