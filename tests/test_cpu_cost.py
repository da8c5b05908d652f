"""A run started on a CPU with a GPU's settings says what it costs before it compiles (issue 40: ant's
defaults showed `compiling the first chunk... ETA ?` for minutes, and nothing said they take days)."""
import pytest

import pddpg_jax as pj
from pddpg_jax import cpu_cost
from pddpg_jax.commands import run


def test_the_floor_counts_every_update_of_the_run():
    cfg = pj.Config(env="fast", train=dict(total_steps=10_000, num_envs=10, iterations_per_chunk=10,
                                           learning_starts=2_000, updates_per_iteration=3, batch_size=100))
    assert cpu_cost.num_updates(cfg) == (1_000 - 200) * 3  # no updates in the 2,000 warm-up steps
    assert cpu_cost.update_flops(100, actor_weights=10, critic_weights=20) == 2 * 100 * (4 * 10 + 7 * 20)


def test_the_matmul_rate_is_measured():
    assert 1e8 < cpu_cost.matmul_rate(n=128) < 1e14


class Compiling(Exception):
    """Raised where the run starts compiling (its initial state): what was printed before it is what counts."""


@pytest.fixture
def stop_where_compiling_starts(monkeypatch):
    def compiling(self):
        raise Compiling
    monkeypatch.setattr(run.Session, "start_or_resume", compiling)
    monkeypatch.setattr(cpu_cost, "matmul_rate", lambda: 50e9)  # a 2-core CPU's order, fixed for the test


def test_a_gpu_sized_run_on_a_cpu_says_so_in_one_line_before_compiling(tmp_path, capsys, stop_where_compiling_starts):
    # The library's defaults (ant's, for a GPU: 256-256 nets, 8 updates of batch 4,096 per step) on the cheap env.
    with pytest.raises(Compiling):
        run.main(["env=fast", "train.total_steps=6e7", f"run.dir={tmp_path / 'run'}"])
    lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith("on this CPU")]
    assert len(lines) == 1, lines
    assert lines[0].startswith("on this CPU the run takes more than ") and "468,024 updates of batch 4,096" in lines[0]
    assert "at the 50 GFLOP/s measured here" in lines[0] and lines[0].endswith(cpu_cost.CPU_RECIPE)


def test_the_cpu_recipe_says_nothing_of_its_cost(tmp_path, capsys, stop_where_compiling_starts):
    with pytest.raises(Compiling):
        run.main(["env=inverted_pendulum", f"run.dir={tmp_path / 'run'}"])
    assert "on this CPU" not in capsys.readouterr().out
