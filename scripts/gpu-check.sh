#!/usr/bin/env bash
# GPU check for fogvo (DESIGN.md, "GPU").
#
# The GPU machines have PyTorch 2.11.0+cu130 but no Rust toolchain, so this runs in two places:
#
#   1. on the CPU build machine:   scripts/gpu-check.sh prepare
#      builds the release binaries, the test and bench binaries, and records their paths in
#      target/gpu-check/{tests,benches}.txt (then copy the whole tree, target/release included);
#   2. on the GPU machine:         scripts/gpu-check.sh [STEPS]      (default STEPS=100)
#      prints the device, runs every test binary (their CUDA paths run when a device is present),
#      runs the benches briefly, renders a small world at 128x416 and trains the complete method
#      (configs/complete.toml, paper-size networks) for STEPS steps on CUDA, printing frames/s.
#
# libtorch is taken from the machine's own torch (LD_LIBRARY_PATH overrides the binaries' RUNPATH).
# Sized to finish in a few minutes on an H100: override BENCH_TIME (s per bench) or STEPS to change it.
set -euo pipefail
cd "$(dirname "$0")/.."

LISTS=target/gpu-check
MODE=${1:-run}

if [[ "$MODE" == "prepare" ]]; then
    make build
    mkdir -p "$LISTS"
    PY=${PYTHON:-python3}
    cargo test --workspace --release --no-run --message-format=json 2>/dev/null \
        | "$PY" -c 'import json,sys
for l in sys.stdin:
    try: m=json.loads(l)
    except ValueError: continue
    if m.get("reason")=="compiler-artifact" and m.get("profile",{}).get("test") and m.get("executable"):
        print(m["executable"])' > "$LISTS/tests.txt"
    cargo bench --workspace --no-run --message-format=json 2>/dev/null \
        | "$PY" -c 'import json,sys
for l in sys.stdin:
    try: m=json.loads(l)
    except ValueError: continue
    if m.get("reason")=="compiler-artifact" and m.get("target",{}).get("kind")==["bench"] and m.get("executable"):
        print(m["executable"])' > "$LISTS/benches.txt"
    echo "prepared: $(wc -l < "$LISTS/tests.txt") test binaries, $(wc -l < "$LISTS/benches.txt") bench binaries"
    echo "copy this tree (with target/release and $LISTS) to the GPU machine and run scripts/gpu-check.sh"
    exit 0
fi

STEPS=${1:-100}
BENCH_TIME=${BENCH_TIME:-2}
OUT=${GPU_CHECK_OUT:-runs/gpu-check}
PY=${FOGVO_PYTHON:-$(command -v python3)}
export FOGVO_PYTHON="$PY"
TORCH_LIB=$("$PY" -c 'import os, torch; print(os.path.join(os.path.dirname(torch.__file__), "lib"))')
export LD_LIBRARY_PATH="$TORCH_LIB${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
# tch's binaries do not keep libtorch_cuda.so as a NEEDED library (the linker drops it as unused): `repro`
# dlopens it itself (apps/repro/src/device.rs), the test and bench binaries get it preloaded here.
CUDA_PRELOAD=""
[[ -f "$TORCH_LIB/libtorch_cuda.so" ]] && CUDA_PRELOAD="$TORCH_LIB/libtorch_cuda.so"
REPRO=./target/release/repro
[[ -x "$REPRO" && -f "$LISTS/tests.txt" ]] || { echo "run 'scripts/gpu-check.sh prepare' on the build machine first" >&2; exit 2; }

echo "== device"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader || echo "nvidia-smi not available"
"$PY" -c 'import torch; print("python torch", torch.__version__, "cuda", torch.version.cuda, "available", torch.cuda.is_available())'
"$REPRO" info

echo "== tests"
failed=0
while read -r t; do
    [[ -x "$t" ]] || continue
    echo "-- $(basename "$t")"
    if ! LD_PRELOAD="$CUDA_PRELOAD" "$t" --test-threads=4 -q; then failed=$((failed + 1)); fi
done < "$LISTS/tests.txt"
echo "test binaries failed: $failed"

echo "== benches (${BENCH_TIME}s each)"
while read -r b; do
    [[ -x "$b" ]] || continue
    echo "-- $(basename "$b")"
    LD_PRELOAD="$CUDA_PRELOAD" "$b" --bench --warm-up-time 1 --measurement-time "$BENCH_TIME" --noplot 2>&1 | grep -E "time:|^[a-z_/0-9 ]+$|Benchmarking .*: Analyzing" | grep -v Analyzing || true
done < "${LISTS}/benches.txt"

echo "== training: complete method, 128x416, $STEPS steps on CUDA"
DATA=${GPU_CHECK_DATA:-data/gpu-check}
"$REPRO" synth --out "$DATA" --sequences 11 --frames 40 --size 128x416 --quiet
mkdir -p "$(dirname "$OUT")"
start=$(date +%s)
"$REPRO" train --config configs/complete.toml --data "$DATA" --out "$OUT" --device cuda --steps "$STEPS" --quiet \
    | tee "$OUT.summary.json" | grep -E '"frames_per_second"|"seconds"|"steps"'
echo "training wall time: $(( $(date +%s) - start )) s (includes start-up); frames/s above is the trainer's own figure"
"$REPRO" eval pose --run "$OUT" --data "$DATA" --device cuda > /dev/null && echo "eval pose on CUDA: ok"
echo "== done (test binaries failed: $failed)"
exit "$failed"
