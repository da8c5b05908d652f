"""Exploration: Gaussian and Ornstein-Uhlenbeck action noise, and adaptive parameter-space noise.

Each kind is a component, like a replay buffer: `make(kind, actor_apply, num_envs, action_size)`
returns an `Exploration`, a NamedTuple of pure functions over that kind's own state pytree, so the
training loop names no noise kind and a new kind is one new constructor below.

Parameter noise (Plappert et al., 2018) keeps, per env, a perturbation direction eps of the actor's
shape; that env acts with mu_{theta + sigma * eps}(s). eps is resampled when that env's episode
starts; sigma adapts so that the perturbed policy stays about `delta` away from the clean one in
action space. With `env_scale_min` < 1 (an opt-in, as massively parallel off-policy training
mixes exploration levels across envs), env i's noise std is sigma x s_i, s_i spaced evenly from
env_scale_min (env 0) to 1 (the last env), for every kind; sigma itself still adapts as one number.
Storing eps (not theta + sigma*eps) lets each env follow the current actor and the
current sigma; acting never forms theta + sigma*eps either (`perturbed_actions`: each Dense
layer, the actor's only perturbed ones, adds sigma (x E + e) to x W + b). Memory: 4 bytes x actor
parameters x num_envs (ant, 256x256 actor with LayerNorm: about 76k parameters, 0.3 MB per env,
1.2 GB for 4096 envs).
"""
from __future__ import annotations

import functools
from typing import Any, Callable, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
from flax import struct


class Exploration(NamedTuple):
    """One exploration mode as pure functions of its state (`obs` is the actor's normalised input):

    init(key, actor_params, hp) -> state
    act(state, key, actor_params, obs, hp) -> (actions in [-1, 1] for every env, state)
    on_episode_end(state, key, actor_params, done, hp) -> state   (envs with done > 0 start anew)
    adapt(state, key, actor_params, obs, hp) -> state             (the training loop calls it when due:
                                                                   every noise.adapt_every updates)
    metrics(state) -> {name: scalar}                              (logged, averaged over each chunk)
    """
    init: Callable
    act: Callable
    on_episode_end: Callable
    adapt: Callable
    metrics: Callable


@struct.dataclass
class ParamNoiseState:
    perturbation: Any         # actor-shaped pytree with a leading num_envs axis: eps, or the held copies
    sigma: jax.Array          # current parameter-noise std
    distance: jax.Array       # last measured action-space distance (what sigma adapts on)
    acting_distance: jax.Array  # the same distance between the actions the envs took at the last step
                                # and the current clean actor's on the same states


def make(kind: str, actor_apply: Callable, num_envs: int, action_size: int, adapt_factor: float = 1.01,
         env_scale_min: float = 1.0, perturbed_copy: bool = False) -> Exploration:
    """The exploration of noise kind `kind` (none | gaussian | ou | adaptive) for `num_envs` envs."""
    if kind not in KINDS:
        raise ValueError(f"noise kind {kind!r} is not valid; valid: {', '.join(KINDS)}")
    return KINDS[kind](actor_apply=actor_apply, num_envs=num_envs, action_size=action_size,
                       adapt_factor=adapt_factor, scales=env_scales(num_envs, env_scale_min),
                       perturbed_copy=perturbed_copy)


def env_scales(num_envs: int, scale_min: float) -> jax.Array:
    """(num_envs, 1): each env's multiplier of the noise std, evenly spaced from scale_min to 1 (all
    1 when scale_min is 1), as a column so that it broadcasts over an env's action dimensions."""
    return jnp.linspace(scale_min, 1.0, num_envs)[:, None] if num_envs > 1 else jnp.ones((num_envs, 1))


def _unchanged(state, *_):
    return state


def _no_metrics(state) -> dict:
    return {}


def no_noise(actor_apply, **_) -> Exploration:
    """The clean actor."""
    return Exploration(init=lambda key, params, hp: (),
                       act=lambda state, key, params, obs, hp: (actor_apply(params, obs), state),
                       on_episode_end=_unchanged, adapt=_unchanged, metrics=_no_metrics)


def gaussian_noise(actor_apply, scales, **_) -> Exploration:
    """Uncorrelated N(0, (sigma s_i)^2) action noise, clipped to the unit box."""
    def act(state, key, params, obs, hp):
        return gaussian(key, actor_apply(params, obs), hp.sigma * scales), state
    return Exploration(init=lambda key, params, hp: (), act=act, on_episode_end=_unchanged, adapt=_unchanged,
                       metrics=_no_metrics)


def ou_noise(actor_apply, num_envs, action_size, scales, **_) -> Exploration:
    """Ornstein-Uhlenbeck action noise, one process per env (its std sigma s_i), restarted at mu with
    each episode."""
    def act(x, key, params, obs, hp):
        x = ou_step(key, x, hp.ou_theta, hp.ou_mu, hp.sigma * scales, hp.ou_dt)
        return jnp.clip(actor_apply(params, obs) + x, -1.0, 1.0), x
    return Exploration(init=lambda key, params, hp: jnp.full((num_envs, action_size), hp.ou_mu), act=act,
                       on_episode_end=lambda x, key, params, done, hp: ou_reset_where(x, done, hp.ou_mu),
                       adapt=_unchanged, metrics=_no_metrics)


def adaptive_parameter_noise(actor_apply, num_envs, adapt_factor, scales, perturbed_copy=False, **_) -> Exploration:
    """Per-env perturbed actors (env i's at std sigma s_i); sigma adapts, when the loop calls `adapt`,
    towards distance hp.delta, measured at std sigma.

    By default each env keeps its direction eps_i for its episode and acts with the current actor and
    sigma, theta + sigma s_i eps_i: the distance it acts at is the one sigma adapts on, however many
    updates an episode spans. With `perturbed_copy` each env acts with a copy theta + sigma s_i eps_i
    formed when its episode starts and then held, as baselines does (ddpg.py reset() runs
    perturb_policy_ops at every episode start). Baselines makes ~500 updates per 1,000-step episode; a
    vectorised run stretches an episode over far more (80 envs x 40 updates per step: 40,000), and
    the copy drifts from the current actor by the actor's own change over that span: measured on
    halfcheetah at preset=paper, 0.73 on average against delta 0.2 (docs/paper.md, "Parameter noise").
    `acting_distance` in the state (and the metrics) is that distance at the last step."""
    def init(key, params, hp):
        eps = sample_perturbations(key, params, num_envs)
        held = held_copies(params, eps, hp.sigma * scales) if perturbed_copy else eps
        return ParamNoiseState(held, hp.sigma, jnp.zeros(()), jnp.zeros(()))

    def act(state, key, params, obs, hp):
        if perturbed_copy:
            noisy = jax.vmap(lambda p, o: actor_apply(p, o[None])[0])(state.perturbation, obs)
        else:
            noisy = perturbed_actions(actor_apply, params, state.perturbation, state.sigma * scales, obs)
        return noisy, state.replace(acting_distance=rms_distance(actor_apply(params, obs), noisy))

    def on_episode_end(state, key, params, done, hp):
        if not perturbed_copy:
            return state.replace(perturbation=resample_where(key, state.perturbation, params, done))

        def retake_copies(copies):  # env i's fresh eps from fold_in(key, i), as resample_where's
            fresh = held_copies(params, sample_perturbations(key, params, num_envs), state.sigma * scales)
            pick = lambda new, old: jnp.where((done > 0).reshape(done.shape + (1,) * (old.ndim - 1)), new, old)
            return jax.tree.map(pick, fresh, copies)

        return state.replace(perturbation=jax.lax.cond(jnp.any(done > 0), retake_copies, lambda c: c,
                                                       state.perturbation))

    def adapt(state, key, params, obs, hp):
        distance = action_distance(actor_apply, params, sample_perturbation(key, params), state.sigma, obs)
        return state.replace(sigma=adapt_sigma(state.sigma, distance, hp.delta, adapt_factor), distance=distance)

    def metrics(state):
        return {"param_noise_sigma": state.sigma, "param_noise_distance": state.distance,
                "param_noise_acting_distance": state.acting_distance}

    return Exploration(init=init, act=act, on_episode_end=on_episode_end, adapt=adapt, metrics=metrics)


KINDS: dict[str, Callable[..., Exploration]] = {
    "none": no_noise, "gaussian": gaussian_noise, "ou": ou_noise, "adaptive": adaptive_parameter_noise}


# ----------------------------------------------------------------------------
# The pieces, each a pure function.


def gaussian(key, action, sigma):
    """Uncorrelated N(0, sigma^2) noise, independent per env and dimension, clipped to the box."""
    return jnp.clip(action + sigma * jax.random.normal(key, action.shape), -1.0, 1.0)


def ou_step(key, x, theta, mu, sigma, dt):
    """One Euler-Maruyama step of dx = theta (mu - x) dt + sigma sqrt(dt) dW."""
    return x + theta * (mu - x) * dt + sigma * jnp.sqrt(dt) * jax.random.normal(key, x.shape)


def ou_reset_where(x, done, mu):
    """Restarts the process of every env whose episode just ended."""
    return jnp.where(done[:, None] > 0, mu, x)


def _is_perturbed(path) -> bool:
    """LayerNorm scale and bias are left alone: only Dense kernels and biases get noise."""
    return not any("LayerNorm" in str(getattr(k, "key", k)) for k in path)


def sample_perturbation(key, params):
    """eps ~ N(0, I) in the actor's shape, zero on LayerNorm parameters."""
    leaves, treedef = jax.tree_util.tree_flatten_with_path(params)
    keys = jax.random.split(key, len(leaves))
    eps = [jax.random.normal(k, x.shape, x.dtype) if _is_perturbed(p) else jnp.zeros_like(x)
           for k, (p, x) in zip(keys, leaves)]
    return jax.tree_util.tree_unflatten(treedef, eps)


def fresh_perturbations(key, params, env_ids):
    """A perturbation for each env in `env_ids`; env i's is drawn from fold_in(key, i), so it does
    not depend on which other envs are drawn with it."""
    return jax.vmap(lambda i: sample_perturbation(jax.random.fold_in(key, i), params))(env_ids)


def sample_perturbations(key, params, num_envs):
    """One independent perturbation per env (leading axis num_envs)."""
    return fresh_perturbations(key, params, jnp.arange(num_envs))


def perturb(params, eps, sigma):
    return jax.tree.map(lambda p, e: p + sigma * e, params, eps)


def held_copies(params, eps, sigma):
    """Every env's perturbed actor theta + sigma_i eps_i (eps: a leading num_envs axis; sigma: a
    scalar or a (num_envs, 1) column), LayerNorm parameters copied (their eps is 0)."""
    sigma = jnp.reshape(jnp.broadcast_to(sigma, (jax.tree.leaves(eps)[0].shape[0], 1)), (-1,))
    per_env = lambda e, s: perturb(params, e, s)
    return jax.vmap(per_env)(eps, sigma)


def perturbed_actions(actor_apply: Callable, params, eps, sigma, obs):
    """Env i's action mu_{theta + sigma eps_i}(obs_i) for every env, without forming any env's
    perturbed actor: each Dense layer computes x W + b + sigma (x E_i + e_i), which is
    x (W + sigma E_i) + (b + sigma e_i) up to rounding, so the clean weights serve every env in one
    matrix product and the perturbations are read once (materialising num_envs perturbed actors
    would write and read them again every step). eps: the actor's pytree with a leading num_envs axis;
    sigma: a scalar, or one per env as a (num_envs, 1) column."""
    def dense(call, args, kwargs, context):
        if not (isinstance(context.module, nn.Dense) and context.method_name == "__call__"):
            return call(*args, **kwargs)
        e = functools.reduce(lambda tree, name: tree[name], context.module.path, eps["params"])
        return call(*args, **kwargs) + sigma * (jnp.einsum("ni,nio->no", args[0], e["kernel"]) + e["bias"])
    with nn.intercept_methods(dense):
        return actor_apply(params, obs)


def resample_all_where(key, perturbation, params, done):
    """Draws a perturbation for every env and keeps the new ones where an episode starts."""
    fresh = sample_perturbations(key, params, done.shape[0])
    mask = lambda x: (done > 0).reshape(done.shape + (1,) * (x.ndim - 1))
    return jax.tree.map(lambda new, old: jnp.where(mask(new), new, old), fresh, perturbation)


def resample_few(key, perturbation, params, done, max_starts: int):
    """Draws `max_starts` perturbations and writes them into the first `max_starts` envs whose
    episode starts (envs beyond that keep theirs: callers check the count first)."""
    (idx,) = jnp.nonzero(done > 0, size=max_starts, fill_value=done.shape[0])  # fill: dropped
    fresh = fresh_perturbations(key, params, idx)
    return jax.tree.map(lambda old, new: old.at[idx].set(new, mode="drop"), perturbation, fresh)


def resample_all_if_any(key, perturbation, params, done):
    """`resample_all_where` when any episode starts, else nothing drawn (what training did before
    `resample_where`: experiments/bench_noise.py's baseline)."""
    return jax.lax.cond(jnp.any(done > 0), lambda p: resample_all_where(key, p, params, done),
                        lambda p: p, perturbation)


def resample_where(key, perturbation, params, done, batch_sizes: tuple[int, ...] | None = None):
    """Fresh perturbations for exactly the envs whose episode starts now; the others are kept.

    Usually only a few envs start at once, so only theirs are drawn: `resample_few` with the
    smallest of `batch_sizes` (default num_envs // 256 and num_envs // 16) that holds them all,
    or every env's when more start (`resample_all_where`), or nothing when none does. Drawing
    all num_envs x actor-size normals each time cost 13.4 ms per step at 32k envs on an H200,
    against 0.2 ms for a few envs' (experiments/results/noise.md). The result is
    the same whichever way is taken (`fresh_perturbations`). Under vmap the way is chosen by the
    most envs starting in any one run, so that each cond stays a cond.
    """
    num_envs = done.shape[0]
    if batch_sizes is None:
        batch_sizes = (num_envs // 256, num_envs // 16)
    sizes = sorted({k for k in batch_sizes if 0 < k < num_envs})

    def ladder(draw_few, draw_all, starts, perturbation):
        # One cond per batch size, each against an identity branch: a switch, or a cond between
        # two resampling branches, made XLA copy the whole perturbation first (on the CPU: 311 MB,
        # 0.1 s per step at 1,024 ant envs).
        smaller = 0
        for k in sizes + [num_envs]:
            draw = functools.partial(draw_few, k=k) if k < num_envs else draw_all
            perturbation = jax.lax.cond((starts > smaller) & (starts <= k), draw, lambda p: p, perturbation)
            smaller = k
        return perturbation

    @jax.custom_batching.custom_vmap
    def resample(key, perturbation, params, done):
        return ladder(lambda p, k: resample_few(key, p, params, done, k),
                      lambda p: resample_all_where(key, p, params, done), jnp.sum(done > 0), perturbation)

    @resample.def_vmap
    def resample_batched(axis_size, in_batched, key, perturbation, params, done):
        # Under vmap (seeds, a grid's runs) the ladder's predicate is the most envs starting in any
        # run: one number for all the runs, so each cond stays a cond (a batched predicate would make
        # every branch run for every run, and select between them over the whole perturbation).
        axes = tuple(jax.tree.map(lambda batched: 0 if batched else None, b) for b in in_batched)
        if not all(jax.tree.leaves(in_batched[1])):  # the cond's branches must agree on the batched shape
            perturbation = jax.tree.map(lambda x: jnp.broadcast_to(x, (axis_size, *x.shape)), perturbation)
            axes = (axes[0], 0, *axes[2:])
        starts = jnp.max(jnp.sum(done > 0, axis=-1)) if in_batched[3] else jnp.sum(done > 0)
        few = lambda p, k: jax.vmap(lambda *a: resample_few(*a, k), in_axes=axes)(key, p, params, done)
        every = lambda p: jax.vmap(resample_all_where, in_axes=axes)(key, p, params, done)
        out = ladder(few, every, starts, perturbation)
        return out, jax.tree.map(lambda _: True, out)

    return resample(key, perturbation, params, done)


def rms_distance(clean, noisy):
    """sqrt(mean((clean - noisy)^2)) over a batch of actions: parameter noise's action-space distance."""
    return jnp.sqrt(jnp.mean(jnp.square(clean - noisy)))


def action_distance(apply_fn: Callable, params, eps, sigma, obs):
    """sqrt(mean((mu_theta(s) - mu_{theta + sigma eps}(s))^2)) over a batch of states."""
    return rms_distance(apply_fn(params, obs), apply_fn(perturb(params, eps, sigma), obs))


def adapt_sigma(sigma, distance, delta, factor):
    """Grow sigma while the perturbed policy is closer than delta, shrink it when further."""
    return jnp.where(distance < delta, sigma * factor, sigma / factor)
