#!/usr/bin/env bash
# One device call that runs the benchmarks in order of importance, each under its own time limit,
# writing reports and logs to $OUT (default ./gpu_out). Usage, on the GPU machine:
#   bash experiments/gpu_suite.sh
set -u
OUT=${OUT:-gpu_out}; mkdir -p "$OUT"
export PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_PREALLOCATE=false
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader > "$OUT/gpu.txt" 2>&1
part() { local name=$1 limit=$2; shift 2; local t0=$SECONDS
  timeout "$limit" python3 "$@" > "$OUT/$name.log" 2>&1; echo "$name: rc=$? in $((SECONDS - t0)) s" | tee -a "$OUT/parts.txt"; }
part replay 110 experiments/bench_replay.py --out "$OUT/replay.md"
part train 170 experiments/bench_train.py --section env train --envs ant --sizes 1024 4096 --updates 4 --steps 20 --repeats 2 --out "$OUT/train.md"
part ratio 100 experiments/bench_train.py --section ratio --envs ant --steps 20 --repeats 2 --out "$OUT/ratio.md"
part seeds 110 experiments/bench_train.py --section seeds --envs ant --seeds 1 8 32 --steps 20 --repeats 2 --out "$OUT/seeds.md"
part envs 50 experiments/bench_train.py --section env --envs halfcheetah humanoid ant --sizes 4096 16384 --steps 20 --repeats 2 --out "$OUT/envs.md"
cat "$OUT/gpu.txt" "$OUT/parts.txt"; for f in replay train ratio seeds envs; do grep '^|' "$OUT/$f.log" | sort -u | head -30; done
