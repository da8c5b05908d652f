"""The README's and docs/' code and commands run as written, cheaply, and the paths they name exist.

- Python blocks are exec'd in order, at a tiny size: `pddpg_jax.Config` and `pddpg_jax.config_from_cli` are
  swapped for a config that trains Brax's physics-free `fast` env for a few hundred steps (the overrides a
  block gives `config_from_cli` are still checked by the real one).
- Shell commands: `python -m pddpg_jax.run ...` runs in-process with `--print-config` appended (which
  composes and validates the whole config and trains nothing); `.evaluate`, `.render` and `.plot` answer
  `--help`; an `experiments/` script exists, knows every `--option` given and its `key=value` overrides
  compose; a `gpu_suite.sh` part exists; a pip extra exists.
- Every repository path in a code span or a link exists, nothing outside the repository is named, and
  experiments/results/README.md names every file under experiments/results/.
"""
import contextlib
import io
import pathlib
import re
import shlex

import numpy as np
import pytest

import pddpg_jax
from helpers import small_config
from pddpg_jax import cli_config

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
RESULTS = ROOT / "experiments" / "results"
PAGES = [README, *sorted((ROOT / "docs").glob("*.md")), RESULTS / "README.md"]
# Where a bare name in a code span may live (`train.md`, `bench_replay.py`, `stopping.py`, ...).
BASES = [ROOT, ROOT / "experiments", RESULTS, ROOT / "pddpg_jax", ROOT / "pddpg_jax" / "commands",
         ROOT / "pddpg_jax" / "sources", ROOT / "pddpg_jax" / "conf"]
# Names of what a command writes (not in the repository), and of OpenAI baselines' files and logs (docs/paper.md).
OUTPUTS = {"config.yaml", "sessions.jsonl", "metrics.jsonl", "metrics.csv", "tensorboard/", "learning_curve.png",
           "summary.md", "claims.md", "sweep.md", "sweep.csv", "sweep.png", "policy.gif", ".lock", "checkpoints/",
           "log.txt", "run.log", "peers.md", "curves.jsonl", "gpu.txt", "parts.txt", "card.txt", "command.txt",
           "commit.txt", "experiment.yaml", "done", "/tmp"}
FOREIGN = {"baselines/ddpg", "training.py", "ddpg.py", "models.py", "common/mpi_running_mean_std.py",
           "rollout/return", "rollout/return_history"}
# Paths that other branches of issue 41 create (the Pallas learner's move): allowed to be missing only while
# the code they replace is still in place.
PENDING = {"pddpg_jax/experimental/fused/": ROOT / "pddpg_jax" / "fused.py"}
EXTENSIONS = (".py", ".md", ".sh", ".yaml", ".png", ".jsonl", ".csv", ".txt", ".log", ".toml")


def text(page):
    return page.read_text()


def python_blocks(page):
    return re.findall(r"```python\n(.*?)```", text(page), re.S)


def code_spans(page):
    body = re.sub(r"```.*?```", "", text(page), flags=re.S)
    return [m.replace("\n", " ") for m in re.findall(r"`([^`]+)`", body)]


def shell_commands(page):
    """Every command line of the page's bash blocks (continuations joined, comments dropped) and every
    inline `python -m pddpg_jax...` / `python experiments/...` code span."""
    found = []
    for block in re.findall(r"```bash\n(.*?)```", text(page), re.S):
        for line in block.replace("\\\n", " ").splitlines():
            line = re.sub(r"(^|\s)#.*", "", line).strip()
            if line:
                found.append(line)
    found += [s for s in code_spans(page) if re.match(r"python -m pddpg_jax\.|python experiments/", s)]
    return found


def all_commands():
    return [(page.relative_to(ROOT).as_posix(), cmd) for page in PAGES for cmd in shell_commands(page)]


def placeholder(token):
    return any(mark in token for mark in ("<", ">", "...", "*", "HOST0"))


def tiny_config(env="ant", noise="adaptive", **sections):
    """Whatever a page asks for, the same kind of run at a tiny size."""
    return small_config(noise if isinstance(noise, str) else noise.kind, total_steps=320)


def tiny_config_from_cli(overrides=()):
    pddpg_jax.cli_config.config_from_cli(overrides)  # the real one: a bad key in a page fails here
    return tiny_config()


@pytest.fixture
def tiny(monkeypatch):
    monkeypatch.setattr(pddpg_jax, "Config", tiny_config)
    monkeypatch.setattr(pddpg_jax, "config_from_cli", tiny_config_from_cli)


# --- the README --------------------------------------------------------------------------------------------

def test_the_readme_is_short_and_names_nothing_outside_the_repository():
    lines = text(README).splitlines()
    assert len(lines) <= 220, len(lines)
    for page in PAGES:
        assert "../shared" not in text(page) and "fetch_wheels" not in text(page), page


def test_the_readme_shows_the_library_tour():
    assert len(python_blocks(README)) == 2


def test_every_python_block_runs_as_written(tiny, capsys):
    namespace = {}
    tour, chunked = python_blocks(README)
    exec(compile(tour, "README.md (library tour)", "exec"), namespace)
    assert len(capsys.readouterr().out.splitlines()) == 1  # the single run's last eval return
    assert np.asarray(namespace["metrics"]["eval_return"]).shape == (2, 2)  # 2 vmapped runs, 2 chunks
    np.testing.assert_allclose(namespace["states"].hparams.alpha, [0.6, 0.0])
    exec(compile(chunked, "README.md (chunked loop)", "exec"), namespace)
    printed = capsys.readouterr().out.splitlines()
    assert len(printed) == 1 and printed[0].startswith("320 ")  # evaluated after the last chunk
    (buffer,) = python_blocks(ROOT / "docs" / "library.md")
    exec(compile(buffer, "docs/library.md (replay buffer)", "exec"), namespace)
    assert int(namespace["state"].size) == 8 and namespace["batch"]["obs"].shape == (4, 3)
    assert float(namespace["weights"].max()) == pytest.approx(1.0)
    others = [p for p in PAGES if p not in (README, ROOT / "docs" / "library.md") and python_blocks(p)]
    assert not others, f"{others}: a python block this test does not run"


def test_the_tours_config_is_the_command_lines_cpu_recipe():
    cfg = pddpg_jax.config_from_cli(["env=inverted_pendulum"])
    assert cfg == cli_config.parse(["env=inverted_pendulum"])[0]
    assert cfg.agent.actor_hidden == (64, 64) and cfg.train.num_envs == 8 and cfg.train.total_steps == 40_000
    assert cfg != pddpg_jax.Config(env="inverted_pendulum")  # the library's defaults are ant's, for a GPU
    for cli_only in ("run.dir=x", "resume=runs/x"):
        with pytest.raises(cli_config.UsageError, match="command-line option"):
            pddpg_jax.config_from_cli(["env=inverted_pendulum", cli_only])


def test_ci_runs_the_readmes_install_and_test_command():
    # CI must install and test exactly as the README's set-up says (CI's pip is only quieter).
    setup = re.search(r"# 2\. install and run the test suite.*?\n(python3 -m venv [^\n]*)\n", text(README), re.S)
    ci = (ROOT / ".ci" / "run").read_text()
    assert setup and setup.group(1).replace("pip install -e", "pip install -q -e") in ci.splitlines()
    train = "python3 -m venv .venv && . .venv/bin/activate && pip install -e . && python -m pddpg_jax.run env=ant noise=adaptive"
    assert train in text(README).splitlines()


def test_the_rounding_example_is_what_the_run_prints():
    from pddpg_jax.commands.run import rounding_note
    quoted = re.search(r"`env=ant\s+train.total_steps=2e6` prints `([^`]+)`", text(ROOT / "docs" / "command_line.md"))
    assert quoted, "docs/command_line.md's rounding example"
    assert rounding_note(cli_config.parse(["env=ant", "train.total_steps=2e6"])[0]) == " ".join(quoted.group(1).split())


def test_importing_the_replay_buffers_needs_jax_and_flax_only():
    import subprocess
    import sys
    code = "import sys, pddpg_jax.replay; print(sorted(m for m in ('brax', 'mujoco', 'flax') if m in sys.modules))"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.stdout.strip() == "['flax']", proc.stderr


# --- every command of the README and docs/ -------------------------------------------------------------------

def check_command(cmd):
    """Runs or checks one documented command cheaply; returns what it did ('' for a line that is not one)."""
    tokens = shlex.split(re.sub(r"<[^>]*>", "<x>", cmd))  # a placeholder <run dir> is one token
    while tokens and re.match(r"^[A-Z_]+=", tokens[0]):  # MUJOCO_GL=egl python ...
        tokens = tokens[1:]
    if tokens[:2] == ["python3", "-m"] and tokens[2] == "venv":
        return ""  # the set-up lines: test_ci_runs_the_readmes_install_and_test_command
    if tokens[:2] == ["pip", "install"]:
        pyproject = (ROOT / "pyproject.toml").read_text().split("[project.optional-dependencies]")[1].split("\n[")[0]
        extras = re.findall(r"^([\w-]+) = \[", pyproject, re.M)
        for spec in tokens[2:]:
            for extra in re.findall(r"\.\[([^\]]+)\]", spec):
                assert set(extra.split(",")) <= set(extras), spec
        return "pip"
    if tokens[0] == "bash":
        script = ROOT / tokens[1]
        assert script.is_file(), tokens[1]
        for part in tokens[2:]:
            assert re.search(rf"^\s*{re.escape(part)}\)", script.read_text(), re.M), f"{tokens[1]} has no part {part}"
        return "bash"
    assert tokens[0] == "python", cmd
    if tokens[1] == "-c":
        return ""  # the multi-host line (docs/devices.md) needs several hosts
    if tokens[1] == "-m":
        module, args = tokens[2], tokens[3:]
        assert module.startswith("pddpg_jax."), cmd
        return check_module(module, args)
    script = ROOT / tokens[1]
    assert script.is_file(), tokens[1]
    return check_script(script, tokens[2:])


def check_module(module, args):
    if module == "pddpg_jax.run":
        from pddpg_jax.commands import run
        sources = (ROOT / "pddpg_jax" / "commands" / "run.py").read_text() + pathlib.Path(cli_config.__file__).read_text()
        if "--list-envs" in args and "--list-envs" not in sources:
            return "pending"  # lands with issue 41's env registry
        out = io.StringIO()
        if "--help" in args or "--list-envs" in args:
            with contextlib.redirect_stdout(out):
                assert run.main(args) == 0
            return "run " + " ".join(args)
        resume = cli_config.resume_of(args)
        if resume:  # a run directory the docs make up: the rest of the line must still be valid
            assert resume.startswith("runs/") or placeholder(resume), resume
            args = [a for a in args if not a.startswith("resume=")]
        args = [a for a in args if not placeholder(a)]
        with contextlib.redirect_stdout(out):
            assert run.main(args + ["--print-config"]) == 0, args
        assert out.getvalue().startswith("choices:")
        return "run " + " ".join(args) + " --print-config"
    name = module.split(".", 1)[1]
    assert name in ("evaluate", "render", "plot"), module
    for path in args:
        if not path.startswith("-") and not placeholder(path) and not path.startswith(("runs/", "/tmp")):
            assert (ROOT / path).exists(), path
    command = __import__(f"pddpg_jax.commands.{name}", fromlist=["main"])
    with contextlib.redirect_stdout(io.StringIO()), pytest.raises(SystemExit) as done:
        command.main(["--help"])
    assert done.value.code == 0
    return f"{name} --help"


def check_script(script, args):
    from pddpg_jax.config import TRACED_FIELDS
    source = script.read_text()
    overrides = []
    for i, token in enumerate(args):
        if args[i - 1] == "--grid" or (i > 1 and "=" in token and args[i - 2] == "--grid"):
            assert token.split("=")[0] in TRACED_FIELDS.values(), f"--grid {token}"  # sweep.py's traced keys
        elif token.startswith("--"):
            assert re.search(rf"[\"']{re.escape(token.split('=')[0])}[\"']", source), f"{script.name}: {token}"
        elif "=" in token and not any(a.startswith("--") for a in args[:i]):
            overrides.append(token)
        elif "/" in token and not args[i - 1].startswith("--out") and not placeholder(token):
            assert (ROOT / token).exists(), token
    if script.name == "paper.py" and not any(o.startswith("preset=") for o in overrides):
        overrides.append("preset=paper")  # paper.py's default
    if overrides:
        cli_config.parse(overrides)  # a bad key or value is a UsageError
    return f"{script.name} {' '.join(overrides)}"


def test_every_documented_command_runs_or_checks():
    done = {(page, cmd): check_command(cmd) for page, cmd in all_commands()}
    ran = [what for what in done.values() if what.startswith("run ")]
    assert len(ran) >= 8, done  # the README's and docs/command_line.md's lines at least
    assert any(what.startswith("paper.py") for what in done.values())


@pytest.mark.parametrize("bad", ["python -m pddpg_jax.run env=ant train.total_stepz=1",
                                 "python -m pddpg_jax.run env=antt",
                                 "python experiments/sweep.py env=ant --seedz 2 --out x",
                                 "python experiments/sweep.py env=ant --grid agent.actor_hidden=1,2 --out x",
                                 "python experiments/paper.py env=hopper noise.delta=-1 --out x",
                                 "python -m pddpg_jax.plot experiments/results/no_such_dir",
                                 "bash experiments/gpu_suite.sh no_such_part",
                                 "pip install -e '.[no_such_extra]'"])
def test_a_wrong_command_fails_the_check(bad, capsys):
    with pytest.raises((AssertionError, cli_config.UsageError)):
        check_command(bad)


# --- paths -------------------------------------------------------------------------------------------------

def path_tokens(page):
    """The repository paths a page names: code spans that look like paths, and relative link targets."""
    tokens = []
    for span in code_spans(page):
        for token in span.split():
            token = token.strip(",;:()")
            if ("/" in token or token.endswith(EXTENSIONS)) and re.fullmatch(r"[\w.\-/<>]+", token) \
                    and "=" not in token and not re.fullmatch(r"[\d.]+", token):
                tokens.append(token)
    links = [t for t in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text(page)) if "://" not in t]
    return tokens, links


def path_exists(page, token):
    from pddpg_jax.env_registry import names as all_env_names
    if token in OUTPUTS or token in FOREIGN or token in all_env_names() or placeholder(token) \
            or token.startswith(("runs/", "/tmp", "$")):
        return True
    if token in PENDING and PENDING[token].exists():
        return True
    return any((base / token).exists() for base in [page.parent, *BASES])


def test_every_named_path_exists():
    missing = []
    for page in PAGES:
        tokens, links = path_tokens(page)
        missing += [(page.name, t) for t in tokens if not path_exists(page, t)]
        for link in links:
            target = (page.parent / link).resolve()
            assert target.is_relative_to(ROOT), f"{page.name} links outside the repository: {link}"
            if not target.exists():
                missing.append((page.name, link))
    assert not missing, missing


def test_a_wrong_path_fails_the_check():
    page = ROOT / "docs" / "benchmarks.md"
    assert path_exists(page, "bench_replay.py") and path_exists(page, "experiments/results/train.md")
    for wrong in ("bench_replay2.py", "experiments/results/paper/hoper/", "pddpg_jax/conf/env/antt.yaml"):
        assert not path_exists(page, wrong), wrong


def covered(relative, named):
    collapsed = re.sub(r"/(?:p?ddpg)-(?:none|gaussian|ou|adaptive)/", "/<algo>-<noise>/", "/" + relative)[1:]
    collapsed = re.sub(r"(^|/)seed\d+/", r"\1seed<k>/", collapsed)
    parts = collapsed.split("/")
    return collapsed in named or any("/".join(parts[:i]) + "/" in named for i in range(1, len(parts)))


def test_the_results_index_names_every_results_file():
    index = RESULTS / "README.md"
    named = {t for span in code_spans(index) for t in span.split()}
    files = [p.relative_to(RESULTS).as_posix() for p in RESULTS.rglob("*") if p.is_file() and p != index]
    assert files and not [f for f in files if not covered(f, named)]
    assert not covered("no_such_file.md", named) and covered("laptop/pendulum/ddpg-ou/seed3/metrics.csv", named)
