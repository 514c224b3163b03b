#!/usr/bin/env bash
# Install Yade (Debian 12: yade 2023.02a) for the Yade DEM example and tests/test_yade.py.
# Idempotent: does nothing when `yade` is already on PATH. Runs as root in CI.
# Yade runs Debian's /usr/bin/python3; the example script uses only the standard library and
# python3-numpy (pulled in by the yade package), no venv packages.
set -euo pipefail

if command -v yade >/dev/null 2>&1; then
    echo "install-yade: $(command -v yade) already present, skipping"
    exit 0
fi

export DEBIAN_FRONTEND=noninteractive
SUDO=""
if [ "$(id -u)" -ne 0 ]; then
    SUDO="sudo"
fi
# Wait for the dpkg lock instead of failing when another install step holds it.
APT_OPTS=(-o DPkg::Lock::Timeout=900)
$SUDO apt-get "${APT_OPTS[@]}" update -qq
$SUDO apt-get "${APT_OPTS[@]}" install -y -qq --no-install-recommends yade python3-numpy >/dev/null
command -v yade >/dev/null 2>&1 || { echo "install-yade: yade not on PATH after install" >&2; exit 1; }
echo "install-yade: installed $(command -v yade)"
