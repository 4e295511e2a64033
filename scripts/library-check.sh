#!/usr/bin/env bash
# psac as a library outside its workspace: checks (or with --run builds and runs)
# scripts/outside-crate, a program that depends on psac by path and declares its own global
# allocator (the system's), with the workspace's lock file and build directory. Two global
# allocators in one program are refused while the crates are loaded, so `cargo check` shows
# it compiles; cargo hashes path dependencies by their path from the workspace root, so psac
# and the patched burn-flex with what is built on it are compiled again for this workspace
# (about 8 minutes on 2 cores for --run, less for the check).
#
#   scripts/library-check.sh [--run]
set -euo pipefail
cd "$(dirname "$0")/.."
target=${CARGO_TARGET_DIR:-$PWD/target}
case "$target" in /*) ;; *) target=$PWD/$target ;; esac
cp Cargo.lock scripts/outside-crate/Cargo.lock
start=$SECONDS
if [ "${1:-}" = "--run" ]; then
  CARGO_TARGET_DIR="$target" cargo run --quiet --manifest-path scripts/outside-crate/Cargo.toml
else
  CARGO_TARGET_DIR="$target" cargo check --quiet --manifest-path scripts/outside-crate/Cargo.toml
fi
echo "scripts/library-check.sh${1:+ $1}: passed in $((SECONDS - start)) s" >&2
