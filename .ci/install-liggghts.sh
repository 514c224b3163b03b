#!/usr/bin/env bash
# Install Debian 12's LIGGGHTS 3.8.0 and build liggghts-roughcharge: LIGGGHTS with the
# roughcharge fix (clients/liggghts) and the C evaluator (clients/c).
#
# Route: Debian ships the library (`libliggghts3`), the binary (`liggghts`) and the headers
# (`libliggghts-dev`), but not the style headers that LIGGGHTS generates at build time
# (style_*.h, from `sh Make.sh style` / `sh Make.sh models` in its source). Those come from
# the upstream tarball of Debian's *source* package (the `.orig.tar.xz`), fetched with
# `apt-get source --download-only` through a deb-src entry only this script's apt calls see
# (its own sources list and lists dir; the system's apt configuration is never touched).
# Debian's patch tarball of that source package is no longer on the mirror, so
# `apt-get source` fails after the .orig is downloaded: the .orig is verified against the
# .dsc's sha256 and used alone. Nothing of LIGGGHTS is recompiled: the fix, a driver
# (LIGGGHTS' main() plus the fix's registration) and the C evaluator are compiled (~10 s) and
# linked against /usr/lib's libliggghts. Cached in $CACHE/liggghts-<hash of the .orig
# version, the sources and the flags>, so a warm run takes seconds.
#
# Idempotent; run as root on Debian 12. Prints the time of each step.
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=lib.sh
. .ci/lib.sh
REPO="$(pwd)"
CACHE_ROOT="${ROUGHCHARGE_LIGGGHTS_CACHE:-/var/cache/roughcharge}"
OUT_DIR="$REPO/clients/liggghts/build"
OUT="$OUT_DIR/liggghts-roughcharge"

t_total=$(date +%s)
step() { # step NAME START
    echo "[install-liggghts] $1: $(( $(date +%s) - $2 )) s"
}

# --- 1. binary packages -------------------------------------------------------------------------
t=$(date +%s)
PKGS=(liggghts libliggghts-dev libopenmpi-dev openmpi-bin g++ gcc make dpkg-dev xz-utils
      debian-archive-keyring)
apt_install_missing "${PKGS[@]}"
step "apt-get install (${#MISSING[@]} missing: ${MISSING[*]:-none})" "$t"

SRC_VERSION="$(dpkg-query -W -f='${source:Version}' libliggghts-dev)"
case "$SRC_VERSION" in
    3.8.0*) ;;
    *) echo "[install-liggghts] error: expected LIGGGHTS 3.8.0 (Debian 12), found $SRC_VERSION" >&2
       exit 1 ;;
esac
UPSTREAM="${SRC_VERSION%-*}"          # 3.8.0+repack1
CXXFLAGS_RC=(-std=c++11 -O3 -ffp-contract=off -Wall)  # -O3: the fix's candidate loops (IEEE-exact: no fast-math)
CFLAGS_RC=(-std=c99 -O2 -ffp-contract=off -Wall -Wextra)
HASH=$( { echo "liggghts=$SRC_VERSION"; echo "cxx=${CXXFLAGS_RC[*]} c=${CFLAGS_RC[*]}";
          sha256sum "$0" clients/c/roughcharge_table.c clients/c/roughcharge_table.h \
              clients/liggghts/src/*.cpp clients/liggghts/src/*.h; } | sha256sum | cut -c1-16)
CACHE="$CACHE_ROOT/liggghts-$HASH"
HEADERS="$CACHE_ROOT/liggghts-styles-$UPSTREAM"

# --- 2. generated style headers from the upstream source (cached per version) --------------------
t=$(date +%s)
if [ -f "$HEADERS/style_fix.h" ] && [ -f "$HEADERS/style_surface_model.h" ]; then
    step "style headers cached at $HEADERS" "$t"
else
    WORK="$HEADERS.tmp"
    rm -rf "$WORK"
    mkdir -p "$WORK/apt/lists/partial" "$WORK/apt/sources.list.d" "$WORK/download"
    echo "deb-src [signed-by=/usr/share/keyrings/debian-archive-keyring.gpg] http://deb.debian.org/debian bookworm main" \
        > "$WORK/apt/sources.list"
    APT_SRC_OPTS=(
        -o "Dir::Etc::SourceList=$WORK/apt/sources.list"
        -o "Dir::Etc::SourceParts=$WORK/apt/sources.list.d"
        -o "Dir::State::Lists=$WORK/apt/lists"
        -o "APT::Sandbox::User=root"
    )
    apt-get "${APT_SRC_OPTS[@]}" update -qq
    # fails on the missing .debian.tar.xz once the .dsc and the .orig are in
    (cd "$WORK/download" && apt-get "${APT_SRC_OPTS[@]}" source -qq --download-only \
        "liggghts=$SRC_VERSION" >/dev/null 2>&1) || true
    ORIG="$WORK/download/liggghts_${UPSTREAM}.orig.tar.xz"
    DSC="$WORK/download/liggghts_${SRC_VERSION}.dsc"
    if [ ! -f "$ORIG" ] || [ ! -f "$DSC" ]; then
        echo "[install-liggghts] error: apt-get source did not fetch $ORIG and $DSC" >&2
        exit 1
    fi
    want=$(awk '/^Checksums-Sha256:/{f=1;next} /^[^ ]/{f=0} f && $3 ~ /orig.tar.xz$/ {print $1}' "$DSC")
    have=$(sha256sum "$ORIG" | cut -d' ' -f1)
    if [ -z "$want" ] || [ "$want" != "$have" ]; then
        echo "[install-liggghts] error: $ORIG sha256 $have does not match the .dsc ($want)" >&2
        exit 1
    fi
    step "apt-get source --download-only liggghts=$SRC_VERSION (.orig verified)" "$t"

    t=$(date +%s)
    mkdir -p "$WORK/src"
    tar -xJf "$ORIG" -C "$WORK/src" --wildcards '*/src/*.h' '*/src/Make.sh' \
        '*/src/style_contact_model_user.whitelist' 2>/dev/null \
        || tar -xJf "$ORIG" -C "$WORK/src" --wildcards '*/src/*.h' '*/src/Make.sh'
    SRCDIR=$(dirname "$(find "$WORK/src" -name Make.sh -path '*/src/Make.sh' | head -1)")
    (cd "$SRCDIR" && sh Make.sh style >/dev/null 2>&1 && sh Make.sh models >/dev/null 2>&1)
    mkdir -p "$WORK/include"
    cp "$SRCDIR"/style_*.h "$WORK/include/"
    rm -rf "$HEADERS"
    mv "$WORK/include" "$HEADERS"
    rm -rf "$WORK"
    test -f "$HEADERS/style_fix.h"
    step "Make.sh style + models ($(ls "$HEADERS" | wc -l) headers)" "$t"
fi

# --- 3. liggghts-roughcharge (cached by the hash of its inputs) ----------------------------------
t=$(date +%s)
if [ -x "$CACHE/liggghts-roughcharge" ]; then
    step "liggghts-roughcharge from cache ($HASH)" "$t"
else
    BUILD="$CACHE.tmp"
    rm -rf "$BUILD"
    mkdir -p "$BUILD"
    nice -n 10 gcc "${CFLAGS_RC[@]}" -c clients/c/roughcharge_table.c -o "$BUILD/roughcharge_table.o"
    # -I order: the packaged headers first, the generated style headers after them
    nice -n 10 mpicxx "${CXXFLAGS_RC[@]}" -I/usr/include/liggghts -I"$HEADERS" -Iclients/c \
        -Iclients/liggghts/src clients/liggghts/src/main.cpp clients/liggghts/src/fix_roughcharge.cpp \
        "$BUILD/roughcharge_table.o" -lliggghts -o "$BUILD/liggghts-roughcharge"
    rm -rf "$CACHE"
    mv "$BUILD" "$CACHE"
    step "compile liggghts-roughcharge ($HASH)" "$t"
fi
mkdir -p "$OUT_DIR"
cp -f "$CACHE/liggghts-roughcharge" "$OUT.tmp" && mv -f "$OUT.tmp" "$OUT"
echo "[install-liggghts] binary: $OUT"
step "total" "$t_total"
