"""Every bad input a user has met, from the command line: one line on stderr naming the bad value and the
valid choices (a bad env=: the name it likely means, and --list-envs for all of them), the exit code, no traceback, and nothing written — neither
in the working directory nor in a run directory the command was pointed at (issue 40's table; the cases
that already worked before it are in it too).

Each case is a subprocess, as a user runs it. Most fail before anything is built (imports and Hydra: a few
seconds each); the few that need a run directory share one tiny finished run, copied where a case damages it."""
import os
import pathlib
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
RUN, EVALUATE, RENDER, PLOT = "pddpg_jax.run", "pddpg_jax.evaluate", "pddpg_jax.render", "pddpg_jax.plot"
# 2 chunks of 400 env steps on the physics-free env: its checkpoint is the last chunk's, 800.
TINY = ["env=fast", "train.total_steps=800", "train.num_envs=8", "train.iterations_per_chunk=50",
        "train.learning_starts=100", "train.batch_size=32", "replay.capacity=4096", "agent.actor_hidden=[16]",
        "agent.critic_hidden=[16]", "train.num_eval_envs=2", "train.eval_every_chunks=1", "run.quiet=true"]


def case(command, code=2, message="", lines=1, env=None, marks=()):
    """command: [entry point, *args]; an entry point ending in .py is an experiments/ script. {run}, {corrupt},
    {damaged} and {cwd} in an argument are the shared run, its copies and the working directory."""
    tiny = command[1:1 + len(TINY)] == TINY
    name = " ".join([command[0], *(["<tiny run>"] if tiny else []), *command[1 + len(TINY) * tiny:]])
    return pytest.param(command, code, message, lines, env or {}, marks=marks, id=name[:90])


CASES = [
    # --- the command line's options (they worked before issue 40) ---
    case([RUN, "env=antt"], message="env='antt' is not valid (did you mean env=ant?); python -m pddpg_jax.run "
         "--list-envs lists the"),
    case([RUN, "env=dmc/cheetah_rn"], message="env='dmc/cheetah_rn' is not valid (did you mean env=dmc/cheetah_run?)"),
    case([RUN, "env=gymnax/Pendulum-v0"], message="env='gymnax/Pendulum-v0' is not valid (did you mean "
         "env=gymnax/Pendulum-v1?)"),
    case([RUN, "env=dmc/CartpoleBalance"], message="env='dmc/CartpoleBalance' is not valid (its name here is "
         "env=dmc/cartpole_balance); python -m pddpg_jax.run --list-envs"),
    case([RUN, "noise=loud"], message="noise='loud' is not valid; valid: adaptive, gaussian, none, ou"),
    case([RUN, "algo=ppo"], message="algo='ppo' is not valid; valid: ddpg, pddpg"),
    case([RUN, "preset=fast"], message="preset='fast' is not valid; valid: mjx, paper"),
    case([RUN, "train.bogus=1"], message="unknown key 'train.bogus'; valid keys of train: total_steps,"),
    case([RUN, "nokey=1"], message="unknown key 'nokey'; valid: env, noise, algo, preset, replay, agent, train, run, "
         "seed, resume"),
    case([RUN, "train.num_envs=many"], message="train.num_envs='many' is not an integer"),
    case([RUN, "train.total_steps=-5"], message="train.total_steps=-5 must be > 0"),
    case([RUN, "replay.alpha=1.5"], message="replay.alpha=1.5 must be in [0, 1]"),
    case([RUN, "replay.beta0=-0.1"], message="replay.beta0=-0.1 must be in [0, 1]"),
    case([RUN, "agent.tau=0"], message="agent.tau=0.0 must be in (0, 1]"),
    case([RUN, "agent.gamma=1"], message="agent.gamma=1.0 must be in [0, 1)"),
    case([RUN, "train.batch_size=4096", "replay.capacity=1000"],
         message="train.batch_size=4096 must be <= replay.capacity=1000"),
    case([RUN, "train.num_envs=0"], message="train.num_envs=0 must be > 0"),
    case([RUN, "train.total_steps=1e5", "train.learning_starts=1e5"],
         message="train.learning_starts=100000 must be < train.total_steps=100000 (the warm-up of random actions would last"),
    case([RUN, "train.total_steps"], message="argument 'train.total_steps' is not key=value"),
    case([RUN, "train.total_steps=1e30"], message="train.total_steps=1e+30 is too large (at most 2,147,483,647)"),
    case([RUN, "train.total_steps=1e30", "--print-config"], message="train.total_steps=1e+30 is too large"),
    case([RUN, "train.total_steps=2.1e9", "train.num_envs=1000000", "train.iterations_per_chunk=1000",
          "replay.capacity=2e6"], message="train.total_steps=2100000000 is too large: the run's 3,000,000,000 env steps"),
    case([RUN, "replay.capacity=1e12"], message="replay.capacity=1000000000000.0 is too large (at most 2,147,483,647)"),
    case([RUN, "replay.capacity=2e9"], message="replay.capacity=2000000000 must be in [1, 1,073,741,824]"),
    case([RUN, "seed=1e30"], message="seed=1e+30 is too large (at most 2,147,483,647)"),
    case([RUN, "hydra.run.dir=x"], message="hydra.run.dir: Hydra's own options are not used here"),
    case([RUN, "+train.extra=1"], message="'+train.extra=1': options cannot be added or removed"),
    case([RUN, "noise=gaussian", "noise.delta=0.1"],
         message="noise.delta is an option of noise=adaptive, not of noise=gaussian; noise=gaussian takes noise.sigma"),
    case([RUN, "noise=none", "noise.sigma=0.1"],
         message="noise.sigma is an option of noise=gaussian|ou|adaptive, not of noise=none"),
    case([RUN, "env=dmc/cheetah_run", "env.ls_iterations=4"],
         message="env.solver_iterations / env.ls_iterations set the MJX solver; env='dmc/cheetah_run' with backend='mjx' has none"),
    case([RUN, "run.save_buffer=some"], message="run.save_buffer='some' is not valid; valid: all, last, none"),
    case([RUN, "env.reset=last"], message="env.reset='last' is not valid; valid: fresh, ahead"),
    case([RUN, "noise.env_scale_min=1.5"], message="noise.env_scale_min=1.5 must be in [0, 1]"),
    case([RUN, "agent.matmul_precision=fp8"],
         message="agent.matmul_precision='fp8' is not valid; valid: default, float32, tensorfloat32, bfloat16"),
    case([RUN, "env=fast"], env={"MUJOCO_GL": "bogus"},
         message="MUJOCO_GL: bogus (unset it, or set egl, osmesa or glfw)"),
    case([RUN, "env=ant", "replay.capacity=5e8", "train.total_steps=1024000"],  # whole chunks: no rounding note
         message="the training state needs "),  # builds the trainer first
    case([RUN, *TINY, "run.dir=/proc/pddpg_cannot_write_here"], message="cannot write run directory "
         "'/proc/pddpg_cannot_write_here': No such file or directory; choose run.dir=..."),
    case([RUN, *TINY, "run.dir={run}"], message="run directory '{run}' exists and is not empty; resume it with "
         "resume={run} or choose run.dir=..."),
    # --- a run directory that does not exist (every command) ---
    case([RUN, "resume={cwd}/missing"], message="resume='{cwd}/missing' is not a run directory (no config.yaml)"),
    case([EVALUATE, "{cwd}/missing"], message="'{cwd}/missing' is not a run directory (no config.yaml)"),
    case([RENDER, "{cwd}/missing"], message="'{cwd}/missing' is not a run directory (no config.yaml)"),
    case([PLOT, "{cwd}/missing"], message="'{cwd}/missing' is not a directory"),
    case([EVALUATE, "{run}", "--step", "7"], message="no checkpoint at step 7 in '{run}'; available: [800]"),
    case([EVALUATE, "--no-such-option", "{run}"], message="unrecognized arguments: --no-such-option; see python -m "
         "pddpg_jax.evaluate --help"),
    # --- issue 40: what ended in a traceback, a silent yes or the wrong line ---
    # (on the tiny run: were the check lost, the case would fail in seconds, not train ant's defaults for hours)
    case([RUN, *TINY, "algo=ddpg", "replay.prioritized=true"],
         message="replay.prioritized=true contradicts algo=ddpg; the replay kind is algo's"),
    case([RUN, *TINY, "algo=ddpg", "replay.alpha=0.5"],
         message="replay.alpha is an option of prioritized replay (algo=pddpg); algo=ddpg runs i.i.d. uniform replay"),
    case([RUN, "replay.prioritized=false", "replay.beta0=0.5", "--print-config"],
         message="replay.beta0 is an option of prioritized replay (algo=pddpg); replay.prioritized=false runs"),
    case([RUN, "resume={corrupt}"], message="{corrupt}/config.yaml is damaged: not valid YAML ("),
    case([EVALUATE, "{corrupt}"], message="{corrupt}/config.yaml is damaged: not valid YAML ("),
    case([RENDER, "{corrupt}"], message="{corrupt}/config.yaml is damaged: not valid YAML ("),
    case([PLOT, "{corrupt}"], message="{corrupt}/config.yaml is damaged: not valid YAML ("),
    case([RUN, "resume={damaged}"], message="no checkpoint of '{damaged}' can be read: checkpoint 800 cannot be read"),
    case([RUN, "resume={run}", "train.total_steps=80000"], message="cannot resume '{run}' with a different config "
         "(train.total_steps); only run.* options may change on resume"),
    case([RUN, "resume={run}", "train.learning_starts=5000"], message="cannot resume '{run}' with a different config "
         "(train.learning_starts); only run.* options may change on resume"),
    case([PLOT, "{run}", "--out", "/proc/nope"],
         message="--out '/proc/nope' cannot be written: No such file or directory; choose --out DIR"),
    case(["random_returns.py", "--tasks", "nope"], message="--tasks 'nope' is not an env; valid: halfcheetah,"),
    case(["paper_unpack.py", "/tmp/nonexistent.tar.gz"], message="archive '/tmp/nonexistent.tar.gz' does not exist"),
    case(["paper_unpack.py", "{run}/config.yaml"], message="'{run}/config.yaml' is not a tar archive"),
    case(["same_results.py", "--compare", "{cwd}/a.json", "{cwd}/b.json"], message="--compare '{cwd}/a.json' does not exist"),
    case(["same_results.py"], message="give --out FILE (to record a run) or --compare A B"),
    case(["paper_report.py", "/tmp/nonexistent_dir"], message="'/tmp/nonexistent_dir' is not a directory"),
    case(["dmc_report.py", "/tmp/nonexistent_dir"], message="no /tmp/nonexistent_dir/<task>/sweep.csv"),
    case(["laptop_report.py", "/tmp/nonexistent_dir"], message="/tmp/nonexistent_dir"),
]


def files(root: pathlib.Path) -> dict:
    """Every file and directory under root, with its size and modification time: what a command wrote."""
    out = {}
    for here, dirs, names in os.walk(root):
        for name in dirs + names:
            p = pathlib.Path(here) / name
            out[str(p.relative_to(root))] = (p.stat().st_size, p.stat().st_mtime_ns) if p.is_file() else "dir"
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """{run}: a tiny finished run; {corrupt}: a copy whose config.yaml does not parse; {damaged}: a copy none of
    whose checkpoints can be read."""
    root = tmp_path_factory.mktemp("runs")
    run = root / "run"
    proc = subprocess.run([sys.executable, "-m", RUN, *TINY, f"run.dir={run}"], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    corrupt, damaged = root / "corrupt", root / "damaged"
    shutil.copytree(run, corrupt)
    (corrupt / "config.yaml").write_text("env:\n  name: [fast\nseed: :\n")
    shutil.copytree(run, damaged)
    for f in (damaged / "checkpoints" / "800" / "state" / "d").iterdir():
        f.write_bytes(b"")
    return {"run": run, "corrupt": corrupt, "damaged": damaged}


def run_command(command, cwd, env):
    entry, *args = command
    argv = [str(ROOT / "experiments" / entry)] if entry.endswith(".py") else ["-m", entry]
    return subprocess.run([sys.executable, *argv, *args], capture_output=True, text=True, cwd=cwd, timeout=600,
                          env={**os.environ, "PYTHONPATH": str(ROOT), **env})


@pytest.mark.parametrize("command, code, message, lines, env", CASES)
def test_a_bad_input_is_one_line_its_exit_code_no_traceback_and_nothing_written(runs, tmp_path, command, code,
                                                                                message, lines, env):
    places = {**{k: str(v) for k, v in runs.items()}, "cwd": str(tmp_path)}
    fill = lambda text: text.format(**places)
    before = {name: files(path) for name, path in runs.items()}
    proc = run_command([fill(a) for a in command], tmp_path, env)
    err = proc.stderr.splitlines()
    assert proc.returncode == code, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr + proc.stdout and proc.stdout == "", (proc.stdout, proc.stderr)
    assert len(err) == lines and err[0].startswith("error: ") and fill(message) in err[0], proc.stderr
    assert list(tmp_path.iterdir()) == [], "written in the working directory"
    assert {name: files(path) for name, path in runs.items()} == before, "a run directory was changed"


def test_help_lists_the_envs_by_source_in_short_lines():
    proc = subprocess.run([sys.executable, "-m", RUN, "--help"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr
    from pddpg_jax.cli_config import group_options
    listing = [line for line in proc.stdout.splitlines() if any(f" {name}," in line for name in group_options("env"))]
    assert listing and all(len(line) <= 100 for line in listing), listing  # 39 env names made one line of 730 characters
    assert all(name in proc.stdout for name in group_options("env"))
    assert "    Brax (MJX): ant, fast, halfcheetah," in proc.stdout and "    gymnax (the gymnax extra): gymnax/" in proc.stdout


def test_an_interval_of_one_seed_is_not_available_rather_than_infinite(tmp_path):
    tiny = ["env=fast", "env.episode_length=20", "train.total_steps=800", "train.num_envs=8", "replay.capacity=4096",
            "agent.actor_hidden=[16,16]", "agent.critic_hidden=[16,16]", "train.num_eval_envs=2"]
    proc = subprocess.run([sys.executable, str(ROOT / "experiments" / "paper.py"), *tiny, "--variants", "pddpg:none",
                           "ddpg:none", "--seeds", "1", "--out", str(tmp_path / "x"), "--quiet"], capture_output=True,
                          text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    assert "inf]" not in proc.stdout and "[n/a (1 seed a side)]" in proc.stdout, proc.stdout
