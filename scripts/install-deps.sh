#!/bin/sh
# SPDX-License-Identifier: GPL-3.0-or-later
# Installs every Debian 12 package Verdant needs to build, test, benchmark and run its demo.
# Idempotent: when everything is installed it only checks, and touches nothing.
set -eu

PACKAGES="
  cmake g++ make pkg-config
  libeigen3-dev libpcl-dev libcgal-dev pybind11-dev libgtest-dev libnanoflann-dev robin-map-dev
  libproj-dev proj-data libpng-dev libjpeg-dev libtiff-dev libtinyxml2-dev nlohmann-json3-dev
  libdxflib-dev libgdal-dev libavformat-dev libavcodec-dev libavutil-dev
  python3 python3-dev python3-numpy python3-pytest
  blender
  python3-open3d python3-ezdxf librecad poppler-utils
  ffmpeg mkvtoolnix
"

missing=""
for package in $PACKAGES; do
  status=$(dpkg-query -W -f='${Status}' "$package" 2>/dev/null || true)
  case "$status" in
    *"install ok installed"*) ;;
    *) missing="$missing $package" ;;
  esac
done

if [ -z "$missing" ]; then
  echo "install-deps: all Debian packages present"
  exit 0
fi

if [ "$(id -u)" -eq 0 ]; then
  sudo=""
elif command -v sudo >/dev/null 2>&1; then
  sudo="sudo"
else
  echo "install-deps: these packages are missing and I am not root (no sudo):$missing" >&2
  exit 1
fi

echo "install-deps: installing$missing"
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -q
# shellcheck disable=SC2086 # word splitting of the package list is intended
$sudo apt-get install -y -q --no-install-recommends $missing
