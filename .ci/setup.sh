#!/usr/bin/env bash
# Create (or reuse) the CI/development venv at .venv and install auv_ppsmc into it.
#
#   bash .ci/setup.sh            # idempotent; a no-op (well under a second) when up to date
#   PYTHON=python3.12 bash .ci/setup.sh
#
# What gets installed: the package, non-editable, with the extras
#   pip-ros  the pinned ROS 2 Jazzy wheels from PyPI (rclpy 7.1.6 + Fast DDS, common_interfaces)
#   test     pytest, pytest-timeout, pytest-xdist, flake8, rosbags, mcap-ros2-support,
#            hypothesis, colcon-common-extensions, ros-jazzy-ament-package and setuptools<80
#            (colcon needs it below 80), and the bluerov2 extra (pymavlink), so that the
#            BlueROV2 driver is tested
#   cluster  dask[distributed], optuna, tqdm (montecarlo --scheduler, tune; their tests)
# all listed in setup.py (one place for every dependency).
#
# The installer: uv (from PyPI, put into the venv with pip) installs the same packages as pip
# in a tenth of the time (measured: 6 s against 65 s on a fresh machine); pip does it instead
# where uv cannot be had or fails, or with AUV_PPSMC_INSTALLER=pip. uv reads no pip.conf: it
# installs from PyPI (or from UV_INDEX_URL / UV_EXTRA_INDEX_URL if set).
#
# Which code the tests run (the scheme, and why it is safe):
#   * pytest is started from the repo root as `.venv/bin/python -m pytest`, and pytest.ini has
#     `pythonpath = .`, so `import auv_ppsmc` in a test imports the SOURCE tree.
#   * The installed copy (.venv/lib/.../auv_ppsmc, console scripts in .venv/bin, data files in
#     .venv/share/auv_ppsmc, the ament index marker) serves subprocesses and share/ lookups.
#   * This script keeps the two identical: it hashes the package sources (auv_ppsmc/, config/,
#     launch/, resource/, setup.py, setup.cfg, package.xml) and reinstalls (--no-deps, a few
#     seconds) whenever the hash changes; dependencies are reinstalled only when setup.py changes.
#   Non-editable because `pip install -e` installs no data_files (no share/auv_ppsmc/config, no
#   ament index entry), which would make the venv differ from a real install.
#   The build runs from a temporary copy, so no build/ or *.egg-info is left in the tree (a
#   stale build/lib would otherwise leak deleted modules into the wheel).
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."
PYTHON=${PYTHON:-python3}
VENV=.venv
PIP=("$VENV/bin/python" -m pip --disable-pip-version-check --no-input -q)
export PIP_NO_INPUT=1

say() { echo "setup.sh: $*" >&2; }

create_venv() {
    say "creating $VENV with $("$PYTHON" --version 2>&1)"
    rm -rf "$VENV"
    if ! "$PYTHON" -m venv "$VENV" 2>/dev/null; then
        # Debian without python3-venv has no ensurepip: bootstrap pip with the machine's pip.
        "$PYTHON" -m venv --without-pip "$VENV"
        "$PYTHON" -m pip --disable-pip-version-check -q --python "$VENV/bin/python" install pip
    fi
    "${PIP[@]}" install --upgrade pip
}

package_paths() {
    local p
    for p in setup.py setup.cfg package.xml resource auv_ppsmc config launch; do
        if [ -e "$p" ]; then echo "$p"; fi
    done
}

source_hash() {
    mapfile -t paths < <(package_paths)
    find "${paths[@]}" -type f ! -path '*/__pycache__/*' ! -name '*.pyc' -print0 \
        | LC_ALL=C sort -z | xargs -0 sha256sum | sha256sum | cut -d' ' -f1
}

deps_hash() {
    cat "$VENV/pyvenv.cfg" setup.py \
        | sha256sum | cut -d' ' -f1
}

# Install from a temporary copy of the package files; "$@" are extra pip arguments.
# (pip always reinstalls a package given as a local directory; uv is told to.)
install_package() {
    local spec=$1 tmp
    shift
    tmp=$(mktemp -d)
    TMP_DIRS+=("$tmp")
    mapfile -t paths < <(package_paths)
    cp -r "${paths[@]}" "$tmp/"
    find "$tmp" -name __pycache__ -prune -exec rm -rf {} +
    pip_install --no-build-isolation "$@" "$tmp$spec" -- --reinstall-package auv-ppsmc
}

# uv when it can be had (see the top), else pip. pip_install ARGS... [-- UV_ONLY_ARGS...]
UV=()
use_uv() {
    [ "${AUV_PPSMC_INSTALLER:-uv}" = uv ] || return 1          # 1: pip asked for
    [ -x "$VENV/bin/uv" ] || "${PIP[@]}" install uv >/dev/null 2>&1 || return 2
    UV=("$VENV/bin/uv" pip install --quiet --python "$VENV/bin/python")
}
pip_install() {
    local args=() uv_args=()
    while [ $# -gt 0 ] && [ "$1" != -- ]; do args+=("$1"); shift; done
    if [ $# -gt 0 ]; then shift; uv_args=("$@"); fi
    if [ ${#UV[@]} -gt 0 ]; then
        if "${UV[@]}" "${args[@]}" "${uv_args[@]}"; then return 0; fi
        say "uv failed: installing with pip"
    fi
    "${PIP[@]}" install "${args[@]}"
}

TMP_DIRS=()
cleanup() { if [ ${#TMP_DIRS[@]} -gt 0 ]; then rm -rf "${TMP_DIRS[@]}"; fi; }
trap cleanup EXIT

if ! "$VENV/bin/python" -S -c '' >/dev/null 2>&1; then
    create_venv
fi

DEPS_STAMP=$VENV/.auv_ppsmc-deps
SRC_STAMP=$VENV/.auv_ppsmc-src
want_deps=$(deps_hash)
want_src=$(source_hash)
have_deps=$(cat "$DEPS_STAMP" 2>/dev/null || true)
have_src=$(cat "$SRC_STAMP" 2>/dev/null || true)

# numba's kernels: compiled once here, for the installed copy (the console scripts and the
# launcher's nodes) and for the source tree (the tests), instead of in every node at its start.
# The two compile at the same time (one process each: a compile uses one core).
warm_kernels() {
    say "compiling the numba kernels (installed copy and source tree, in parallel)"
    (cd "${TMPDIR:-/tmp}" && "$OLDPWD/$VENV/bin/python" -m auv_ppsmc.core.warm) &
    local installed=$!
    "$VENV/bin/python" -m auv_ppsmc.core.warm
    wait "$installed"
}

if [ "$want_deps" != "$have_deps" ]; then
    say "installing auv_ppsmc with its dependencies (a fresh machine: under a minute)"
    # Build tools first: the package is built with --no-build-isolation against these.
    use_uv || case $? in
        1) say "AUV_PPSMC_INSTALLER=${AUV_PPSMC_INSTALLER}: installing with pip" ;;
        *) say "uv not available: installing with pip" ;;
    esac
    pip_install 'setuptools<80' wheel
    install_package '[pip-ros,test,cluster]'
    warm_kernels
    echo "$want_src" > "$SRC_STAMP"
    echo "$want_deps" > "$DEPS_STAMP"
elif [ "$want_src" != "$have_src" ]; then
    say "sources changed: reinstalling auv_ppsmc"
    use_uv || true
    install_package '' --no-deps
    warm_kernels
    echo "$want_src" > "$SRC_STAMP"
fi
