#!/usr/bin/env bash
# Compilers for the C evaluator and its Fortran binding (clients/c, tests/test_c_evaluator.py):
# gcc (C99, with the address/undefined-behaviour sanitizers of libasan/libubsan) and gfortran.
# Idempotent; only missing packages are installed, so a warm run takes about a second.
set -euo pipefail
# shellcheck source=lib.sh
. "$(dirname "$0")/lib.sh"
PKGS=(gcc gfortran libc6-dev)
apt_install_missing "${PKGS[@]}"
echo "[install-c] gcc $(gcc -dumpfullversion), gfortran $(gfortran -dumpfullversion)" \
     "(${#MISSING[@]} installed: ${MISSING[*]:-none})"
