#!/usr/bin/env bash
# Set up the llvmpipe peer benchmark: Debian's OSMesa (Mesa's llvmpipe behind the OSMesa API)
# and a Python virtual environment at bench/.venv with the pinned requirements.
# Idempotent: a second run installs nothing and takes a few seconds.
#
#   bash bench/setup.sh            # PYTHON=/path/to/python3 to pick the interpreter
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
venv="$here/.venv"
python="${PYTHON:-python3}"

say() { echo "bench/setup.sh: $*" >&2; }

# --- Debian packages -----------------------------------------------------------------------
# libosmesa6: libOSMesa.so.8 (pulls in the matching libglapi-mesa / Mesa version).
# python3-venv: only when the chosen interpreter cannot make a virtual environment with pip.
apt_pkgs=(libosmesa6)
if ! "$python" -c 'import venv, ensurepip' >/dev/null 2>&1; then
    apt_pkgs+=(python3-venv)
fi
missing=()
for p in "${apt_pkgs[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed'; then
        missing+=("$p")
    fi
done
if ((${#missing[@]})); then
    if [[ $(id -u) -eq 0 ]] && command -v apt-get >/dev/null; then
        say "installing ${missing[*]}"
        export DEBIAN_FRONTEND=noninteractive
        if ! apt-get install -y -q --no-install-recommends "${missing[@]}" >&2; then
            apt-get update -q >&2
            apt-get install -y -q --no-install-recommends "${missing[@]}" >&2
        fi
    else
        say "missing Debian packages: ${missing[*]}"
        say "install them with: sudo apt-get install --no-install-recommends ${missing[*]}"
        exit 1
    fi
fi
if ! ldconfig -p | grep -q 'libOSMesa\.so'; then
    say "libOSMesa.so is not in the linker cache (ldconfig -p); is libosmesa6 installed?"
    exit 1
fi

# --- Python virtual environment --------------------------------------------------------------
if [[ ! -x "$venv/bin/python" ]] || ! "$venv/bin/python" -c 'import sys' >/dev/null 2>&1; then
    say "creating $venv with $("$python" --version 2>&1)"
    rm -rf "$venv"
    "$python" -m venv "$venv"
fi
# Fully pinned closure; --no-deps because pyrender's own pin (PyOpenGL==3.1.0) cannot do OSMesa.
stamp="$venv/.requirements.sha256"
want="$(sha256sum "$here/requirements.txt" | cut -d' ' -f1)"
if [[ ! -f "$stamp" || "$(cat "$stamp")" != "$want" ]]; then
    say "installing bench/requirements.txt into $venv"
    "$venv/bin/python" -m pip install -q --disable-pip-version-check --no-deps -r "$here/requirements.txt" >&2
    echo "$want" > "$stamp"
fi

# --- Smoke check: an OSMesa context from the venv ------------------------------------------
PYOPENGL_PLATFORM=osmesa "$venv/bin/python" - <<'EOF'
import pyrender
from OpenGL import GL
r = pyrender.OffscreenRenderer(8, 8)
print("bench/setup.sh: ok:", GL.glGetString(GL.GL_VERSION).decode(), "/",
      GL.glGetString(GL.GL_RENDERER).decode(), "/ pyrender", pyrender.__version__)
r.delete()
EOF
