"""solver_check against cases whose answer is known: an env compared with itself moves nothing,
and a much cheaper solver on a model with constraints (reacher's elbow limit) moves something."""
import sys
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).parent.parent / "experiments"))
import solver_check  # noqa: E402

from pddpg_jax.envs import make_env  # noqa: E402

ENV, NUM_ENVS, STEPS = "reacher", 4, 60  # reacher never terminates; its elbow reaches its limit by step 60


def test_an_env_compared_with_itself_moves_nothing():
    own = make_env(ENV, "mjx").sys.opt
    r = solver_check.check(ENV, int(own.iterations), int(own.ls_iterations), NUM_ENVS, STEPS)
    assert r["solver"]["own"] == r["solver"]["cheap"]  # a copy of the env, with the same settings
    assert r["one_step"]["states"] == NUM_ENVS * STEPS
    for error in ("obs", "reward"):
        assert r["one_step"][error] == (0.0, 0.0, 0.0)
    ret = r["rollout"]["return"]
    assert ret["mean"][0] == ret["mean"][1] and ret["paired"] == (0.0, 0.0) and ret["z"] == 0.0
    assert ret["sd"][0] > 0  # the envs differ from each other: the zero above is not a constant


def test_a_much_cheaper_solver_moves_the_physics():
    own, cheap = make_env(ENV, "mjx"), make_env(ENV, "mjx", 1, 1)
    state = solver_check.initial_states(own, 0, NUM_ENVS)
    actions = solver_check.random_actions(own, 0, STEPS, NUM_ENVS)
    out = jax.jit(lambda s, a: solver_check.one_step(own, cheap, s, a))(state, actions)
    errors = solver_check.one_step_errors({k: np.asarray(v) for k, v in out.items()})
    assert errors["obs"][2] > 1e-3 and errors["reward"][2] > 0
