#!/usr/bin/env bash
# One-call GPU check, prepared here (no Rust and no network on the GPU machines):
#
#   scripts/gpu-check.sh          build (the CI test build), pack .gpu/psac-gpu.tar.xz (psac and
#                                 the kernels-tests binaries, stripped), fetch the Vulkan loader
#                                 into .gl/, and print the one command to run on a GPU machine
#   scripts/gpu-check.sh --here   the same, then run that command's half here on the software
#                                 adapter (short budgets), so the packed half is known to work
#   scripts/gpu-check.sh --here-only   that half alone, on the archive already packed
#
# The GPU half is scripts/gpu-run.sh: it unpacks the archive, confirms the adapter is a real
# GPU, runs the kernels-tests binaries, `psac bench --json`, `psac bench pso`, the PyTorch SAC
# peer on that GPU beside psac's learner, and two-minute D-SAC and P-SAC trainings on the
# device path, and writes one results archive to $OUT (about 5 minutes on an H100).
set -euo pipefail
cd "$(dirname "$0")/.."
here=false pack=true
case "${1:-}" in
  --here) here=true ;;
  --here-only) here=true pack=false ;; # the GPU half here on the archive already packed
  "") ;;
  *) echo "usage: scripts/gpu-check.sh [--here | --here-only]" >&2; exit 2 ;;
esac
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/tmp/psac-ci-target}"
limit=$((60 << 20))
# shellcheck source=scripts/lib.sh
. scripts/lib.sh

if $pack; then
echo "building (cargo test --workspace --no-run) ..." >&2
exes=$(build_executables)
[ -n "$exes" ] || { echo "the build listed no executables" >&2; exit 1; }

stage=$(mktemp -d)
trap 'rm -rf "$stage"' EXIT
mkdir -p "$stage/psac-gpu/bin"
while read -r name path; do
  strip --strip-debug -o "$stage/psac-gpu/bin/$name" "$path"
done <<<"$exes"
cp benches/peers/sac_torch.py "$stage/psac-gpu/"
git rev-parse --short HEAD >"$stage/psac-gpu/COMMIT" 2>/dev/null || echo unknown >"$stage/psac-gpu/COMMIT"
echo "packing $(ls "$stage/psac-gpu/bin" | wc -l) binaries ($(du -sh "$stage/psac-gpu/bin" | cut -f1) stripped) ..." >&2
mkdir -p .gpu
# One xz stream with a dictionary larger than any binary: the binaries share most of their
# code (psac's library and burn), so each after the first costs little.
tar -C "$stage" -cf - psac-gpu | xz -9e --lzma2=dict=256MiB -T1 >.gpu/psac-gpu.tar.xz
size=$(stat -c %s .gpu/psac-gpu.tar.xz)
echo ".gpu/psac-gpu.tar.xz: $((size >> 20)) MiB" >&2
if [ "$size" -gt "$limit" ]; then
  echo "the archive is over 60 MiB: the device tool carries 64 MiB in all" >&2
  exit 1
fi
fi

# The Vulkan loader for the GPU machine (its image has the NVIDIA driver, not the loader).
if ! ls .gl/*.deb >/dev/null 2>&1; then
  mkdir -p .gl /tmp/amd64/partial
  o='-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 -oDir::State::Lists=/tmp/amd64'
  # shellcheck disable=SC2086
  apt-get $o update -qq && (cd .gl && apt-get $o download libvulkan1 >/dev/null)
fi

cmd='for f in .gl/*.deb; do dpkg -x $f /; done; ldconfig; bash scripts/gpu-run.sh .gpu/psac-gpu.tar.xz "$OUT"'
cat <<MSG
Ready. On a GPU machine (the device tool), one call:
  run  carry: [".gpu", ".gl"]  timeout_s: 480
  command: $cmd
It writes \$OUT/gpu-check.tar.gz (every log and JSON) and \$OUT/summary.txt.
MSG

if $here; then
  out=$(mktemp -d /tmp/psac-gpu-here.XXXX)
  echo "running the GPU half here on the software adapter into $out ..." >&2
  PSAC_GPU_CHECK_SOFTWARE=1 bash scripts/gpu-run.sh .gpu/psac-gpu.tar.xz "$out"
  echo "here: $out/summary.txt" >&2
fi
