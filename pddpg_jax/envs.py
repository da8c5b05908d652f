"""Brax/MJX environments, vectorised, with auto-reset that keeps the true final observation.

`make_env` makes every source's env by name (pddpg_jax.env_registry: Brax's, dmc/<task>, gymnax/<id>);
each source's adapter has the Brax Env interface, so everything below runs on them unchanged.

`vectorize` batches an env with Brax's EpisodeWrapper (time limit, step counter) and, unless
auto_reset=False, wraps it in `AutoReset`: an env whose episode ends (termination or time limit) is
reset inside the same step. The real last observation is kept in `state.info["final_obs"]`, and
`step_outputs` separates `terminated` (no bootstrap) from time-limit `truncation` (bootstrap);
Brax's own AutoResetWrapper overwrites that observation with the reset one.

Two reset modes (RESET_MODES):
- "fresh" (default): the next episode starts from a fresh random initial state (and, for reacher, a
  fresh goal), drawn by the env's own reset with a per-env key that the state carries in
  `state.info["reset_key"]`, so a run stays reproducible from its reset key and resumable from a
  checkpointed state.
- "ahead": each env's next start is a fresh random state drawn ahead of time, once per training
  chunk (`draw_ahead`, which the trainer calls at every chunk's start), for envs whose reset is too
  dear to run every step (DMC's cheetah settles for 200 physics steps in its reset).
The costs are in AutoReset's docstring.
"""
from __future__ import annotations

import contextlib
import copy
import io
import warnings
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pddpg_jax import env_registry
from pddpg_jax.config import RESET_MODES

# MJX prints "Failed to import warp" when its optional Warp backend is absent; it is not used here.
with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
    warnings.simplefilter("ignore")
    from brax.envs.base import Env, State, Wrapper
    from brax.envs.wrappers.training import EpisodeWrapper, VmapWrapper


def make_env(name_or_env: Any, backend: str = "mjx", solver_iterations: int = 0, ls_iterations: int = 0) -> Env:
    """A single (unbatched) env by name (one of env_registry.ENVS: Brax's, dmc/<task>, gymnax/<id>), or the
    user's own object with the Env interface. solver_iterations / ls_iterations > 0 replace the env's MJX
    constraint-solver settings (Brax envs only). An unknown name raises ValueError, a source whose extra is
    not installed env_registry.MissingExtra: one line each."""
    env = env_registry.make(name_or_env, backend) if isinstance(name_or_env, str) else name_or_env
    return with_solver(env, solver_iterations, ls_iterations)


def with_solver(env: Env, iterations: int = 0, ls_iterations: int = 0) -> Env:
    """The env with `iterations` constraint-solver iterations and `ls_iterations` line-search steps
    (0 keeps the env's own). For MJX, Brax sets 1 and 4 for ant and humanoid but keeps the XML's
    values elsewhere (halfcheetah: 4 and 50, and its step costs ten times ant's). Fewer
    iterations change the physics, so they are an opt-in; fewer line-search steps alone gave the
    same trajectories, and the halfcheetah, hopper and walker2d groups set 4 (results/env_step.md)."""
    changes = {k: v for k, v in (("opt.iterations", iterations), ("opt.ls_iterations", ls_iterations)) if v}
    if not changes:
        return env
    if not hasattr(getattr(env, "sys", None), "tree_replace"):
        raise ValueError(f"env.solver_iterations / env.ls_iterations need an env with a Brax system (env.sys); "
                         f"{type(env).__name__} has none")
    env = copy.copy(env)  # the caller's env keeps its settings
    env.sys = env.sys.tree_replace(changes)
    return env


def strong_types(tree):
    """Drops JAX weak types. Brax's wrappers make some leaves weakly typed in reset and not in
    step (or the reverse); a state fed back into a jitted function then no longer matches the
    compiled signature and the whole program is silently compiled again on the next call."""
    return jax.tree.map(lambda x: jax.lax.convert_element_type(x, x.dtype) if isinstance(x, jax.Array) else x, tree)


# info entries that the wrappers manage, not the base env: EpisodeWrapper's record of the episode
# (its step counter restarts on the next step, in every mode) and AutoReset's own.
_WRAPPER_INFO = frozenset({"steps", "truncation", "episode_done", "episode_metrics", "final_obs", "reset_key",
                           "next_pipeline_state", "next_obs", "next_info"})
_RESET_STREAM = 0x5E5E7  # folded into the reset key: the per-env fresh-reset keys, apart from the first reset's


def _own_info(reset_info: dict, info: dict) -> dict:
    """The base env's own entries of a reset's info (a goal, a last action, a counter), those the running
    state also carries: what a new episode restarts, apart from the wrappers' bookkeeping."""
    return {k: v for k, v in reset_info.items() if k not in _WRAPPER_INFO and k in info}


def _where_done(done: jax.Array, new, old):
    """Per env (leading axis), `new` where done, else `old`, leaf by leaf, in old's dtype."""
    def pick(n, o):
        return jnp.where(done.reshape(done.shape + (1,) * (o.ndim - done.ndim)), n, o).astype(o.dtype)
    return jax.tree.map(pick, new, old)


class AutoReset(Wrapper):
    """Resets finished envs within the step, keeping the pre-reset obs in info["final_obs"].

    `env` is batched over a leading axis of keys: reset(keys) with keys of shape (num_envs, ...)
    (Brax's VmapWrapper without a batch_size). reset(key) splits `key` into num_envs keys, exactly
    as VmapWrapper(batch_size=num_envs) does, so both modes start from the same states.

    mode="fresh": the state carries one PRNG key per env, info["reset_key"] (num_envs keys, drawn
      from fold_in(key, _RESET_STREAM)); every step splits each, and runs a full reset of all
      num_envs envs with the split-off keys, taken (jnp.where) only where an episode just ended:
      pipeline_state, obs and the base env's own info entries (a goal, a last action, a counter:
      whatever its reset makes) become the new episode's; reward, done, metrics, final_obs and
      EpisodeWrapper's truncation / episode_metrics stay those of the step that ended it.
      Cost per step: one vmapped env.reset of every env (for MJX: the reset's random draws,
      mjx.make_data and one mjx.forward, about the cost of one of the n_frames physics substeps
      the step itself runs, 5 for ant and humanoid), one select over the pipeline state, and a
      split of num_envs keys: 15-17% of the raw env rate against replaying each env's first state,
      as Brax does (experiments/results/env_step.md). It is paid whether or not any env is done, so
      the rate does not depend on how often episodes end. Memory: the state keeps one key per env (8
      bytes for a raw uint32 key); the reset's output is a temporary of one pipeline state per env
      inside the step.
      Not done: resetting only when some env is done (lax.cond). Under vmap over seeds a cond
      becomes a select that runs both branches; on GPU, XLA's conditional copies its predicate
      to the host and waits, every step; and with thousands of envs and early terminations
      (ant, humanoid) some env is done on almost every step. It would save time only for envs
      that end by the time limit alone (all envs of a batch then end on the same step).
    mode="ahead": a finished env is put back, with one select per step, to info["next_pipeline_state"] /
      ["next_obs"] / ["next_info"] (the base env's own entries, restarted as in "fresh"), which
      `draw_ahead` redraws for every env
      with one full reset, keys split from info["reset_key"] as in "fresh". reset draws them once;
      the trainer draws them again at the start of every chunk. Cost: one reset of every env per
      chunk instead of per step, and one extra pipeline state per env. Every episode
      starts fresh unless an env ends two within one chunk (the second then starts where the first
      did): exact for envs that end by the time limit alone when the chunk's steps are no more than
      an episode's. DMC's cheetah, whose reset runs 200 physics steps, stepped 99 times faster raw on
      a CPU than with "fresh" (experiments/results/reset_ahead.md), and its training ran 4.2M env steps
      in 451 s on an H100 where "fresh" ran 51,200 in 481 s (sharing the card with two other runs).
    """

    def __init__(self, env: Env, num_envs: int, mode: str = "fresh"):
        super().__init__(env)
        if mode not in RESET_MODES:
            raise ValueError(f"reset={mode!r} is not a reset mode; valid: {', '.join(RESET_MODES)}")
        self.num_envs, self.mode = num_envs, mode

    def reset(self, rng: jax.Array) -> State:
        state = self.env.reset(jax.random.split(rng, self.num_envs))
        info = dict(state.info, final_obs=state.obs)
        info["reset_key"] = jax.random.split(jax.random.fold_in(rng, _RESET_STREAM), self.num_envs)
        state = strong_types(state.replace(info=info))
        return self.draw_ahead(state) if self.mode == "ahead" else state

    def _split_reset_keys(self, info: dict) -> jax.Array:
        """Splits each env's reset key in place; returns the split-off keys for this reset."""
        keys = jax.vmap(jax.random.split)(info["reset_key"])  # (num_envs, 2, ...)
        info["reset_key"] = keys[:, 0]
        return keys[:, 1]

    def draw_ahead(self, state: State) -> State:
        """mode="ahead": every env's next start, drawn now by one reset of all envs. Other modes: state."""
        if self.mode != "ahead":
            return state
        info = dict(state.info)
        new = self.env.reset(self._split_reset_keys(info))
        info.update(next_pipeline_state=new.pipeline_state, next_obs=new.obs,
                    next_info=_own_info(new.info, info))
        return strong_types(state.replace(info=info))

    def step(self, state: State, action: jax.Array) -> State:
        info = dict(state.info)
        if "steps" in info:
            info["steps"] = jnp.where(state.done, 0, info["steps"])
        if self.mode == "fresh":
            reset_keys = self._split_reset_keys(info)
        state = self.env.step(state.replace(done=jnp.zeros_like(state.done), info=info), action)
        done, info = state.done, dict(state.info, final_obs=state.obs)
        if self.mode == "fresh":
            new = self.env.reset(reset_keys)
            own = _own_info(new.info, info)
            info.update(_where_done(done, own, {k: info[k] for k in own}))
            new_pipeline_state, new_obs = new.pipeline_state, new.obs
        else:  # ahead
            own = info["next_info"]
            info.update(_where_done(done, own, {k: info[k] for k in own}))
            new_pipeline_state, new_obs = info["next_pipeline_state"], info["next_obs"]
        return strong_types(state.replace(pipeline_state=_where_done(done, new_pipeline_state, state.pipeline_state),
                                          obs=_where_done(done, new_obs, state.obs), info=info))


def draw_ahead(env: Env, state: State) -> State:
    """The trainer's call at each chunk's start: a vectorised env in reset mode "ahead" redraws its
    envs' next starts; any other env returns state as it is."""
    return env.draw_ahead(state) if isinstance(env, AutoReset) else state


def vectorize(env: Env, num_envs: int, episode_length: int, action_repeat: int = 1,
              auto_reset: bool = True, reset: str = "fresh") -> Env:
    """Batched env: reset(key) gives num_envs states; step takes actions of shape (num_envs, A).
    With auto_reset, a finished env is reset within the step, from a fresh random initial state
    (reset="fresh") or from one drawn ahead at a chunk's start (reset="ahead"); see AutoReset for
    what each costs."""
    if reset not in RESET_MODES:
        raise ValueError(f"reset={reset!r} is not a reset mode; valid: {', '.join(RESET_MODES)}")
    env = EpisodeWrapper(env, episode_length, action_repeat)
    if not auto_reset:
        return VmapWrapper(env, batch_size=num_envs)  # reset(key) splits the key into num_envs
    return AutoReset(VmapWrapper(env), num_envs, reset)  # AutoReset splits the key


def observation_size(env: Env) -> int:
    """The env's observation width, from the shapes of an abstract reset. Brax's own
    `env.observation_size` runs a real reset op by op, which compiles hundreds of tiny programs
    (about 35 s for ant on a CPU) every time a trainer is built."""
    obs = jax.eval_shape(env.reset, jax.random.PRNGKey(0)).obs
    return int(obs.shape[-1])


def action_bounds(env: Env) -> tuple[np.ndarray, np.ndarray]:
    """Per-dimension (low, high) of the env's controls: a source adapter's own (`control_bounds`), else the
    MuJoCo model's control range, [-1, 1] where the model sets no limit."""
    own = getattr(env, "control_bounds", None)
    if own is not None:
        return own
    size = env.action_size
    low, high = -np.ones(size, np.float32), np.ones(size, np.float32)
    model = getattr(getattr(env, "sys", None), "mj_model", None)
    if model is not None and model.nu == size:
        limited = np.asarray(model.actuator_ctrllimited, bool)
        ranges = np.asarray(model.actuator_ctrlrange, np.float32)
        low = np.where(limited, ranges[:, 0], low).astype(np.float32)
        high = np.where(limited, ranges[:, 1], high).astype(np.float32)
    return low, high


def step_outputs(state: State) -> dict[str, jax.Array]:
    """What the learner needs from a step: reward, the real next obs, termination vs truncation."""
    truncated = state.info["truncation"]
    done = state.done
    return {
        "reward": state.reward,
        "next_obs": state.info["final_obs"],
        "terminated": done * (1.0 - truncated),
        "done": done,
    }

