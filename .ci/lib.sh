# Shared by the .ci/install-*.sh scripts (sourced, not run by .ci/run).

# apt_install_missing PKG...: apt-get install the packages that are not installed yet (nothing,
# not even `apt-get update`, when all are); sets MISSING to what was installed.
apt_install_missing() {
    MISSING=()
    local p
    for p in "$@"; do
        dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" \
            || MISSING+=("$p")
    done
    if [ "${#MISSING[@]}" -gt 0 ]; then
        DEBIAN_FRONTEND=noninteractive apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
            "${MISSING[@]}" >/dev/null
    fi
}
