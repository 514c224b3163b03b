#!/usr/bin/env bash
# Compilers for the C evaluator and its Fortran binding (clients/c, tests/test_c_evaluator.py):
# gcc (C99, with the address/undefined-behaviour sanitizers of libasan/libubsan) and gfortran.
# Idempotent; only missing packages are installed, so a warm run takes about a second.
set -euo pipefail
PKGS=(gcc gfortran libc6-dev)
missing=()
for p in "${PKGS[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
echo "[install-c] gcc $(gcc -dumpfullversion), gfortran $(gfortran -dumpfullversion)" \
     "(${#missing[@]} installed: ${missing[*]:-none})"
