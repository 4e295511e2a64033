# Sourced by the scripts here (not run on its own).

# The executables of the CI test build (`cargo test --workspace --no-run`, which builds the
# psac binary too: no second feature set, so no second build of burn), one "NAME PATH" line
# each: `psac` (the binary, not its unit-test harness) and `kt-<test>` for every kernels-tests
# test binary.
build_executables() {
  cargo test --workspace --no-run --message-format=json 2>/dev/null | python3 -c '
import json, sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") != "compiler-artifact" or not m.get("executable"):
        continue
    t = m["target"]
    if t["kind"] == ["bin"] and t["name"] == "psac" and not m["profile"]["test"]:
        print("psac", m["executable"])
    elif "kernels-tests" in m["package_id"] and t["kind"] == ["test"]:
        print("kt-" + t["name"], m["executable"])
'
}

# The reports' set-up: the private runtime directory Mesa wants, and in `psac` the binary to
# measure: $PSAC, else the workspace build (`cargo build --workspace`, the same build as the
# tests').
report_psac() {
  export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
  chmod 0700 "$XDG_RUNTIME_DIR"
  psac=${PSAC:-}
  if [ -z "$psac" ]; then
    cargo build --workspace --quiet
    psac=target/debug/psac
  fi
}

# CPU time so far, all of it and the hypervisor's share ("steal", the 8th field of
# /proc/stat's cpu line), as "TOTAL STEAL": on a shared VM a large share makes every absolute
# rate low, while ratios to a peer measured in the same minutes hold.
ticks() { awk '/^cpu /{print $2+$3+$4+$5+$6+$7+$8+$9, $9}' /proc/stat; }

# A Python virtual environment at $1 (created when missing; Debian keeps venv in the package
# python3-venv, installed then, as root or with sudo). $2 names the script in messages.
make_venv() {
  local venv=$1 who=$2
  [ -x "$venv/bin/python" ] && return 0
  if ! python3 -m venv "$venv" 2>/dev/null; then
    rm -rf "$venv"
    echo "$who: installing python3-venv ..." >&2
    local SUDO=""
    [ "$(id -u)" -eq 0 ] || SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq python3-venv
    python3 -m venv "$venv"
  fi
}

# A private runtime directory for Mesa: $XDG_RUNTIME_DIR where it is set and writable, else a
# fresh one; exported, mode 0700.
private_runtime_dir() {
  if [ -z "${XDG_RUNTIME_DIR:-}" ] || [ ! -w "${XDG_RUNTIME_DIR}" ]; then
    XDG_RUNTIME_DIR=$(mktemp -d)
  fi
  export XDG_RUNTIME_DIR
  chmod 0700 "$XDG_RUNTIME_DIR"
}

# The psac binary a study script runs: $PSAC, else the workspace's debug build (under
# $CARGO_TARGET_DIR when set), built first when it is missing.
psac_binary() {
  local bin=${PSAC:-${CARGO_TARGET_DIR:-target}/debug/psac}
  [ -x "$bin" ] || cargo build --quiet >&2
  echo "$bin"
}
