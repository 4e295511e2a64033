#!/usr/bin/env bash
# The Python front's tests: builds the extension into a virtual environment of its own
# (PSAC_PY_VENV, default ~/.cache/psac/py-venv) with the README's install command, then runs
# `pytest python/`. The extension is built in the workspace's dev profile, reusing the
# dependencies `cargo test --workspace` built. `--sb3` also installs Stable-Baselines3 (and
# PyTorch, about 6 GB from PyPI: no CPU-only build is reachable there) and requires its test.
#
#   scripts/python-test.sh [--sb3] [pytest arguments...]
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/lib.sh
sb3=0
if [ "${1:-}" = "--sb3" ]; then
  sb3=1
  shift
fi
venv=${PSAC_PY_VENV:-${XDG_CACHE_HOME:-$HOME/.cache}/psac/py-venv}
make_venv "$venv" scripts/python-test.sh
start=$SECONDS
extras="test"
[ "$sb3" -eq 1 ] && extras="test,sb3"
# The README's install command (with the test extras).
"$venv/bin/python" -m pip install -q --disable-pip-version-check "./python[$extras]"
echo "scripts/python-test.sh: built and installed psac into $venv in $((SECONDS - start)) s" >&2
if [ "$sb3" -eq 1 ]; then
  export PSAC_REQUIRE_SB3=1
fi
# Mesa wants a private runtime directory (the software-adapter test).
private_runtime_dir
# From the repository root, as the README says (python/ itself is not on the path, so
# `import psac` is the installed package, extension included).
exec "$venv/bin/pytest" python/ "$@"
