#!/usr/bin/env bash
# The GPU benchmarks, each under its own time limit, reports and logs in $OUT (default ./gpu_out).
# On the GPU machine:  bash experiments/gpu_suite.sh [PART ...]   (default: every part, in this order)
# Parts and what they need (an H100, compiles included): replay ~2 min, train ~5 min, ratio ~2 min,
# seeds ~3 min, envs ~3 min, flags ~3 min: give one device call (10 minutes at most) two or three parts.
set -u
OUT=${OUT:-gpu_out}; mkdir -p "$OUT"
export PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_PREALLOCATE=false
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader > "$OUT/gpu.txt" 2>&1
run_part() { local name=$1 limit=$2; shift 2; local t0=$SECONDS
  timeout "$limit" python3 "$@" > "$OUT/$name.log" 2>&1; echo "$name: rc=$? in $((SECONDS - t0)) s" | tee -a "$OUT/parts.txt"; }
part() {
  case $1 in
    replay) run_part replay 200 experiments/bench_replay.py --out "$OUT/replay.md" ;;
    train) run_part train 330 experiments/bench_train.py --section env train --envs ant --sizes 1024 4096 16384 32768 \
             --train-sizes 1024 4096 16384 32768 --updates 1 4 16 --steps 20 --repeats 3 --out "$OUT/train.md" ;;
    ratio) run_part ratio 200 experiments/bench_train.py --section ratio --envs ant --steps 20 --repeats 3 --out "$OUT/ratio.md" ;;
    seeds) run_part seeds 240 experiments/bench_train.py --section seeds --envs ant --seeds 1 8 32 --steps 20 --repeats 3 --out "$OUT/seeds.md" ;;
    envs) run_part envs 240 experiments/bench_train.py --section env train --envs halfcheetah humanoid --sizes 1024 4096 16384 32768 \
            --train-sizes 4096 --updates 4 --steps 20 --repeats 3 --out "$OUT/envs.md" ;;
    flags) run_part flags 240 experiments/bench_env_step.py --env ant --num-envs 1024 4096 --out "$OUT/env_step.md" ;;
    *) echo "unknown part $1 (replay train ratio seeds envs flags)"; exit 2 ;;
  esac
}
parts=("$@"); ((${#parts[@]})) || parts=(replay train ratio seeds envs flags)
for p in "${parts[@]}"; do part "$p"; done
cat "$OUT/gpu.txt" "$OUT/parts.txt"; for p in "${parts[@]}"; do grep '^|' "$OUT/$p.log" 2>/dev/null | awk '!seen[$0]++' | head -30; done
