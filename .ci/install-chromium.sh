#!/usr/bin/env bash
# A real browser for the web page and /docs test (tests/test_browser.py): Debian's chromium and
# its chromedriver, driven by selenium (pip, the 'dev' extra) with these binaries only, nothing
# downloaded at run time. Idempotent; only missing packages are installed.
set -euo pipefail
# shellcheck source=lib.sh
. "$(dirname "$0")/lib.sh"
PKGS=(chromium chromium-driver fonts-dejavu-core)
apt_install_missing "${PKGS[@]}"
echo "[install-chromium] $(chromium --version 2>/dev/null | head -1), $(chromedriver --version | head -1)" \
     "(${#MISSING[@]} installed: ${MISSING[*]:-none})"
