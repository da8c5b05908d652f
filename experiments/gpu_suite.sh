#!/usr/bin/env bash
# The GPU benchmarks, each under its own time limit, reports and logs in $OUT (default ./gpu_out).
# On the GPU machine:  PDDPG_COMMIT=<hash> [PACK=$OUT/results.tgz OUT=/tmp/out] bash experiments/gpu_suite.sh [PART ...]
# (PACK before OUT: bash assigns left to right, and PACK must name the device's own $OUT)
# (default: replay bench)
# (the hash from `git rev-parse --short HEAD` here: the device's git metadata can be stale)
# Parts (an H100 or H200, compiles included; bench_train compiles up to 16 programs at a time, concurrently):
#   replay ~2 min   bench_replay: sum tree, cumsum, uniform and flashbax
#   bench  ~5 min   ant: raw env rate and full training at 1024-32768 envs, U in {1, 4, 16}
#   envs   ~6 min   halfcheetah and humanoid: raw env rate and full training at 1024-32768 envs, U in {1, 4, 16}
#   goals  ~4 min   what the agent issue's goals need: ant at 1024/4096 envs with U=4, PDDPG/DDPG
#                   per-update ratio, 1/8/32 vmapped seeds
#   flags  ~4 min   bench_env_step: ant env step and training iteration (U=4) at 1024 envs under XLA flag
#                   variants, and what one MJX step compiles to
#   solver ~4 min   bench_env_step: halfcheetah under its own solver settings (4 iterations, 50 line-search steps)
#                   vs Brax's ant ones (1, 4) and (4, 4), env step and training (U=4) at SOLVER_SIZES (1024 32768)
#   reset  ~3 min   bench_train: raw env rate with auto-reset "fresh" (a fresh random reset every step) vs
#                   "ahead" (starts drawn once a chunk), ant and humanoid at 1024 and 32768 envs
#   same            experiments/same_results.py for each tree of SAME_TREES (two: compared), one process each
#   paper_speed ~5 min  bench_paper: the paper grid's program (8 variants x S seeds vmapped, preset=paper) on hopper,
#                   halfcheetah and humanoid (PAPER_SPEED_ENVS, env:S,S/N,N: seeds per variant / envs per run, U = N/2)
#                   ms per epoch and the projected task, all compiled at once (PAPER_SPEED_SECONDS, default 330); then
#                   hopper at S = 10 with replay.method=cumsum (the preset: blocks; PAPER_SPEED_CUMSUM=0: not)
#   profile_grid    profile_grid: the paper grid's program on PROFILE_GRID_ENV (hopper) at PROFILE_GRID_NUM_ENVS
#                   (80 40 16) envs per run, the parts of PROFILE_GRID_BREAKDOWN's rows (80) timed alone, for
#                   PROFILE_GRID_SECONDS (540); PROFILE_GRID_ARGS: more options (a CPU smoke: --quick)
#   profile_tasks   profile_grid's chunk and evaluation alone (no parts, --repeats 2) for each of PROFILE_TASKS at
#                   PROFILE_TASKS_NUM_ENVS (200) envs a run, PROFILE_TASK_SECONDS (110) each: $OUT/profile_<task>.md
#   paper           PAPER_TASKS' grids under preset=paper (PAPER_SEEDS, default 10), each packed as $OUT/paper_<task>.tar.xz,
#                   and its compiled programs as paper_cache_<task>.tar.xz beside PACK (PAPER_CACHE=<one, carried>: loaded);
#                   PAPER_ARGS: more paper.py arguments; PAPER_TAG=<word>: names paper_<task>_<word> (other options' grids)
#   fused  ~3 min   bench_fused: the experimental Pallas update beside XLA's at the MJX default and paper-grid shapes
#   dmc_peers       bench_peers on DMC: Brax's SAC and PPO with Playground's configs, 3 seeds (DMC_PEERS_SEEDS), at the env
#                   steps our committed runs reached (DMC_PEERS="task:steps ...", default walker_walk:627200
#                   hopper_hop:780800 cheetah_run:1024000: one lane a task; lanes of several runs: see the part) for
#                   PEERS_SECONDS (540); then $OUT/dmc.md: experiments/dmc_report.py on experiments/results/dmc with
#                   them (and DMC_PEERS_EARLIER: curves.jsonl of earlier calls). Needs the dmc wheels (as part dmc).
#                   One SAC seed took 280-410 s of a call where three lanes shared an H200 (d7e2325).
#                   DMC_PEERS_ARGS: more bench_peers options (a CPU smoke: DMC_PEERS=walker_walk:8192 DMC_PEERS_ARGS=--small).
#   peers           bench_peers: Brax PPO/SAC beside PDDPG, eval return vs wall-clock (PEERS_ARGS,
#                   default --envs ant --scale 0.2: a fifth of Brax's published budget), PEERS_SECONDS (540).
#                   On DM Control (issue 30 item 5), against our committed runs: part dmc_peers.
#   update  ~6 min  bench_update: one update and one training iteration (ant, 1024 envs, U=8, batch 4096) by
#                   variant: precision, PDDPG vs DDPG, ablations; the stages
#   profile ~2 min  profile_update: a jax.profiler trace of the default update (and batch 256's; PROFILE_VARIANTS),
#                   its kernel time against its wall-clock, with command buffers (kernels by name) and without
#                   (kernels by the update's named scopes). One variant took 40 s on an H100.
#   acting          bench_acting: acting cost, parameter noise materialised vs exact form, vs Gaussian
#   noise  ~1 min   bench_noise: parameter-noise resampling before/now at 1024-32768 envs
#   noise_seeds ~2 min  the same for 8 and 32 vmapped seeds x 1024 envs
#   learn           the default `env=ant noise=adaptive` run, stopped by SIGTERM at LEARN_SECONDS
#                   (default 480), with its metrics and learning curve copied to $OUT
#   defaults        each env's default run (`env=<env>`, its env group's settings) as experiments/sweep.py: 3 seeds
#                   of each variant of its grid (defaults_grid below) vmapped in one program, for that env's
#                   seconds. DEFAULTS_LANES="env:s,env:s env:s": one word per lane, lanes run concurrently and
#                   share the card (so a run's wall-clock is an upper bound of its own on a free card), each
#                   lane's runs one after another. DEFAULTS_ARGS: more overrides for every run; DEFAULTS_GRID=0:
#                   no grid, each env's defaults only (3 seeds).
#                   Results in $OUT/defaults/<env>/
#   dmc    ~8 min   each DMC_TASKS task's defaults (env=dmc/<task>, default cheetah_run walker_walk hopper_hop) as
#                   experiments/sweep.py: DMC_SEEDS (3) seeds vmapped in one program, every task at once (one lane
#                   each, sharing the card) for DMC_SECONDS (420) each, compiles included, evaluated every
#                   DMC_EVAL_EVERY (8) chunks; DMC_ARGS: more overrides. Results in $OUT/dmc/<task>/, then
#                   experiments/dmc_report.py's table beside Playground's published Brax SAC/PPO: $OUT/dmc.md.
#                   Needs ../shared/gpu/fetch_wheels.sh playground==0.2.0 lxml==6.2.1 tqdm==4.70.2 (carry .whl; its install line, then
#                   PDDPG_COMMIT=<hash> PACK=$OUT/results.tgz OUT=/tmp/o bash experiments/gpu_suite.sh dmc).
#                   The sparse grid is part paper with PAPER_TASKS=dmc/cartpole_swingup_sparse (a call of its own):
#                   the whole grid, 10 seeds and 1,000 epochs, took 546 s on an H100 (PAPER_SEEDS=10 PAPER_SECONDS=575;
#                   results/paper/README.md), where hopper's grid needs ~34 min (results/paper_speed.md).
#   sweep           experiments/sweep.py on ant: SWEEP_GRID variants (default critic_l2 x critic_lr, 4 runs)
#                   vmapped in one program for SWEEP_SECONDS (default 420), results in $OUT/sweep
# One device call (10 minutes at most) holds two of the short parts, or learn, or sweep.
# (The whole training grid, bench and envs in one process, did not even finish compiling in 540 s on an H200.)
set -u
OUT=${OUT:-gpu_out}
# With PACK, OUT is scratch space that only the archive leaves: start it empty. A device machine's /tmp can
# outlive a session (a 2026-12-21 archive carried an earlier session's logs from /tmp/o).
[[ -n ${PACK:-} && -d $OUT ]] && { echo "PACK is set: clearing $OUT's earlier contents"; rm -rf "${OUT:?}"; }
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_PREALLOCATE=false
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader > "$OUT/gpu.txt" 2>&1
failed=()
# run_part NAME LIMIT [--ok "CODES"] CMD...: runs CMD under a time limit; any exit code but CODES (default 0) is a failure.
run_part() { local name=$1 limit=$2 ok=0; shift 2; [[ $1 == --ok ]] && { ok=$2; shift 2; }; local t0=$SECONDS rc
  timeout -s TERM -k 20 "$limit" "$@" > "$OUT/$name.log" 2>&1; rc=$?
  echo "$name: rc=$rc in $((SECONDS - t0)) s" | tee -a "$OUT/parts.txt"
  [[ " $ok " == *" $rc "* ]] || failed+=("$name (rc=$rc)")
  pack; }
# PACK=path: after every part, everything under $OUT goes into that one archive (the device returns at most 8
# files), so a call cut short still returns the parts that finished.
# (Each packer its own temporary name: parts that run concurrently pack concurrently.)
pack() { [[ -n ${PACK:-} ]] && tar czf "$PACK.$BASHPID" -C "$OUT" . &&
  mv "$PACK.$BASHPID" "$PACK"; return 0; }
# The variants each env's default run is swept over (its default value first), and what else it reports.
defaults_grid() { [[ ${DEFAULTS_GRID:-1} == 0 ]] && return; case $1 in  # DEFAULTS_GRID=0: the defaults only
  inverted_pendulum|inverted_double_pendulum|reacher|pusher) ;;  # small tasks: the defaults, 3 seeds
  ant) ;;  # its defaults were tuned on it (gamma 0.97 among them)
  swimmer) echo "--grid agent.gamma=0.97,0.999" ;;  # swimmer's reward needs a long horizon in TD3/SAC benchmarks
  *) echo "--grid agent.gamma=0.97,0.99" ;; esac; }
part() {
  case $1 in
    replay) run_part replay 270 python3 experiments/bench_replay.py --impls cumsum flashbax uniform tree ${REPLAY_ARGS:-} \
             --out "$OUT/replay.md" ;;
    bench) run_part bench 330 python3 experiments/bench_train.py --section env train --envs ant --steps 20 --repeats 3 \
             --out "$OUT/train.md" ;;
    envs) run_part envs 420 python3 experiments/bench_train.py --section env train --envs halfcheetah humanoid \
             --steps 20 --repeats 3 --out "$OUT/envs.md" ;;
    goals) run_part goals 270 python3 experiments/bench_train.py --envs ant --sizes 1024 4096 --updates 4 --seeds 1 8 32 \
             --steps 20 --repeats 3 --out "$OUT/goals.md" ;;
    flags) run_part flags 300 python3 experiments/bench_env_step.py --env ant --num-envs 1024 --train --steps 20 \
             --variants default no_command_buffer command_buffer_while --out "$OUT/flags.md" ;;
    solver) run_part solver 270 python3 experiments/bench_env_step.py --env halfcheetah --num-envs ${SOLVER_SIZES:-1024 32768} \
             --train --steps 20 --variants default solver_1_4 solver_4_4 --out "$OUT/solver.md" ;;
    reset) run_part reset 270 python3 experiments/bench_train.py --section env --envs ant humanoid --sizes 1024 32768 \
             --reset fresh ahead --steps 20 --repeats 3 --out "$OUT/reset.md" ;;
    same) # SAME_TREES="a b": package trees (folders holding pddpg_jax/) to compare; the current tree by default.
           # The runs check results, not speed: they run concurrently, one process per tree, with XLA's
           # deterministic GPU ops (by default its atomics and autotuning can make two runs of one tree differ).
           local trees=(${SAME_TREES:-.}) t i=0
           for t in "${trees[@]}"; do i=$((i + 1))
             run_part "same_$i" 240 env PYTHONPATH="$t:${PYTHONPATH:-}" \
               XLA_FLAGS="--xla_gpu_deterministic_ops=true ${XLA_FLAGS:-}" python3 experiments/same_results.py \
               --num-envs 256 --iterations 25 --chunks 6 --out "$OUT/same_$i.json" & done; wait
           for ((j = 1; j <= i; j++)); do [[ -s $OUT/same_$j.json ]] || failed+=("same_$j (no results)"); done
           ((i == 2)) && python3 experiments/same_results.py --compare "$OUT/same_1.json" "$OUT/same_2.json" \
             > "$OUT/same.log" 2>&1 ;;
    paper_speed) run_part paper_speed ${PAPER_SPEED_SECONDS:-330} python3 experiments/bench_paper.py \
               --envs ${PAPER_SPEED_ENVS:-hopper:10,20/8,16,40,80 halfcheetah:10/16,80 humanoid:2/80} \
               --seeds 5 10 20 --repeats 3 --out "$OUT/paper_speed.md"
             [[ ${PAPER_SPEED_CUMSUM:-1} == 1 ]] && run_part paper_speed_cumsum 120 python3 experiments/bench_paper.py --envs hopper --seeds 10 --repeats 3 \
               --set replay.method=cumsum --out "$OUT/paper_speed_cumsum.md" ;;
    profile_grid) # where the grid's time goes, by part, and its whole-array copies (issue 38 item 1)
           run_part profile_grid "${PROFILE_GRID_SECONDS:-540}" python3 experiments/profile_grid.py \
             env=${PROFILE_GRID_ENV:-hopper} --num-envs ${PROFILE_GRID_NUM_ENVS:-80 40 16} \
             --breakdown ${PROFILE_GRID_BREAKDOWN:-80} ${PROFILE_GRID_ARGS:-} --out "$OUT/profile_grid.md"; pack ;;
    profile_tasks) # each task's grid timed (issue 38 item 5): what preset=paper's envs per run are chosen from
           for task in ${PROFILE_TASKS:?"PROFILE_TASKS=task ..."}; do
             run_part "profile_${task//\//_}" "${PROFILE_TASK_SECONDS:-110}" python3 experiments/profile_grid.py env=$task \
               --num-envs ${PROFILE_TASKS_NUM_ENVS:-200} --breakdown --repeats 2 --out "$OUT/profile_${task//\//_}.md"; done ;;
    paper) # PAPER_TASKS="hopper ...": each task's whole grid (experiments/paper.py, 8 variants x PAPER_SEEDS seeds in one
           # program, preset=paper) for at most PAPER_SECONDS, then one archive per task, $OUT/paper_<task>.tar.xz: the
           # runs' CSV and config, figures, summary, experiment.yaml, the card, the commit and the command
           # (experiments/paper_unpack.py puts it into experiments/results/paper/<task>/). A task's '/' is '_' in
           # these names (dmc/cartpole_swingup_sparse: paper_dmc_cartpole_swingup_sparse.tar.xz).
           # paper.py stops itself 25 s before the part's limit: after its deadline it took 8-15 s to finish the chunk and
           # exit (three H100 calls, 2026-12-22); a finished grid's figures take ~5 s. A call holds PAPER_SECONDS=575.
           # Each task's compiled programs go back too, as paper_cache_<task>.tar.xz beside PACK (when under 15 MB):
           # a task run again on the same kind of card with PAPER_CACHE=<that file, carried> loads them instead of
           # compiling (the start before its first chunk took 58-78 s, most of it compiling).
           local task seconds=${PAPER_SECONDS:-480} dir name cache
           # PAPER_TAG=<word>: the names take _<word> after the task's (paper_hopper_batch.tar.xz), so that grids of one
           # task under other options (PAPER_ARGS) can share a call; paper_unpack.py --into keeps them apart.
           for task in ${PAPER_TASKS:?"PAPER_TASKS=task ..."}; do name=${task//\//_}${PAPER_TAG:+_$PAPER_TAG} dir=/tmp/paper/$name
             rm -rf "$dir"
             cache=/tmp/paper_cache/$name; rm -rf "$cache"; mkdir -p "$cache"
             [[ -n ${PAPER_CACHE:-} && -f $PAPER_CACHE ]] && tar xJf "$PAPER_CACHE" -C "$cache"
             local cmd="python3 experiments/paper.py env=$task ${PAPER_ARGS:-} --seeds ${PAPER_SEEDS:-10} --out $dir --quiet --no-checkpoints --seconds $((seconds - 25))"
             run_part "paper_$name" "$seconds" --ok "0 130" env JAX_COMPILATION_CACHE_DIR="$cache" $cmd
             if [[ -n ${PACK:-} ]]; then local kept=$(dirname "$PACK")/paper_cache_$name.tar.xz
               tar cJf "$kept" -C "$cache" . && (($(stat -c %s "$kept") > 15000000)) && rm -f "$kept"; fi
             mkdir -p "$dir"; cp "$OUT/gpu.txt" "$dir/card.txt"; echo "${PDDPG_COMMIT:-$(git rev-parse --short HEAD)}" > "$dir/commit.txt"
             { echo "$cmd"; date -u; } > "$dir/command.txt"; cp "$OUT/paper_$name.log" "$dir/log.txt"
             # metrics.jsonl stays behind (paper_unpack.py rebuilds it from metrics.csv, which holds the same
             # columns): 80 runs x 1,000 rows of both would near the device's 16 MiB a file; if the archive
             # still passes 15 MB, it goes as two, DDPG's runs and the rest.
             tar cJf "$OUT/paper_$name.tar.xz" -C /tmp/paper --exclude=checkpoints --exclude=metrics.jsonl "$name"
             if (($(stat -c %s "$OUT/paper_$name.tar.xz") > 15000000)); then
               tar cJf "$OUT/paper_${name}_ddpg.tar.xz" -C /tmp/paper --exclude=metrics.jsonl "$name"/ddpg-*
               tar cJf "$OUT/paper_$name.tar.xz" -C /tmp/paper --exclude=checkpoints --exclude=metrics.jsonl \
                 --exclude="$name/ddpg-*" "$name"; fi
             pack; done ;;  # with PACK, the archives travel inside it (OUT may be a folder that does not come back)
    fused) # the fused update beside XLA's (issue 23): MJX default and paper-grid shapes, then the grid program with it
           run_part fused 180 python3 experiments/bench_fused.py --rows ${FUSED_ROWS:-64} --num-warps ${FUSED_WARPS:-4} \
             --out "$OUT/fused.md" ;;
    dmc_peers) # Brax's SAC and PPO with Playground's configs on each task at our runs' env steps (issue 30 item 5):
           # lanes sharing the card, each lane's runs one after another within PEERS_SECONDS in all (a seed's later
           # runs load cached compiles), then dmc.md beside ours. A lane: runs joined by ',', a run
           # task:steps[:agent[:seed+seed...]] (agent: peer = both, sac or ppo; seeds default DMC_PEERS_SEEDS).
           local lanes=(${DMC_PEERS:-walker_walk:627200 hopper_hop:780800 cheetah_run:1024000}) lane t0=$SECONDS
           for lane in "${lanes[@]}"; do
             ( local run task steps agent seeds left name
               for run in ${lane//,/ }; do IFS=: read -r task steps agent seeds <<< "$run"
                 seeds=${seeds:-${DMC_PEERS_SEEDS:-0 1 2}} agent=${agent:-peer} left=$((${PEERS_SECONDS:-540} - (SECONDS - t0)))
                 ((left > 30)) || { echo "dmc_peers $run: no time left" | tee -a "$OUT/parts.txt"; break; }
                 name=${task}_${agent}_${seeds// /+}
                 run_part "dmc_peers_$name" "$left" env JAX_COMPILATION_CACHE_DIR=/tmp/jax_cache \
                   python3 experiments/bench_peers.py --envs "dmc/$task" --agents "$agent" --timesteps "$steps" \
                   --seeds ${seeds//+/ } ${DMC_PEERS_ARGS:-} --out "$OUT/dmc_peers/$name"
               done ) & done; wait
           local tasks=$(for lane in "${lanes[@]}"; do for run in ${lane//,/ }; do echo "${run%%:*}"; done; done | sort -u)
           run_part dmc_peers 60 python3 experiments/dmc_report.py experiments/results/dmc --tasks $tasks \
             --peers "$OUT"/dmc_peers/*/curves.jsonl ${DMC_PEERS_EARLIER:-} --out "$OUT/dmc.md" ;;
    peers) run_part peers "${PEERS_SECONDS:-540}" python3 experiments/bench_peers.py ${PEERS_ARGS:---envs ant --scale 0.2} --out "$OUT/peers" ;;
    update) run_part update 420 python3 experiments/bench_update.py --out "$OUT/update.md" ;;
    profile) # twice: the real wall-clock and kernels by name (command buffers on), then kernels by scope (off)
             local variants=${PROFILE_VARIANTS:-pddpg batch_256}
             [[ ${PROFILE_NOCB_ONLY:-0} == 1 ]] ||
               run_part profile 150 python3 experiments/profile_update.py --variants $variants --out "$OUT/profile.md"
             run_part profile_nocb 150 python3 experiments/profile_update.py --variants $variants \
               --command-buffers off --out "$OUT/profile_nocb.md" ;;
    acting) run_part acting 150 python3 experiments/bench_acting.py --num-envs 1024 32768 --out "$OUT/acting.md" ;;
    noise) run_part noise 150 python3 experiments/bench_noise.py --seeds 1 --out "$OUT/noise.md" ;;
    noise_seeds) run_part noise_seeds 120 python3 experiments/bench_noise.py --num-envs 1024 --seeds 8 32 --starts 0 3 32 \
             --out "$OUT/noise_seeds.md" ;;
    learn) local dir=/tmp/ant_run; rm -rf "$dir"
           # stopped by the time limit (124: SIGTERM, the run saves a checkpoint) or finished (0)
           run_part learn "${LEARN_SECONDS:-480}" --ok "0 124" python3 -m pddpg_jax.run env=ant noise=adaptive run.quiet=true run.dir="$dir" ${LEARN_ARGS:-}
           python3 -c "from pddpg_jax import plotting; plotting.learning_curve('$dir', 'ant PDDPG noise=adaptive')" >> "$OUT/learn.log" 2>&1
           cp "$dir"/metrics.jsonl "$dir"/config.yaml "$dir"/learning_curve.png "$OUT"/ 2>/dev/null ;;
    defaults) local lanes=(${DEFAULTS_LANES:?"env:seconds,env:seconds ... (one word per lane)"}) lane r
           for lane in "${lanes[@]}"; do
             ( for r in ${lane//,/ }; do local env=${r%%:*} seconds=${r#*:}
                 run_part "defaults_$env" $((seconds + 120)) python3 experiments/sweep.py "env=$env" \
                   train.eval_every_chunks=4 ${DEFAULTS_ARGS:-} $(defaults_grid "$env") --seeds 3 \
                   --seconds "$seconds" --marks 60 120 180 300 --out "$OUT/defaults/$env"; done ) & done; wait
           for r in ${lanes[*]//,/ }; do local env=${r%%:*}
             [[ -s $OUT/defaults/$env/sweep.md ]] || failed+=("defaults_$env (no results)")
             cat "$OUT/defaults/$env/sweep.md" >> "$OUT/defaults.log" 2>/dev/null; done ;;
    dmc) local tasks=(${DMC_TASKS:-cheetah_run walker_walk hopper_hop}) seconds=${DMC_SECONDS:-420} t
         for t in "${tasks[@]}"; do  # a lane's failure is seen below (the subshell's failed+=() is lost)
           run_part "dmc_$t" $((seconds + 60)) python3 experiments/sweep.py "env=dmc/$t" \
             train.eval_every_chunks=${DMC_EVAL_EVERY:-8} ${DMC_ARGS:-} --seeds ${DMC_SEEDS:-3} --seconds "$seconds" \
             --marks 60 120 240 --out "$OUT/dmc/$t" & done; wait
         for t in "${tasks[@]}"; do [[ -s $OUT/dmc/$t/sweep.csv ]] || failed+=("dmc_$t (no results)"); done
         run_part dmc 60 python3 experiments/dmc_report.py "$OUT/dmc" --out "$OUT/dmc.md" ;;
    sweep) local seconds=${SWEEP_SECONDS:-420}
           run_part sweep $((seconds + 90)) python3 experiments/sweep.py env=ant noise=adaptive \
             ${SWEEP_GRID:---grid agent.critic_l2=0,1e-2 agent.critic_lr=1e-3,3e-4} --seconds "$seconds" --out "$OUT/sweep" ;;
    *) echo "unknown part $1 (replay bench envs goals flags solver reset same paper_speed paper fused dmc_peers peers update profile acting noise noise_seeds learn defaults dmc sweep)"; exit 2 ;;
  esac
}
parts=("$@"); ((${#parts[@]})) || parts=(replay bench)
for p in "${parts[@]}"; do part "$p"; done
cat "$OUT/gpu.txt" "$OUT/parts.txt"; for p in "${parts[@]}"; do grep '^|' "$OUT/$p.log" 2>/dev/null | awk '!seen[$0]++' | head -60; done
tail -5 "$OUT/learn.log" 2>/dev/null
if ((${#failed[@]})); then echo "FAILED: ${failed[*]}" | tee -a "$OUT/parts.txt"; exit 1; fi
