# Source this file (bash/sh) to get a minimal wmake environment that builds user libraries
# against Debian 12's packaged OpenFOAM v1912 (binaries in /usr/bin, libraries in /usr/lib,
# run-time etc/ in /usr/share/openfoam/etc) using the headers (lnInclude) and wmake prepared
# from Debian's source package by .ci/install-openfoam.sh.
#
#   OPENFOAM_SRC   prepared source tree (default /var/cache/roughcharge/openfoam-v1912/src)
#   FOAM_USER_LIBBIN  where `wmake libso` puts user libraries (default: clients/openfoam/platforms/lib)
#
# The variables mirror those Debian's debian/rules exports for its own build (linux64Gcc,
# double precision, 32-bit labels, Opt), so the compiled library is ABI compatible with
# /usr/lib/libOpenFOAM.so and /usr/lib/liblagrangianIntermediate.so.

_rc_here="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)"

export OPENFOAM_SRC="${OPENFOAM_SRC:-/var/cache/roughcharge/openfoam-v1912/src}"
export WM_PROJECT=OpenFOAM
export WM_PROJECT_VERSION=v1912
export WM_PROJECT_DIR="$OPENFOAM_SRC"
export WM_DIR="$OPENFOAM_SRC/wmake"
export WM_ARCH=linux64
export WM_COMPILER=Gcc
export WM_COMPILER_TYPE=system
export WM_COMPILER_LIB_ARCH=64
export WM_COMPILE_OPTION=Opt
export WM_LABEL_SIZE=32
export WM_LABEL_OPTION=Int32
export WM_PRECISION_OPTION=DP
export WM_OPTIONS=linux64GccDPInt32Opt
export WM_OSTYPE=POSIX
export WM_MPLIB=SYSTEMOPENMPI
export FOAM_SRC="$OPENFOAM_SRC/src"
export FOAM_ETC=/usr/share/openfoam/etc
export FOAM_LIBBIN=/usr/lib
export FOAM_USER_LIBBIN="${FOAM_USER_LIBBIN:-$_rc_here/platforms/lib}"
export PATH="$WM_DIR:$PATH"
unset _rc_here
