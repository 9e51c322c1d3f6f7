#!/usr/bin/env bash
# Install the secured DDS stack into a separate virtual environment (default .venv-secure).
#
# The PyPI cyclonedds wheel has no DDS Security. Debian bookworm's Cyclone DDS 0.10.2 ships the
# security plugins (authentication, access control, cryptography); cyclonedds-python 0.10.2 is
# built here from its PyPI sdist against it. The project is installed into the same venv
# (editable), so `.venv-secure/bin/wadc` and `.venv-secure/bin/python -m pytest` use it. The
# plain install (.venv, PyPI wheel) is untouched and stays the default.
#
# Idempotent: re-running checks the state and does only what is missing.
#
# Usage: scripts/install-secure-dds.sh [VENV_DIR]
#   WADC_SECURE_EXTRAS  pip extras of the project to install (default "test"); "" for none.
#   WADC_SECURE_MINIMAL=1  install the project with --no-deps plus only what wadc_ros needs
#                          (faster; enough for the DDS-level security tests).
set -euo pipefail
cd "$(dirname "$0")/.."
REPO="$(pwd)"
VENV="${1:-$REPO/.venv-secure}"
PY="${PYTHON:-python3}"
CYCLONE_VERSION="0.10.2"
EXTRAS="${WADC_SECURE_EXTRAS-test}"
t0=$(date +%s)
log() { echo "[install-secure-dds] $*"; }

# 1. Debian's Cyclone DDS with the security plugins, headers and the IDL compiler.
need_apt=0
for pkg in libddsc0debian cyclonedds-dev cyclonedds-tools; do
    if ! dpkg-query -W -f='${Status} ${Version}\n' "$pkg" 2>/dev/null \
        | grep -q "install ok installed ${CYCLONE_VERSION}"; then
        need_apt=1
    fi
done
if [ "$need_apt" = 1 ]; then
    SUDO=""
    [ "$(id -u)" = 0 ] || SUDO="sudo"
    log "apt: installing libddsc0debian cyclonedds-dev cyclonedds-tools ${CYCLONE_VERSION}"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends \
        libddsc0debian cyclonedds-dev cyclonedds-tools gcc libc6-dev >/dev/null
fi
MULTIARCH="$(gcc -print-multiarch 2>/dev/null || dpkg-architecture -qDEB_HOST_MULTIARCH)"
LIBDIR="/usr/lib/${MULTIARCH}"
PLUGINS="${LIBDIR}/libddsc0debian"
for f in "$LIBDIR/libddsc.so" "$PLUGINS/libdds_security_auth.so" \
    "$PLUGINS/libdds_security_ac.so" "$PLUGINS/libdds_security_crypto.so"; do
    [ -e "$f" ] || { log "missing $f after the apt install"; exit 1; }
done

# 2. A CYCLONEDDS_HOME in the layout cyclonedds-python's build looks for (include/, bin/,
#    lib/libddsc.so); Debian's multiarch layout puts the library in lib/<triplet>/.
HOME_DIR="$VENV/cyclonedds-home"
mkdir -p "$VENV"
mkdir -p "$HOME_DIR/lib"
ln -sfn /usr/include "$HOME_DIR/include"
ln -sfn /usr/bin "$HOME_DIR/bin"
for lib in "$LIBDIR"/libddsc.so* "$LIBDIR"/libcycloneddsidl.so* "$PLUGINS"/libdds_security_*.so; do
    ln -sfn "$lib" "$HOME_DIR/lib/$(basename "$lib")"
done

# 3. The venv.
if [ ! -x "$VENV/bin/python" ]; then
    log "creating $VENV with $($PY --version)"
    "$PY" -m venv "$VENV"
fi
# Keep git and ruff (which honours .gitignore files) out of the venv, as Python >= 3.13 does.
[ -f "$VENV/.gitignore" ] || echo "*" >"$VENV/.gitignore"
VPY="$VENV/bin/python"
"$VPY" -m pip install -q --upgrade pip setuptools wheel >/dev/null

# 4. cyclonedds-python from the sdist, against Debian's library (skipped if already built so).
built_ok() {
    "$VPY" - "$LIBDIR" <<'EOF' 2>/dev/null
import sys
from importlib.metadata import version
import cyclonedds.__library__ as lib
assert version("cyclonedds") == "0.10.2", version("cyclonedds")
assert str(lib.library_path).startswith(sys.argv[1]) or "cyclonedds-home" in str(lib.library_path)
EOF
}
if built_ok; then
    log "cyclonedds ${CYCLONE_VERSION} already built against Debian's libddsc"
else
    log "building cyclonedds ${CYCLONE_VERSION} from the sdist"
    CYCLONEDDS_HOME="$HOME_DIR" "$VPY" -m pip install -q --force-reinstall --no-deps \
        --no-binary cyclonedds --no-cache-dir "cyclonedds==${CYCLONE_VERSION}"
    CYCLONEDDS_HOME="$HOME_DIR" "$VPY" -m pip install -q "typing-inspect>=0.6" "rich-click" \
        >/dev/null 2>&1 || true
fi

# 5. The project (editable), keeping the cyclonedds just built.
CONSTRAINT="$VENV/cyclonedds-constraint.txt"
echo "cyclonedds==${CYCLONE_VERSION}" >"$CONSTRAINT"
if [ "${WADC_SECURE_MINIMAL:-0}" = 1 ]; then
    log "installing the project (minimal: wadc_ros dependencies only)"
    "$VPY" -m pip install -q --no-deps -e "$REPO"
    "$VPY" -m pip install -q -c "$CONSTRAINT" numpy rosbags mcap mcap-ros2-support cryptography \
        pytest pytest-timeout
else
    spec="$REPO"
    [ -n "$EXTRAS" ] && spec="$REPO[$EXTRAS]"
    log "installing the project ($spec)"
    "$VPY" -m pip install -q -c "$CONSTRAINT" -e "$spec" cryptography
fi

# 6. Check: the security plugins load (a participant with a bogus Security section fails to
#    start, one without starts; the plugin libraries are found).
"$VPY" - "$PLUGINS" <<'EOF'
import sys
from importlib.metadata import version
from pathlib import Path
import cyclonedds.__library__ as lib
import cyclonedds.domain  # noqa: F401
plugins = Path(sys.argv[1])
for name in ("auth", "ac", "crypto"):
    assert (plugins / f"libdds_security_{name}.so").exists(), name
print(f"[install-secure-dds] cyclonedds {version('cyclonedds')} using {lib.library_path}")
EOF
if ! "$VPY" -c "import wadc_ros._security as s; s.require_secure_stack()"; then
    log "the secured stack does not work (see above)"
    exit 1
fi
log "done in $(( $(date +%s) - t0 )) s: $VENV"
