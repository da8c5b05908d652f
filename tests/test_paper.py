"""experiments/paper.py and `python -m pddpg_jax.plot`, at a tiny size: one experiment, interrupted
and continued, then its figures and statistics."""
import subprocess
import sys
import pathlib

import pytest

from pddpg_jax.metrics_log import read_jsonl, read_rows

ROOT = pathlib.Path(__file__).resolve().parents[1]
# preset=paper (the default) at a toy size: 4 chunks of 200 env steps per seed, episodes of 20 steps.
TINY = ["env=fast", "env.episode_length=20", "train.total_steps=800", "train.num_envs=8", "train.updates_per_iteration=4",
        "replay.capacity=4096", "agent.actor_hidden=[16,16]", "agent.critic_hidden=[16,16]", "train.num_eval_envs=2",
        "train.eval_every_chunks=2"]
VARIANTS = ["--variants", "pddpg:none", "ddpg:none", "--seeds", "2"]


def paper(*args):
    return subprocess.run([sys.executable, str(ROOT / "experiments" / "paper.py"), *args], capture_output=True,
                          text=True, timeout=900)


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper") / "fast"
    stopped = paper(*TINY, *VARIANTS, "--out", str(out), "--seconds", "0", "--quiet")  # stops after one chunk
    finished = paper(*TINY, *VARIANTS, "--out", str(out), "--quiet")
    return out, stopped, finished


def test_an_interrupted_experiment_continues_where_it_stopped(experiment):
    out, stopped, finished = experiment
    assert stopped.returncode == 130 and "stopped; run the same command again" in stopped.stdout, stopped.stderr
    assert finished.returncode == 0, finished.stderr
    assert "2 variants x 2 seeds of fast in one program (4 runs)" in finished.stdout
    assert "resuming from env step 200" in finished.stdout
    for variant in ("pddpg-none", "ddpg-none"):
        assert (out / variant / "done").exists()
        rows = [read_jsonl(str(out / variant / f"seed{k}" / "metrics.jsonl")) for k in range(2)]
        for seed_rows in rows:  # every chunk once, in order, nothing duplicated by the restart
            assert [r["env_steps"] for r in seed_rows] == [200, 400, 600, 800]
            assert [r["eval_return"] is not None for r in seed_rows] == [False, True, False, True]
            assert all(r["reward_history"] is not None for r in seed_rows)
        assert rows[0][-1]["critic_loss"] != rows[1][-1]["critic_loss"]  # two seeds, two runs
    assert "seed: 1" in (out / "ddpg-none" / "seed1" / "config.yaml").read_text()


def test_the_experiment_ends_with_the_papers_figure_and_the_statistics(experiment):
    out, _, finished = experiment
    assert (out / "fig1_reward_history.png").stat().st_size > 0  # PDDPG vs DDPG without noise, a panel per env
    summary = (out / "summary.md").read_text()
    assert "| fast | PDDPG | none | 2 |" in summary and "| fast | DDPG | none | 2 |" in summary
    assert "| fast | none | " in summary.split("P(PDDPG > DDPG)")[1]


def test_plot_reads_any_set_of_runs(experiment, tmp_path):
    out, _, _ = experiment
    proc = subprocess.run([sys.executable, "-m", "pddpg_jax.plot", str(out / "pddpg-none"), str(out / "ddpg-none"),
                           "--out", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "4 finished runs in 2 groups, 0 unfinished" in proc.stdout and (tmp_path / "fig1_reward_history.png").exists()
    missing = subprocess.run([sys.executable, "-m", "pddpg_jax.plot", str(tmp_path / "nowhere")], capture_output=True,
                             text=True, timeout=120)
    assert missing.returncode == 2 and missing.stderr.startswith("error: ") and len(missing.stderr.splitlines()) == 1


@pytest.mark.parametrize("args, message", [
    (["--variants", "pddpg:loud"], "--variants 'pddpg:loud' is not a variant; valid: ddpg:none,"),
    (["algo=ddpg"], "algo=ddpg: the experiment sets algo, noise and seed itself"),
    (["--seeds", "0"], "--seeds=0 must be >= 1"),
    (["--first-seed", "-1"], "--first-seed=-1 must be >= 0"),
    (["train.num_envs=0"], "train.num_envs=0 must be > 0"),
])
def test_bad_arguments_are_one_line_and_exit_2(tmp_path, args, message):
    proc = paper(*TINY, *args, "--out", str(tmp_path / "x"))
    assert proc.returncode == 2 and proc.stderr.startswith("error: ") and message in proc.stderr, proc.stderr
    assert len(proc.stderr.splitlines()) == 1 and not (tmp_path / "x").exists()


class Built(Exception):
    """Raised in place of building the grid's trainer: the experiment got that far."""


def test_an_experiment_of_part_of_a_chunk_says_first_how_it_is_rounded_as_run_does(tmp_path, monkeypatch, capsys):
    import pddpg_jax as pj
    monkeypatch.syspath_prepend(str(ROOT / "experiments"))
    import paper as paper_script

    def build(cfg, **_):
        raise Built
    monkeypatch.setattr(pj, "make_trainer", build)
    short = [a for a in TINY if not a.startswith("train.total_steps")]
    with pytest.raises(Built):  # an override after the options, as one adds to a command line
        paper_script.main([*short, "--variants", "pddpg:none", "--seeds", "1", "--out", str(tmp_path / "x"),
                           "train.total_steps=750"])
    assert capsys.readouterr().out.splitlines()[0] == ("train.total_steps=750 is rounded up to 800 env steps = 4 "
                                                       "chunks of 200 (train.num_envs x train.iterations_per_chunk)")


def test_another_experiment_in_the_same_directory_is_refused(experiment):
    out, _, _ = experiment
    proc = paper(*TINY, "--variants", "pddpg:ou", "--out", str(out))
    assert proc.returncode == 2 and "holds another experiment" in proc.stderr


def test_a_packed_task_unpacks_with_the_same_metrics(experiment, tmp_path):
    # What gpu_suite.sh's paper part sends back: the task without its metrics.jsonl (its CSV is read instead).
    import tarfile
    out, _, _ = experiment
    archive = tmp_path / "paper_fast.tar.xz"
    with tarfile.open(archive, "w:xz") as tar:
        tar.add(out, arcname="fast", filter=lambda m: None if m.name.endswith("metrics.jsonl") else m)
    proc = subprocess.run([sys.executable, str(ROOT / "experiments" / "paper_unpack.py"), str(archive),
                           "--into", str(tmp_path / "results")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "fast: 4 runs, finished" in proc.stdout
    for run in ("pddpg-none/seed0", "ddpg-none/seed1"):
        unpacked = tmp_path / "results" / "fast" / run
        assert not (unpacked / "metrics.jsonl").exists()
        assert read_rows(str(unpacked)) == read_jsonl(str(out / run / "metrics.jsonl"))
    assert (tmp_path / "results" / "fast" / "summary.md").read_text() == (out / "summary.md").read_text()
