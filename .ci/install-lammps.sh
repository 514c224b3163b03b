#!/usr/bin/env bash
# Install Debian 12's LAMMPS (29 Sep 2021 Update 2, package 20220106) and build
# lmp-roughcharge: LAMMPS with `fix roughcharge` (clients/lammps) and the C evaluator
# (clients/c), for clients/lammps/case/in.box and tests/test_lammps.py.
#
# Route: Debian builds LAMMPS without its PLUGIN package (no `plugin load` in the stock
# `lmp`), so the fix cannot be loaded into /usr/bin/lmp. `liblammps-dev` ships the library
# (/usr/lib/.../liblammps.so.0, the one /usr/bin/lmp runs on) and 34 core headers; the fix
# needs only those (fix.h, atom.h, comm.h, neigh_list.h, pair.h, modify.h, ...), plus the
# declarations-only fmt/format.h of clients/lammps/src (the packaged headers include
# "fmt/format.h" without shipping it). Nothing of LAMMPS is recompiled: the fix, a driver
# (LAMMPS' main() plus the fix's registration in Modify::fix_map) and the C evaluator are
# compiled (~15 s) and linked against /usr/lib's liblammps. Cached in
# $CACHE/lammps-<hash of the package version, the sources and the flags>, so a warm run
# takes about a second.
#
# Idempotent; run as root on Debian 12. Prints the time of each step.
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=lib.sh
. .ci/lib.sh
REPO="$(pwd)"
CACHE_ROOT="${ROUGHCHARGE_LAMMPS_CACHE:-/var/cache/roughcharge}"
OUT_DIR="$REPO/clients/lammps/build"
OUT="$OUT_DIR/lmp-roughcharge"

t_total=$(date +%s)
step() { # step NAME START
    echo "[install-lammps] $1: $(( $(date +%s) - $2 )) s"
}

# --- 1. binary packages -------------------------------------------------------------------------
t=$(date +%s)
PKGS=(lammps liblammps-dev libopenmpi-dev openmpi-bin g++ gcc)
apt_install_missing "${PKGS[@]}"
step "apt-get install (${#MISSING[@]} missing: ${MISSING[*]:-none})" "$t"

VERSION="$(dpkg-query -W -f='${Version}' liblammps-dev)"
case "$VERSION" in
    20220106*) ;;
    *) echo "[install-lammps] error: expected LAMMPS 20220106 (Debian 12), found $VERSION" >&2
       exit 1 ;;
esac
# what the fix relies on, checked on the stock binary: the GRANULAR package, atom styles
# sphere and charge (hybrid), pair granular, fix wall/gran
HELP="$(lmp -h 2>/dev/null)"
for need in GRANULAR; do
    grep -q "^Installed packages:" <<<"$HELP" && \
        awk '/^Installed packages:/{f=1;next} /^List of individual/{f=0} f' <<<"$HELP" | grep -qw "$need" \
        || { echo "[install-lammps] error: lmp lacks the $need package" >&2; exit 1; }
done
for style in granular wall/gran sphere charge hybrid; do
    grep -qw -- "$style" <<<"$HELP" \
        || { echo "[install-lammps] error: lmp lacks the style $style" >&2; exit 1; }
done

CXXFLAGS_RC=(-std=c++11 -O2 -ffp-contract=off -Wall)  # IEEE-exact: no fast-math, no FMA
CFLAGS_RC=(-std=c99 -O2 -ffp-contract=off -Wall -Wextra)
HASH=$( { echo "lammps=$VERSION"; echo "cxx=${CXXFLAGS_RC[*]} c=${CFLAGS_RC[*]}";
          sha256sum "$0" clients/c/roughcharge_table.c clients/c/roughcharge_table.h \
              clients/lammps/src/*.cpp clients/lammps/src/*.h clients/lammps/src/fmt/*.h; } \
        | sha256sum | cut -c1-16)
CACHE="$CACHE_ROOT/lammps-$HASH"

# --- 2. lmp-roughcharge (cached by the hash of its inputs) ---------------------------------------
t=$(date +%s)
if [ -x "$CACHE/lmp-roughcharge" ]; then
    step "lmp-roughcharge from cache ($HASH)" "$t"
else
    BUILD="$CACHE.tmp"
    rm -rf "$BUILD"
    mkdir -p "$BUILD"
    nice -n 10 gcc "${CFLAGS_RC[@]}" -c clients/c/roughcharge_table.c -o "$BUILD/roughcharge_table.o"
    nice -n 10 mpicxx "${CXXFLAGS_RC[@]}" -I/usr/include/lammps -Iclients/lammps/src -Iclients/c \
        clients/lammps/src/main.cpp clients/lammps/src/fix_roughcharge.cpp \
        "$BUILD/roughcharge_table.o" -llammps -o "$BUILD/lmp-roughcharge"
    rm -rf "$CACHE"
    mv "$BUILD" "$CACHE"
    step "compile lmp-roughcharge ($HASH)" "$t"
fi
mkdir -p "$OUT_DIR"
cp -f "$CACHE/lmp-roughcharge" "$OUT.tmp" && mv -f "$OUT.tmp" "$OUT"
echo "[install-lammps] binary: $OUT"
step "total" "$t_total"
