"""What several test files share: a tiny training config on Brax's physics-free `fast` env; a fake run
directory as the CLI writes it."""
import json

import jax
import numpy as np
import yaml

from pddpg_jax.config import AgentConfig, Config, EnvConfig, NoiseConfig, ReplayConfig, TrainConfig


def small_config(noise="adaptive", prioritized=True, **train):
    t = dict(total_steps=640, num_envs=8, updates_per_iteration=2, batch_size=16, learning_starts=64,
             iterations_per_chunk=20, num_eval_envs=2, eval_every_chunks=2)
    t.update(train)
    return Config(env=EnvConfig(name="fast", episode_length=12), noise=NoiseConfig(kind=noise),
                  replay=ReplayConfig(capacity=512, prioritized=prioritized),
                  agent=AgentConfig(actor_hidden=(16,), critic_hidden=(16,)), train=TrainConfig(**t))


def leaves_close(a, b, **kw):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_allclose(x, y, **kw)


def fake_run_dir(path, env, algo, noise, seed, values, total, *overrides):
    """A run directory of `env` under preset=paper: its config.yaml and a reward history of `values`, one
    per epoch of 2,000 env steps (train.total_steps=`total`)."""
    from pddpg_jax.cli_config import compose
    path.mkdir(parents=True)
    cfg = compose([f"env={env}", "preset=paper", f"algo={algo}", f"noise={noise}", f"seed={seed}",
                   f"train.total_steps={total}", *overrides])
    (path / "config.yaml").write_text(yaml.safe_dump(cfg))
    rows = [{"env_steps": 2000 * (i + 1), "reward_history": None if v is None else float(v)}
            for i, v in enumerate(values)]
    (path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
