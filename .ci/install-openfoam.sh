#!/usr/bin/env bash
# Install Debian 12's OpenFOAM v1912 and build the roughcharge cloud function object against it.
#
# Debian ships the solvers and libraries (`openfoam`, `libopenfoam`) but neither headers nor wmake.
# Both come from Debian's *source* package `openfoam`, fetched with `apt-get source` through a
# deb-src entry that only this script's apt calls see (its own sources list, lists dir and
# parts dir), so the system's apt configuration is never touched. Only `wmake` and the
# `lnInclude` header directories of the libraries the function object includes are prepared;
# nothing of OpenFOAM itself is compiled. The prepared tree is cached in $CACHE with a stamp
# file, so re-runs take seconds. Finally `wmake libso` compiles clients/openfoam/src into
# clients/openfoam/platforms/lib/libroughChargeFunctionObject.so against /usr/lib.
#
# Idempotent; run as root on Debian 12. Prints the time of each step.
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=lib.sh
. .ci/lib.sh
REPO="$(pwd)"

CACHE="${ROUGHCHARGE_OPENFOAM_CACHE:-/var/cache/roughcharge/openfoam-v1912}"
SRC="$CACHE/src"
STAMP="$CACHE/prepared.stamp"
# Libraries whose headers the function object (and the lagrangian/intermediate templates it
# instantiates) include. Changing this list invalidates the cache.
LNINCLUDE_LIBS=(
    OpenFOAM
    OSspecific/POSIX
    finiteVolume
    fileFormats
    surfMesh
    meshTools
    dynamicMesh
    dynamicFvMesh
    lagrangian/basic
    lagrangian/distributionModels
    lagrangian/intermediate
    transportModels/compressible
    thermophysicalModels/specie
    thermophysicalModels/basic
    thermophysicalModels/reactionThermo
    thermophysicalModels/radiation
    thermophysicalModels/thermophysicalProperties
    thermophysicalModels/SLGThermo
    regionModels/regionModel
    regionModels/surfaceFilmModels
)

t_total=$(date +%s)
step() { # step NAME START
    echo "[install-openfoam] $1: $(( $(date +%s) - $2 )) s"
}

# --- 1. binary packages -------------------------------------------------------------------------
t=$(date +%s)
PKGS=(openfoam openfoam-examples g++ make flex dpkg-dev libcurl4-openssl-dev xz-utils bzip2
      debian-archive-keyring)
apt_install_missing "${PKGS[@]}"
step "apt-get install (${#MISSING[@]} missing: ${MISSING[*]:-none})" "$t"

# The source package version the installed binaries were built from (binNMUs such as
# 1912.200626-1+b1 share the source 1912.200626-1): headers always match the libraries.
OF_VERSION="$(dpkg-query -W -f='${source:Version}' openfoam)"
case "$OF_VERSION" in
    1912.*) ;;
    *) echo "[install-openfoam] error: expected OpenFOAM v1912 (Debian 12), found openfoam $OF_VERSION" >&2
       exit 1 ;;
esac
STAMP_CONTENT="openfoam=$OF_VERSION libs=${LNINCLUDE_LIBS[*]} layout=2"

# --- 2. source tree: wmake + lnInclude (cached) --------------------------------------------------
t=$(date +%s)
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$STAMP_CONTENT" ] && [ -x "$SRC/wmake/wmake" ]; then
    step "source tree cached at $SRC" "$t"
else
    rm -rf "$CACHE"
    mkdir -p "$CACHE/apt/lists/partial" "$CACHE/apt/sources.list.d" "$CACHE/download"
    echo "deb-src [signed-by=/usr/share/keyrings/debian-archive-keyring.gpg] http://deb.debian.org/debian bookworm main" \
        > "$CACHE/apt/sources.list"
    APT_SRC_OPTS=(
        -o "Dir::Etc::SourceList=$CACHE/apt/sources.list"
        -o "Dir::Etc::SourceParts=$CACHE/apt/sources.list.d"
        -o "Dir::State::Lists=$CACHE/apt/lists"
        -o "APT::Sandbox::User=root"
    )
    apt-get "${APT_SRC_OPTS[@]}" update -qq
    (cd "$CACHE/download" && apt-get "${APT_SRC_OPTS[@]}" source -qq --download-only "openfoam=$OF_VERSION")
    step "apt-get source openfoam=$OF_VERSION" "$t"

    t=$(date +%s)
    # dpkg-source applies Debian's patch (hardening flags in the wmake rules), exactly as the
    # packaged libraries were built.
    dpkg-source -x "$CACHE/download/openfoam_${OF_VERSION}.dsc" "$SRC" >/dev/null
    rm -rf "$SRC/tutorials" "$SRC/applications" "$SRC/doc" "$SRC/modules" "$CACHE/download" \
        "$CACHE/apt/lists"
    step "dpkg-source -x (unpack + Debian patches)" "$t"

    t=$(date +%s)
    (
        # shellcheck source=/dev/null
        OPENFOAM_SRC="$SRC" . "$REPO/clients/openfoam/wmake-env.sh"
        "$WM_DIR/src/Allmake" >/dev/null
    )
    step "build wmake" "$t"

    t=$(date +%s)
    (
        # shellcheck source=/dev/null
        OPENFOAM_SRC="$SRC" . "$REPO/clients/openfoam/wmake-env.sh"
        for lib in "${LNINCLUDE_LIBS[@]}"; do
            wmakeLnInclude -silent "$FOAM_SRC/$lib" >/dev/null 2>&1 &
        done
        wait
    )
    step "wmakeLnInclude (${#LNINCLUDE_LIBS[@]} libraries)" "$t"
    echo "$STAMP_CONTENT" > "$STAMP"
fi

# --- 3. the function object (cached by source hash) ------------------------------------------------
t=$(date +%s)
FO_DIR="$REPO/clients/openfoam"
FO_LIB="$FO_DIR/platforms/lib/libroughChargeFunctionObject.so"
# src/rcTable links the shared C evaluator (clients/c): hash what the links point at too.
FO_HASH=$(cd "$FO_DIR" && { find -L src -type f -not -path 'src/Make/linux64*' -not -path 'src/lnInclude/*' \
              | LC_ALL=C sort | xargs sha256sum; sha256sum wmake-env.sh; echo "$STAMP_CONTENT"; } \
          | sha256sum | cut -c1-16)
FO_CACHED="$CACHE/function-object/$FO_HASH/libroughChargeFunctionObject.so"
if [ -f "$FO_CACHED" ]; then
    mkdir -p "$(dirname "$FO_LIB")"
    cp -f "$FO_CACHED" "$FO_LIB"
    step "function object from cache ($FO_HASH)" "$t"
else
    (
        # shellcheck source=/dev/null
        OPENFOAM_SRC="$SRC" . "$FO_DIR/wmake-env.sh"
        cd "$FO_DIR/src"
        wmake -s -j libso >/dev/null 2>&1 || wmake libso   # on failure: rerun verbosely
    )
    test -f "$FO_LIB"
    mkdir -p "$(dirname "$FO_CACHED")"
    cp -f "$FO_LIB" "$FO_CACHED.tmp" && mv -f "$FO_CACHED.tmp" "$FO_CACHED"
    step "wmake libso roughChargeFunctionObject ($FO_HASH)" "$t"
fi
echo "[install-openfoam] library: $FO_LIB"
step "total" "$t_total"
