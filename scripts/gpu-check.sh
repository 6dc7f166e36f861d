#!/usr/bin/env bash
# GPU check for fogvo (DESIGN.md "GPU", issue 19): one prepared script, in two places.
#
# The GPU machines have PyTorch 2.11.0+cu130 (the libtorch this project links) but no Rust toolchain, and
# they receive at most 64 MiB of built files besides the source tree. So:
#
#   1. on the CPU build machine:  scripts/gpu-check.sh prepare
#      builds the release binaries and the test binaries of the three crates with CUDA tests
#      (fogvo-warp, fogvo-losses, fogvo-nets), strips copies of them into target/gpu-stage/, renders a
#      small world there (00-10, GPU_CHECK_FRAMES frames each, default 6, at 128x416) and writes the
#      training config of the check (configs/complete.toml, the paper-size networks, with the learning
#      curve, samples and checkpoints off). It refuses to finish when the stage is over 60 MiB.
#   2. on the GPU machine:        scripts/gpu-check.sh [run] [STEPS]     (default STEPS=40)
#      with target/gpu-stage carried over; writes every figure under $OUT (the device tool's output
#      folder; default runs/gpu-check):
#      - the device (nvidia-smi, the machine's torch, `repro info`);
#      - the CUDA tests of the staged test binaries (filter "cuda");
#      - the dense matmul rate of the card and the PyTorch-eager twin of one training step of the
#        complete method (scripts/twin_step.py, the machine's own torch) in fp32, TF32, bf16 autocast
#        and TF32 with channels-last;
#      - `repro train` of the complete method at paper size for STEPS steps on CUDA, twice: libtorch's
#        defaults (cuDNN benchmark on, cuDNN TF32 on, cuBLAS TF32 off) and with cuBLAS TF32 on
#        (TORCH_ALLOW_TF32_CUBLAS_OVERRIDE=1); steps/s and frames/s from its log, the steady rate over
#        the steps after the first log interval;
#      - `repro eval pose` of that run on CUDA;
#      - summary.json and summary.md: every figure above, the trainer / twin ratio, and the time that
#        `make reproduce-synthetic PAPER=1` (5 variants x 20,000 steps) would take at the measured rate.
#      Sized to finish in about 5 minutes on an H100 (STEPS=40, TWIN_STEPS=15).
#
# A dry run of the whole run mode on a CPU machine (tiny twin, demo-size config, 2 steps):
#   GPU_CHECK_DEVICE=cpu scripts/gpu-check.sh run 2
# bf16 in the Rust trainer: tch 0.24 exposes only `tch::autocast(enabled, f)`, libtorch's CUDA autocast
# with its default dtype (float16), and no way to choose bfloat16, so the trainer is measured in fp32
# with TF32; the twin measures all three.
set -euo pipefail
cd "$(dirname "$0")/.."

STAGE=target/gpu-stage
MODE=${1:-run}
[[ "$MODE" =~ ^[0-9]+$ ]] && MODE=run || shift || true
MAX_STAGE_MIB=60

if [[ "$MODE" == "prepare" ]]; then
    make build
    rm -rf "$STAGE"
    mkdir -p "$STAGE/bin" "$STAGE/tests"
    strip -o "$STAGE/bin/repro" target/release/repro
    PY=${PYTHON:-python3}
    # The crates' library test binaries, where the CUDA tests live (release profile, as `make test`).
    cargo test --release -p fogvo-warp -p fogvo-losses -p fogvo-nets --lib --no-run --message-format=json 2>/dev/null \
        | "$PY" -c 'import json, sys
for l in sys.stdin:
    try: m = json.loads(l)
    except ValueError: continue
    if m.get("reason") == "compiler-artifact" and m.get("profile", {}).get("test") and m.get("executable"):
        print(m["target"]["name"], m["executable"])' \
        | while read -r name exe; do strip -o "$STAGE/tests/$name" "$exe"; done
    [[ -n "$(ls "$STAGE/tests")" ]] || { echo "gpu-check prepare: no test binaries were built" >&2; exit 1; }
    FRAMES=${GPU_CHECK_FRAMES:-6}
    "$STAGE/bin/repro" synth --out "$STAGE/world" --trajectory kitti --frames "$FRAMES" --size 128x416 --quiet
    # No curve, samples or checkpoints in the timing.
    untimed=(-e 's/^eval_every *=.*/eval_every = 0/' -e 's/^sample_every *=.*/sample_every = 0/'
             -e 's/^checkpoint_every *=.*/checkpoint_every = 1000000/')
    # The check's config: paper-size complete method.
    sed "${untimed[@]}" -e 's/^log_every *=.*/log_every = 5/' -e 's/^device *=.*/device = "cuda"/' \
        configs/complete.toml > "$STAGE/complete-gpu.toml"
    # The CPU dry run's config: the demo's tiny networks at the stage's 128x416.
    sed "${untimed[@]}" -e 's/^log_every *=.*/log_every = 1/' -e 's/^height *=.*/height = 128/' \
        -e 's/^width *=.*/width = 416/' configs/demo.toml > "$STAGE/dry-run-cpu.toml"
    git rev-parse HEAD > "$STAGE/COMMIT" 2>/dev/null || echo unknown > "$STAGE/COMMIT"
    size_kib=$(du -sk "$STAGE" | cut -f1)
    echo "gpu-check prepare: $STAGE is $((size_kib / 1024)) MiB ($(ls "$STAGE/tests" | wc -l) test binaries, $FRAMES frames per sequence, commit $(cut -c1-8 "$STAGE/COMMIT"))"
    if (( size_kib > MAX_STAGE_MIB * 1024 )); then
        echo "gpu-check prepare: $STAGE is over $MAX_STAGE_MIB MiB; lower GPU_CHECK_FRAMES" >&2
        exit 1
    fi
    echo "on the GPU machine: carry [\"$STAGE\"] and run: bash scripts/gpu-check.sh run"
    exit 0
fi

[[ "$MODE" == "run" ]] || { echo "usage: scripts/gpu-check.sh prepare | scripts/gpu-check.sh [run] [STEPS]" >&2; exit 2; }
STEPS=${1:-40}
DEVICE=${GPU_CHECK_DEVICE:-cuda}
TWIN_STEPS=${TWIN_STEPS:-15}
OUT=${OUT:-runs/gpu-check}
mkdir -p "$OUT"
exec > >(tee "$OUT/gpu-check.log") 2>&1
PY=${FOGVO_PYTHON:-$(command -v python3)}
export FOGVO_PYTHON="$PY"
REPRO=$STAGE/bin/repro
[[ -x "$REPRO" && -d "$STAGE/world" ]] || { echo "gpu-check: no $STAGE; run 'scripts/gpu-check.sh prepare' on the build machine and carry $STAGE" >&2; exit 2; }
TORCH_LIB=$("$PY" -c 'import os, torch; print(os.path.join(os.path.dirname(torch.__file__), "lib"))')
export LD_LIBRARY_PATH="$TORCH_LIB${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
# The test binaries do not keep libtorch_cuda.so as a NEEDED library (the linker drops it as unused;
# `repro` dlopens it itself, apps/repro/src/device.rs), so it is preloaded for them.
CUDA_PRELOAD=""
[[ -f "$TORCH_LIB/libtorch_cuda.so" ]] && CUDA_PRELOAD="$TORCH_LIB/libtorch_cuda.so"
if [[ "$DEVICE" == "cpu" ]]; then
    CONFIG=$STAGE/dry-run-cpu.toml
    TWIN_SIZE=(--tiny)
else
    CONFIG=$STAGE/complete-gpu.toml
    TWIN_SIZE=()
fi
t0=$(date +%s)
echo "== gpu-check of commit $(cut -c1-12 "$STAGE/COMMIT"), device $DEVICE, $STEPS training steps"

echo "== device"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$OUT/device.txt" || echo "nvidia-smi not available" | tee "$OUT/device.txt"
"$PY" -c 'import torch; print("python torch", torch.__version__, "cuda", torch.version.cuda, "available", torch.cuda.is_available(), "device", torch.cuda.get_device_name(0) if torch.cuda.is_available() else "-")' | tee -a "$OUT/device.txt"
"$REPRO" info | tee -a "$OUT/device.txt"

echo "== CUDA tests of the staged test binaries"
failed=0
: > "$OUT/tests.txt"
for t in "$STAGE"/tests/*; do
    echo "-- $(basename "$t")" | tee -a "$OUT/tests.txt"
    if ! LD_PRELOAD="$CUDA_PRELOAD" "$t" cuda --test-threads=4 2>&1 | tee -a "$OUT/tests.txt"; then failed=$((failed + 1)); fi
done
echo "test binaries failed: $failed"

echo "== dense matmul rate and the PyTorch-eager twin (scripts/twin_step.py)"
twin_failed=0
for p in tf32 fp32 bf16 tf32-cl; do
    extra=()
    [[ "$p" == tf32 ]] && extra=(--matmul)
    [[ "$p" == tf32-cl ]] && extra=(--channels-last --no-flops)
    "$PY" scripts/twin_step.py --device "$DEVICE" --precision "${p%-cl}" --steps "$TWIN_STEPS" --warmup 3 \
        "${TWIN_SIZE[@]}" "${extra[@]}" --json "$OUT/twin-$p.json" || { echo "twin $p FAILED"; twin_failed=$((twin_failed + 1)); }
done

echo "== repro train: the complete method ($CONFIG), $STEPS steps on $DEVICE"
train_failed=0
for mode in default tf32; do
    run=$OUT/train-$mode
    rm -rf "$run"
    start=$(date +%s)
    tf32=0
    [[ "$mode" == tf32 ]] && tf32=1
    TORCH_ALLOW_TF32_CUBLAS_OVERRIDE=$tf32 "$REPRO" train --config "$CONFIG" --data "$STAGE/world" --out "$run" \
        --device "$DEVICE" --steps "$STEPS" --quiet > "$run.summary.json" || train_failed=$((train_failed + 1))
    echo "train ($mode): $(( $(date +%s) - start )) s wall, start-up included"
done
if "$REPRO" eval pose --run "$OUT/train-default" --data "$STAGE/world" --device "$DEVICE" > "$OUT/eval-pose.txt" 2>&1; then
    echo "eval pose on $DEVICE: ok"
else
    echo "eval pose on $DEVICE: FAILED"; train_failed=$((train_failed + 1))
fi

echo "== summary"
"$PY" - "$OUT" "$STEPS" <<'EOF'
import json, os, sys
out, steps = sys.argv[1], int(sys.argv[2])
s = {"device": open(os.path.join(out, "device.txt")).read().strip(), "steps": steps}
def load(p):
    try:
        return json.load(open(os.path.join(out, p)))
    except (OSError, ValueError):
        return None
def steady(run):
    """(steps/s over the steps after the first log interval, frames per step) from the run's log."""
    try:
        rows = [json.loads(l) for l in open(os.path.join(out, run, "log.jsonl"))]
    except OSError:
        return None
    pts = [(r["step"], r["elapsed_s"]) for r in rows if "elapsed_s" in r and "losses" in r]
    if len(pts) < 2:
        return None
    (s0, e0), (s1, e1) = pts[0], pts[-1]
    return (s1 - s0) / max(e1 - e0, 1e-9), s0, s1
for mode in ("default", "tf32"):
    summ = load(f"train-{mode}.summary.json")
    st = steady(f"train-{mode}")
    if summ is None or st is None:
        s[f"train_{mode}"] = None
        continue
    fps_total = summ.get("frames_per_second")
    frames_per_step = fps_total * summ["seconds"] / max(summ["steps"], 1) if fps_total else None
    s[f"train_{mode}"] = {"seconds": summ["seconds"], "frames_per_second_all_steps": fps_total,
                          "steady_steps_per_second": st[0], "steady_from_step": st[1], "steady_to_step": st[2],
                          "steady_seconds_per_step": 1 / st[0],
                          "steady_frames_per_second": st[0] * frames_per_step if frames_per_step else None}
for p in ("fp32", "tf32", "bf16", "tf32-cl"):
    s[f"twin_{p}"] = load(f"twin-{p}.json")
best = s.get("train_tf32") or s.get("train_default")
if best:
    sec = best["steady_seconds_per_step"]
    s["reproduce_synthetic_paper_hours_upper_bound"] = 5 * 20000 * sec / 3600
    for p in ("fp32", "tf32", "bf16", "tf32-cl"):
        t = s.get(f"twin_{p}")
        if t and t.get("step_seconds_median"):
            s[f"trainer_over_twin_{p}"] = sec / t["step_seconds_median"]
    # The trainer does the twin's work (the same networks and passes, scripts/twin_step.py), so its FLOP
    # rate is the twin's FLOPs per step over the trainer's step time.
    twin = s.get("twin_tf32") or {}
    mm = twin.get("matmul_tflops") or {}
    if twin.get("flops_per_step"):
        s["trainer_tflops"] = twin["flops_per_step"] / sec / 1e12
        if mm.get("tf32"):
            s["matmul_tf32_over_trainer"] = mm["tf32"] / s["trainer_tflops"]
json.dump(s, open(os.path.join(out, "summary.json.tmp"), "w"), indent=1)
os.replace(os.path.join(out, "summary.json.tmp"), os.path.join(out, "summary.json"))
lines = ["# gpu-check summary", "", "```", s["device"], "```", ""]
for mode in ("default", "tf32"):
    t = s.get(f"train_{mode}")
    lines.append(f"- repro train ({mode}): " + ("FAILED" if t is None else
                 f"{t['steady_seconds_per_step']:.3f} s/step steady (steps {t['steady_from_step']}-{t['steady_to_step']}), "
                 f"{t['steady_frames_per_second'] or float('nan'):.1f} frames/s steady, {t['frames_per_second_all_steps']:.1f} frames/s over all {steps} steps"))
for p in ("fp32", "tf32", "bf16", "tf32-cl"):
    t = s.get(f"twin_{p}")
    lines.append(f"- twin ({p}): " + ("FAILED" if not t else
                 f"{t.get('step_seconds_median', float('nan')):.3f} s/step median, {t.get('frames_per_s', float('nan')):.1f} frames/s, {t.get('achieved_tflops') or float('nan'):.1f} TFLOP/s achieved"
                 + (f"; trainer / twin {s[f'trainer_over_twin_{p}']:.2f}" if f"trainer_over_twin_{p}" in s else "")))
mm = (s.get("twin_tf32") or {}).get("matmul_tflops")
if mm:
    lines.append(f"- dense matmul rate (TFLOP/s): {json.dumps(mm)}")
if "trainer_tflops" in s:
    lines.append(f"- repro train's FLOP rate (the twin's {twin['flops_per_step'] / 1e12:.3f} TFLOP per step over its steady step): "
                 f"{s['trainer_tflops']:.1f} TFLOP/s"
                 + (f"; the card's TF32 matmul rate is {s['matmul_tf32_over_trainer']:.1f}x that (issue 19's goal: within 3x)" if "matmul_tf32_over_trainer" in s else ""))
if "reproduce_synthetic_paper_hours_upper_bound" in s:
    lines.append(f"- `make reproduce-synthetic PAPER=1` (5 variants x 20,000 steps) at the complete method's steady rate: "
                 f"at most {s['reproduce_synthetic_paper_hours_upper_bound']:.1f} h (the other variants' steps are cheaper)")
open(os.path.join(out, "summary.md"), "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
EOF
echo "== done in $(( $(date +%s) - t0 )) s (test binaries failed: $failed, twin runs failed: $twin_failed, training/eval failed: $train_failed)"
exit $(( failed + twin_failed + train_failed ))
