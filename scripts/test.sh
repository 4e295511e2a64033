#!/usr/bin/env bash
# The test command: installs what a fresh Debian machine lacks for the tests, then runs
# `cargo test --workspace` and, on a whole run, the Python front's `pytest python/`
# (scripts/python-test.sh). The kernel tests run on Mesa's software Vulkan adapter (lavapipe:
# mesa-vulkan-drivers, libvulkan1), the float64 cross-checks on python3, and the TensorBoard
# and Optuna tests on those packages from PyPI (in a virtual environment); the Rust
# toolchain itself comes from rustup (see the README's Install section).
#
#   scripts/test.sh [cargo test arguments...]      e.g. scripts/test.sh --test plan (Rust only)
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/lib.sh

need=()
for pkg in mesa-vulkan-drivers libvulkan1 python3; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
if [ "${#need[@]}" -gt 0 ]; then
  if ! command -v apt-get >/dev/null; then
    echo "scripts/test.sh: the tests need ${need[*]} (Debian package names: Mesa's lavapipe" \
      "Vulkan driver, the Vulkan loader, python3), and this machine has no apt-get:" \
      "install their equivalents, then run cargo test --workspace" >&2
    exit 1
  fi
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null; then
      SUDO="sudo"
    else
      echo "scripts/test.sh: the tests need ${need[*]}; run as root or install them:" \
        "apt-get install -y ${need[*]}" >&2
      exit 1
    fi
  fi
  echo "scripts/test.sh: installing ${need[*]} ..." >&2
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}"
fi
command -v cargo >/dev/null || {
  echo "scripts/test.sh: cargo not found: install Rust with rustup (https://rustup.rs)" >&2
  exit 1
}

# The Python packages the tests drive for real (TensorBoard's reader, Optuna), from PyPI into a
# virtual environment of their own (PSAC_TEST_VENV, default ~/.cache/psac/test-venv), which
# the tests reach as PSAC_PYTHON. Its packages are checked, and installed only when missing.
venv=${PSAC_TEST_VENV:-${XDG_CACHE_HOME:-$HOME/.cache}/psac/test-venv}
make_venv "$venv" scripts/test.sh
if ! "$venv/bin/python" -c "import tensorboard, optuna" 2>/dev/null; then
  echo "scripts/test.sh: installing tensorboard and optuna from PyPI into $venv ..." >&2
  start=$SECONDS
  "$venv/bin/python" -m pip install -q --disable-pip-version-check "tensorboard>=2.14" "optuna>=3.6"
  echo "scripts/test.sh: installed in $((SECONDS - start)) s" >&2
fi
export PSAC_PYTHON="$venv/bin/python"

# Mesa wants a private runtime directory.
private_runtime_dir
cargo test --workspace "$@"
# The Python front (python/): built into a virtual environment of its own and tested with
# pytest, on a whole run (no arguments) or with PSAC_PYTHON_TESTS=1.
if [ "$#" -eq 0 ] || [ "${PSAC_PYTHON_TESTS:-}" = "1" ]; then
  scripts/python-test.sh
fi
# On a whole run, the library's documentation builds with no warning (every public item
# documented, every link resolved); `cargo test` above already built the examples.
if [ "$#" -eq 0 ]; then
  start=$SECONDS
  RUSTDOCFLAGS="-D warnings" cargo doc --no-deps --workspace --quiet
  echo "scripts/test.sh: cargo doc --no-deps --workspace (warnings as errors) passed in $((SECONDS - start)) s" >&2
  # A crate outside the workspace that links psac and declares its own allocator compiles.
  scripts/library-check.sh
  # The house: no module imports one that imports it, no production file over 500 lines, no
  # function over 120.
  python3 scripts/import_cycles.py | tail -1
  python3 scripts/sizes.py
fi
