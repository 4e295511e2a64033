#!/usr/bin/env bash
# The GPU half of scripts/gpu-check.sh: runs on a bare GPU machine from the packed archive.
#
#   bash scripts/gpu-run.sh ARCHIVE OUT
#
# Unpacks ARCHIVE (psac, the kernels-tests binaries, the PyTorch peer), confirms
# the adapter is a real GPU (PSAC_ADAPTER=gpu: psac refuses anything else), then, each step
# under its own time limit and logged: the kernels-tests binaries, `psac bench --json` (kernels,
# PSO, env, learners at K = 1, 8, 32, the training loop), `psac bench pso`, the PyTorch SAC
# peer on the same GPU at batch 500 and 256, and D-SAC and P-SAC trained side by side on the
# device path for two minutes (interrupted with SIGINT: each checkpoints, then is evaluated).
# Writes OUT/gpu-check.tar.gz (every log and JSON) and OUT/summary.txt. About 5 minutes.
#
# PSAC_GPU_CHECK_SOFTWARE=1 runs it on the software adapter with short budgets (the check
# gpu-check.sh --here makes on a CPU machine); it proves the packing, not the GPU.
set -uo pipefail
archive=${1:?usage: gpu-run.sh ARCHIVE OUT}
out=${2:?usage: gpu-run.sh ARCHIVE OUT}
mkdir -p "$out"
t0=$(date +%s)
work=$(mktemp -d /tmp/psac-gpu.XXXX)
res="$work/results"
mkdir -p "$res"
log() { echo "[$(($(date +%s) - t0))s] $*" | tee -a "$res/steps.txt" >&2; }

# Python's tarfile reads xz on any machine with python3 (no xz binary needed).
python3 -c 'import sys, tarfile; tarfile.open(sys.argv[1]).extractall(sys.argv[2])' "$archive" "$work" ||
  { echo "could not unpack $archive" >&2; exit 1; }
pkg="$work/psac-gpu"
bin="$pkg/bin"
log "unpacked $(ls "$bin" | wc -l) binaries of commit $(cat "$pkg/COMMIT")"

export XDG_RUNTIME_DIR="$work/xdg"
mkdir -p -m 700 "$XDG_RUNTIME_DIR"
export RUST_BACKTRACE=1
software=${PSAC_GPU_CHECK_SOFTWARE:-0}
if [ "$software" = 1 ]; then
  export PSAC_ADAPTER=software
  train_s=60 quick=--quick peer_dev=cpu
  # Small enough for lavapipe to finish epochs (and P-SAC's pre-training) inside the minute.
  small=(--set sac.hidden=[32,32] --set sac.batch_size=64 --set run.epoch_env_steps=640
    --set psac.pretrain_steps=200 --set psac.plans=1)
else
  export PSAC_ADAPTER=gpu
  train_s=120 quick= peer_dev=cuda small=()
  # The NVIDIA ICD where the image keeps it, when the loader finds none of its own.
  nv=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
  if ! ls /usr/share/vulkan/icd.d/*.json /etc/vulkan/icd.d/*.json >/dev/null 2>&1 && [ -f "$nv" ]; then
    export VK_DRIVER_FILES=$nv
    export __EGL_VENDOR_LIBRARY_FILENAMES=/usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json
  fi
  command -v nvidia-smi >/dev/null && nvidia-smi >"$res/nvidia-smi.txt" 2>&1
fi
fails=0
step() { # step NAME SECONDS CMD...: runs CMD with stdout to NAME.out, stderr to NAME.err
  local name=$1 secs=$2
  shift 2
  local s=$(date +%s)
  timeout -s INT -k 10 "$secs" "$@" >"$res/$name.out" 2>"$res/$name.err"
  local rc=$?
  log "$name: rc $rc in $(($(date +%s) - s))s"
  [ "$rc" = 0 ] || fails=$((fails + 1))
  return "$rc"
}

# 1. The adapter: the kernel bench opens it (PSAC_ADAPTER=gpu refuses a software one).
if ! step bench-kernels 90 "$bin/psac" bench kernels --json; then
  log "no usable adapter: $(tail -3 "$res/bench-kernels.err")"
fi
python3 - "$res/bench-kernels.out" "$software" <<'PY' | tee "$res/adapter.txt" >&2
import json, sys
try:
    j = json.load(open(sys.argv[1]))
except Exception as e:
    print(f"adapter: unknown ({e})"); sys.exit(0)
def find(o):
    if isinstance(o, dict):
        if "device_type" in o and "name" in o:
            return o
        for v in o.values():
            r = find(v)
            if r: return r
    if isinstance(o, list):
        for v in o:
            r = find(v)
            if r: return r
a = find(j) or {}
print(f"adapter: {a.get('name')} ({a.get('backend')}, {a.get('device_type')}, driver {a.get('driver')})")
print(f"limits: {a.get('limits')}; subgroups {a.get('subgroup_sizes')}")
if sys.argv[2] != "1" and a.get("device_type") == "Cpu":
    print("NOT A GPU: the figures below are the software adapter's")
PY

# 2. The kernels-tests binaries, on this adapter.
for t in "$bin"/kt-*; do
  step "test-$(basename "$t")" 150 "$t" --test-threads=4
done

# 3. Benches: the whole engine, then PSO with more scenarios.
step bench 240 "$bin/psac" bench $quick --json
step bench-pso 90 "$bin/psac" bench pso --json

# 4. The PyTorch peer on the same GPU, at psac's bench sizes.
for b in 500 256; do
  step "torch-$b" 90 python3 "$pkg/sac_torch.py" --device "$peer_dev" --batch "$b" --json
done

# 5. D-SAC and P-SAC on the device path, side by side, for a fixed wall time.
for algo in dsac psac; do
  ( s=$(date +%s)
    timeout --preserve-status -s INT -k 60 "$train_s" "$bin/psac" train --algo "$algo" \
      --device gpu "${small[@]}" --out "$res/train-$algo" >"$res/train-$algo.out" 2>"$res/train-$algo.err"
    rc=$?
    case $rc in
      0) why="finished its budget" ;;
      130) why="stopped at the time limit after checkpointing" ;;
      *) why="FAILED" ;;
    esac
    echo "train-$algo: rc $rc in $(($(date +%s) - s))s ($why)" >>"$res/steps.txt" ) &
done
wait
for algo in dsac psac; do
  d="$res/train-$algo"
  if [ -f "$d/checkpoint.bin" ]; then
    step "eval-$algo" 60 "$bin/psac" eval --checkpoint "$d" --json
  else
    log "eval-$algo: no checkpoint (the run stopped before its first epoch ended)"
    fails=$((fails + 1))
  fi
done

# The summary and the archive (no checkpoints: they are large and rebuilt by a rerun).
python3 - "$res" <<'PY' >"$out/summary.txt"
import json, os, sys
res = sys.argv[1]
def load(n):
    try:
        return json.load(open(os.path.join(res, n)))
    except Exception:
        return None
print(open(os.path.join(res, "adapter.txt")).read().strip())
print(open(os.path.join(res, "steps.txt")).read().strip())
for b in (500, 256):
    t = load(f"torch-{b}.out")
    if t:
        print(f"PyTorch {t.get('torch')} on {t.get('device')}: batch {b}: {t.get('updates_per_s')} updates/s")
b = load("bench.out")
if b:
    s = b.get("sac") or {}
    print(f"psac learner, batch {s.get('batch_size')}, hidden {s.get('hidden')}, autotune {s.get('autotune')}:")
    for r in s.get("learners", []):
        print("  ", json.dumps(r))
    for r in b.get("training", []):
        print("  loop:", json.dumps(r))
for algo in ("dsac", "psac"):
    e = load(f"eval-{algo}.out")
    if e:
        print(f"{algo} eval: {json.dumps(e)[:400]}")
    m = os.path.join(res, f"train-{algo}", "metrics.jsonl")
    if os.path.isfile(m):
        rows = open(m).read().splitlines()
        if rows:
            print(f"{algo}: {len(rows)} epochs; last: {rows[-1][:400]}")
PY
find "$res" \( -name 'checkpoint.bin*' -o -name '*.safetensors' -o -name '.psac.lock' \) -delete
tar -C "$work" -czf "$out/gpu-check.tar.gz" results
log "done: $fails step(s) failed; $out/gpu-check.tar.gz ($(du -h "$out/gpu-check.tar.gz" | cut -f1))"
cat "$out/summary.txt"
