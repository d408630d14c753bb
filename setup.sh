#!/usr/bin/env bash
# smallobs_lite set-up: creates (or reuses) ./.venv from environment.txt, then
#   bash setup.sh lab  [jupyter args]   opens the course (JupyterLab on notebooks/)
#   bash setup.sh test [pytest args]    runs the whole test suite, on every core
#   bash setup.sh env                   only sets up the environment
# Idempotent: a second run reinstalls nothing unless environment.txt or pyproject.toml
# changed. Environment variables: PYTHON (interpreter, default python3), SMALLOBS_VENV
# (venv folder, default ./.venv), SMALLOBS_TORCH (torch requirement, default
# torch==2.13.0; pick a CPU wheel index with PIP_EXTRA_INDEX_URL where you have one),
# SMALLOBS_TEST_WORKERS (pytest-xdist workers of the test command, default auto: one per
# core; 0: one pytest process).
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
MODE=${1:-}
[ $# -gt 0 ] && shift
case "$MODE" in
  lab|test|env) ;;
  *) echo "usage: bash setup.sh lab|test|env [args...]" >&2; exit 2 ;;
esac

PY=${PYTHON:-python3}
VENV=${SMALLOBS_VENV:-$ROOT/.venv}
TORCH_REQ=${SMALLOBS_TORCH:-torch==2.13.0}
say() { printf '[setup] %s\n' "$*" >&2; }
die() { printf '[setup] ERROR: %s\n' "$*" >&2; exit 1; }
as_root() { if [ "$(id -u)" = 0 ]; then "$@"; elif command -v sudo >/dev/null && sudo -n true 2>/dev/null; then sudo "$@"; else return 1; fi; }
apt_install() {
  command -v apt-get >/dev/null || return 1
  as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -q "$@" >/dev/null 2>&1 && return 0
  as_root apt-get update -q >/dev/null 2>&1 || return 1
  as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -q "$@" >/dev/null 2>&1
}

command -v "$PY" >/dev/null || die "no '$PY' found: install Python 3.10 or newer (sudo apt-get install -y python3)"
"$PY" - <<'EOF' || die "Python 3.10 or newer is needed (found $("$PY" --version 2>&1))"
import sys; sys.exit(0 if sys.version_info >= (3, 10) else 1)
EOF

# 1. The virtual environment. Debian's python3 lacks ensurepip until python3-venv is
#    installed; without root, virtualenv from pip does the same job.
if [ ! -x "$VENV/bin/python" ]; then
  say "creating virtual environment $VENV"
  if ! "$PY" -m venv "$VENV" >/dev/null 2>&1; then
    rm -rf "$VENV"
    pyver=$("$PY" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')
    if apt_install "python$pyver-venv" || apt_install python3-venv; then
      "$PY" -m venv "$VENV" || die "python3 -m venv still fails after installing python3-venv"
    elif "$PY" -m pip install --user -q virtualenv >/dev/null 2>&1 && "$PY" -m virtualenv -q "$VENV"; then
      :
    else
      rm -rf "$VENV"
      die "cannot create a virtual environment. Fix: sudo apt-get install -y python3-venv"
    fi
  fi
fi
VPY="$VENV/bin/python"

# 2. Packages, only when the requirement files changed since the last successful install.
STAMP="$VENV/.smallobs_stamp"
WANT=$(cat "$ROOT/environment.txt" "$ROOT/pyproject.toml" | "$VPY" -c 'import hashlib,sys; print(hashlib.sha256(sys.stdin.buffer.read()).hexdigest())')
if [ "$(cat "$STAMP" 2>/dev/null || true)" != "$WANT" ] || ! "$VPY" -c 'import smallobs_lite' >/dev/null 2>&1; then
  # --no-compile, then one compileall on every core below: pip compiles each package's
  # bytecode on one core (101 s against about 91 s for this set-up on 2 cores, measured).
  PIP=("$VPY" -m pip install --progress-bar off -q --disable-pip-version-check --no-compile)
  start=$(date +%s)
  # torch first, by exact version: an unpinned torch would pull a multi-GB CUDA build.
  if ! "$VPY" -c 'import torch' >/dev/null 2>&1; then
    say "installing $TORCH_REQ"
    "${PIP[@]}" "$TORCH_REQ" || die "could not install $TORCH_REQ"
  fi
  say "installing environment.txt (first time: a few minutes)"
  "${PIP[@]}" -r "$ROOT/environment.txt" || die "pip could not install environment.txt"
  # Editable install: notebooks import the package from any working directory.
  "${PIP[@]}" --no-deps -e "$ROOT" || die "pip could not install the smallobs_lite package"
  "$VPY" -c 'import smallobs_lite.course.environment as e; e.configure_jupyterlab()' \
    || die "could not write the JupyterLab settings into $VENV"
  # The bytecode pip would have written, on every core (so that a read-only, shared venv
  # does not compile on every import). torch ships a file for Python 3.12+ that pip skips
  # just the same. A failure costs only speed: it is reported, and set-up goes on.
  SITE=$("$VPY" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
  if ! "$VPY" -m compileall -q -j 0 -x 'py312_intrinsics\.py$' "$SITE" >"$VENV/.compileall.log" 2>&1; then
    say "warning: some bytecode was not precompiled (imports compile it instead): see $VENV/.compileall.log"
  fi
  echo "$WANT" > "$STAMP"
  say "environment ready in $(( $(date +%s) - start )) s ($(du -sh "$VENV" 2>/dev/null | cut -f1))"
fi

# 3. Open3D links libusb-1.0. The package preloads the copy shipped by libusb-package;
#    if even that fails, try the system package, else say the one command that fixes it.
if ! "$VPY" -c 'import smallobs_lite; smallobs_lite.import_open3d()' >/dev/null 2>&1; then
  say "Open3D does not import; trying the system library libusb-1.0"
  apt_install libusb-1.0-0 || true
  "$VPY" -c 'import smallobs_lite; smallobs_lite.import_open3d()' \
    || die "Open3D cannot load. Fix: sudo apt-get install -y libusb-1.0-0"
fi

# 4. The browser test drives Debian's chromium (never a downloaded browser): install it
#    when we can; without it that one test fails and names the command.
if [ "$MODE" = test ] && ! command -v chromium >/dev/null 2>&1; then
  say "installing Debian's chromium for the browser test"
  apt_install chromium || say "could not install chromium: sudo apt-get install -y chromium"
fi

# 5. The cross-CPU test runs the generator on an emulated CPU without AVX2 (qemu's user
#    mode): install it when we can; without it that one test fails and names the command.
if [ "$MODE" = test ] && [ "$(uname -m)" = x86_64 ] && ! command -v qemu-x86_64 >/dev/null 2>&1; then
  say "installing qemu-user for the cross-CPU test"
  apt_install qemu-user || say "could not install qemu-user: sudo apt-get install -y qemu-user"
fi

cd "$ROOT"
case "$MODE" in
  env) say "environment ready: $VENV" ;;
  lab)
    # The training chapters' data, made once here (progress bar) so no notebook cell waits.
    "$VPY" -m smallobs_lite course-data || die "could not generate the course data"
    extra=()
    # JupyterLab refuses to start as root (containers, cloud machines) without this flag.
    [ "$(id -u)" = 0 ] && extra+=(--allow-root)
    exec "$VENV/bin/jupyter" lab --notebook-dir="$ROOT/notebooks" "${extra[@]}" "$@" ;;
  test)
    workers=${SMALLOBS_TEST_WORKERS:-auto}
    [ "$workers" = 0 ] && exec "$VPY" -m pytest "$@"
    # One worker per core (pytest-xdist) or SMALLOBS_TEST_WORKERS; idle workers take
    # waiting tests from a busy one. The notebooks are put first (tests/conftest.py).
    exec "$VPY" -m pytest -n "$workers" --dist worksteal "$@" ;;
esac
