"""How one program's phases map over its runs: one run, or a grid whose variants each run their own code.

The training loop (train.py) is written once, phase by phase, against a `Runs` mapper:

    runs.each(fn)(*args)                     fn per run: the env step, the agent's update, the curves
    runs.by_noise(fn, states, *args)         fn(exploration, state, *args) -> (out, state), per noise group
    runs.by_replay(fn, states, hp, *args)    fn(buffer, state, *args) -> (out, state), per replay group
    runs.split(keys, n)                      n keys for each run, the n first (what a scan takes)

A grouped phase's `out` is per run (None: nothing) and comes back along the run axis; its `state` is the
group's new state (None where the phase only reads it), which comes back as the group states' tuple.

`OneRun` calls every phase as it is: the lean program of one run, which `jax.vmap` may still map
over seeds at the call site. `Grid` holds the runs of several variants along a leading run axis:
the phases every run shares are vmapped over all the runs, and the exploration and the replay,
where variants differ, are vmapped over each group of runs that share a noise kind (a replay kind)
with that group's own component, on a state kept per group. So no run computes another variant's
sampler or noise, and each group's large arrays (buffers, perturbations) are written in place: only
the small per-run values a phase reads or makes (observations, actions, batches, TD errors) are
gathered from and scattered back to the run axis.

In a grid the counters `env_steps` and `updates` are one scalar for all the runs (they advance in
lockstep), so the schedule's predicates (learning_starts, adapt_every, evaluation) stay conditionals
rather than becoming selects that compute both branches for every run.
"""
from __future__ import annotations

import functools
from typing import Any, Callable, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np


class Group(NamedTuple):
    """The runs (indices into the run axis, ascending) that share one component."""
    component: Any                 # an Exploration, or a (Hyperparams -> ReplayBuffer) maker
    runs: np.ndarray


def _take(tree, runs: np.ndarray, size: int):
    """The rows `runs` of every leaf (leading axis `size`): a slice where they are contiguous."""
    if len(runs) == size:
        return tree
    if np.all(np.diff(runs) == 1):
        return jax.tree.map(lambda x: jax.lax.slice_in_dim(x, int(runs[0]), int(runs[-1]) + 1), tree)
    return jax.tree.map(lambda x: x[runs], tree)


def _assemble(parts: Sequence, groups: Sequence[Group], size: int):
    """One run-axis pytree from each group's rows (None where the groups give None)."""
    if all(p is None for p in parts):
        return None
    order = np.concatenate([g.runs for g in groups])
    joined = jax.tree.map(lambda *x: jnp.concatenate(x), *parts) if len(parts) > 1 else parts[0]
    if np.array_equal(order, np.arange(size)):
        return joined
    return jax.tree.map(lambda x: x[np.argsort(order)], joined)


class OneRun(NamedTuple):
    """The phases of one run, called as they are."""
    exploration: Any
    make_buffer: Callable          # Hyperparams -> ReplayBuffer

    def each(self, fn):
        return fn

    def by_noise(self, fn, state, *args):
        return fn(self.exploration, state, *args)

    def by_replay(self, fn, state, hp, *args):
        return fn(self.make_buffer(hp), state, *args)

    def split(self, key, n: int):
        return jax.random.split(key, n)

    def noise_metrics(self, state) -> dict:
        return self.exploration.metrics(state)


class Grid(NamedTuple):
    """Runs along a leading axis of `size`; `noise` and `replay` group them by component."""
    size: int
    noise: tuple[Group, ...]
    replay: tuple[Group, ...]

    def each(self, fn):
        return jax.vmap(fn)

    def _by(self, groups: tuple[Group, ...], call_of: Callable, states, args):
        """call_of(group)(state, *args) vmapped over each group's runs, on its own state."""
        outs, new_states = [], []
        for g, state in zip(groups, [None] * len(groups) if states is None else states):
            out, state = jax.vmap(call_of(g), axis_size=len(g.runs))(state, *_take(args, g.runs, self.size))
            outs.append(out)
            new_states.append(state)
        return _assemble(outs, groups, self.size), tuple(new_states)

    def by_noise(self, fn, states, *args):
        return self._by(self.noise, lambda g: functools.partial(fn, g.component), states, args)

    def by_replay(self, fn, states, hp, *args):
        def call_of(g):  # each run's buffer is made from its own hyperparameters (alpha)
            return lambda state, hp, *a: fn(g.component(hp), state, *a)
        return self._by(self.replay, call_of, states, (hp, *args))

    def split(self, keys, n: int):
        return jax.vmap(lambda k: jax.random.split(k, n), out_axes=1)(keys)

    def noise_metrics(self, states) -> dict:
        """Each group's metrics on its runs, NaN on the others' (a metric of another kind)."""
        out = {}
        for g, state in zip(self.noise, states):
            for name, value in jax.vmap(g.component.metrics, axis_size=len(g.runs))(state).items():
                column = out.setdefault(name, jnp.full((self.size,), jnp.nan, jnp.float32))
                out[name] = column.at[g.runs].set(value.astype(jnp.float32))
        return out


def groups_of(kinds: Sequence, make: Callable) -> tuple[Group, ...]:
    """One Group per distinct kind, in order of first appearance, with component make(kind)."""
    kinds = list(kinds)
    distinct = list(dict.fromkeys(kinds))
    return tuple(Group(make(k), np.array([i for i, x in enumerate(kinds) if x == k])) for k in distinct)
