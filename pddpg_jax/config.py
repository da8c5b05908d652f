"""Every knob of a training run, with its default, its meaning and its valid range: the one source.

`Config` is a frozen tree of small dataclasses, one per concern, so that the command line can
address any field as `section.field=value` and the library can write `Config(env="ant")`. The
command line's defaults (`pddpg_jax.cli_config`), its `--help` and the traced hyperparameters are
all derived from the fields below, so a new knob is one new line here.
Fields are split by how JAX sees them:
  * shapes and program structure (num_envs, batch size, capacity, layer sizes, noise kind) are
    static: changing them compiles a new program;
  * scalar hyperparameters marked `traced` (gamma, tau, learning rates, alpha, beta0, sigma, ...)
    are copied into `Hyperparams`, a pytree of arrays that lives in the training state, so they
    can differ between `vmap`ped runs of one compiled program.
"""
from __future__ import annotations

import dataclasses
import inspect
import math
from typing import Any, Mapping

import jax
import jax.numpy as jnp
from flax import struct

from pddpg_jax import env_registry, networks, noise, replay

NOISE_KINDS = tuple(noise.KINDS)  # none, gaussian, ou, adaptive
RESET_MODES = ("fresh", "ahead")  # envs.AutoReset: a new random start per episode, or one drawn ahead at each
# training chunk's start
ACTIVATIONS = tuple(networks.ACTIVATIONS)
# agent.matmul_precision -> jax.default_matmul_precision's value ("bfloat16" there is JAX's DEFAULT,
# which is TF32 on an H100; the dot algorithm preset asks for bf16 inputs for real).
MATMUL_PRECISIONS = {"default": None, "float32": "float32", "tensorfloat32": "tensorfloat32",
                     "bfloat16": "BF16_BF16_F32"}
REPLAY_METHODS = replay.METHODS
WEIGHTS_MAX = replay.WEIGHTS_MAX
INITIALIZERS = tuple(networks.INITIALIZERS)  # agent.initializers
ADAPT_BATCHES = ("train", "uniform")  # noise.adapt_batch
INT32_MAX = 2**31 - 1  # counters (env steps, updates) are int32 on the device


class ConfigError(ValueError):
    """A configuration value is out of range; the message names the field and what is allowed."""


def knob(default, doc: str, traced: bool = False, kinds: tuple[str, ...] | None = None):
    """A config field: its default, a one-line meaning (shown by --help), whether it is a traced
    hyperparameter, and for noise fields the noise kinds that use it."""
    return dataclasses.field(default=default, metadata={"doc": doc, "traced": traced, "kinds": kinds})


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    name: Any = knob("ant", "an env name (Brax's, dmc/<task>, gymnax/<id>: see env= groups) or, in the library, an "
                            "Env object")
    episode_length: int = knob(1000, "time limit; reaching it truncates (bootstraps), never terminates")
    action_repeat: int = knob(1, "physics steps per action")
    backend: str = knob("mjx", "Brax physics backend; mjx is MuJoCo XLA")
    reset: str = knob("fresh", "fresh: each episode starts from a new random state (and goal); ahead: from a new one "
                               "drawn at each chunk's start (for a costly reset)")
    # Brax uses 1 and 4 for ant and humanoid; halfcheetah keeps 4 and 50, which cost 8.5 times as
    # much per step at 1,024 envs on an H200 (experiments/results/env_step.md).
    solver_iterations: int = knob(0, "MJX constraint-solver iterations (0: the env's own)")
    ls_iterations: int = knob(0, "MJX solver line-search steps (0: the env's own)")


@dataclasses.dataclass(frozen=True)
class NoiseConfig:
    kind: str = knob("adaptive", "none | gaussian | ou | adaptive (set it with the noise= group)")
    sigma: float = knob(0.2, "action-noise std in the unit box (gaussian, ou), or initial parameter-noise std",
                        traced=True, kinds=("gaussian", "ou", "adaptive"))
    ou_theta: float = knob(0.15, "OU mean reversion", traced=True, kinds=("ou",))
    ou_dt: float = knob(1e-2, "OU time step", traced=True, kinds=("ou",))
    ou_mu: float = knob(0.0, "OU mean", traced=True, kinds=("ou",))
    delta: float = knob(0.2, "desired action-space distance of the perturbed policy", traced=True,
                        kinds=("adaptive",))
    adapt_every: int = knob(50, "adapt the parameter-noise sigma every this many updates", kinds=("adaptive",))
    adapt_factor: float = knob(1.01, "sigma *= factor below delta, /= factor above", kinds=("adaptive",))
    perturbed_copy: bool = knob(False, "each env acts with a perturbed copy theta + sigma eps of the actor, taken when "
                                       "its episode starts and held (baselines); false: the perturbation follows "
                                       "the current actor and sigma at every step", kinds=("adaptive",))
    adapt_batch: str = knob("train", "states sigma's distance is measured on: train (the update's batch) | uniform (a "
                                     "fresh batch drawn uniformly from the buffer, as baselines: the same kind of "
                                     "states for DDPG and PDDPG)", kinds=("adaptive",))
    env_scale_min: float = knob(1.0, "per-env noise scales: env i's std is sigma x s_i, s_i evenly spaced from this "
                                     "(env 0) to 1 (the last env); 1: the same noise in every env",
                                kinds=("gaussian", "ou", "adaptive"))


@dataclasses.dataclass(frozen=True)
class ReplayConfig:
    prioritized: bool = knob(True, "proportional prioritized replay; false: i.i.d. uniform replay (DDPG)")
    capacity: int = knob(1_000_000, "transitions kept (a ring: the oldest is overwritten)")
    alpha: float = knob(0.6, "prioritization exponent; 0 is stratified uniform with unit weights", traced=True)
    beta0: float = knob(0.4, "initial IS-weight exponent, annealed linearly to 1 at the last update", traced=True)
    eps: float = knob(1e-6, "priority = |td| + eps")
    weights_max: str = knob("buffer", "IS weights over the largest: buffer (any stored item's, from the smallest "
                                      "priority: deepq's) | batch (the batch's own)")
    method: str = knob("cumsum", "cumsum (prefix sums over the buffer, faster on an H100 at large batches) | blocks "
                                 "(per-block sums kept: for small batches and many vmapped runs)")
    final_obs_every: int = knob(10, "each obs is stored once (next_obs is read from the env's next transition); the "
                                    "true final obs of ended episodes are kept apart in capacity / this + num_envs "
                                    "rows: enough while the stored episodes average at least this many steps "
                                    "(metric replay_lost_final_obs counts those overwritten; 1: never); n-step "
                                    "transitions store next_obs in every slot")


@dataclasses.dataclass(frozen=True)
class AgentConfig:
    actor_hidden: tuple[int, ...] = knob((256, 256), "actor hidden layer sizes")
    critic_hidden: tuple[int, ...] = knob((256, 256), "critic hidden layer sizes")
    critic_action_layer: int = knob(0, "hidden layer at which the action joins the critic (0: the input; baselines: 1)")
    activation: str = knob("relu", "relu | tanh | elu | gelu | swish")
    layer_norm: bool = knob(True, "LayerNorm after every hidden Dense, whatever the noise (as baselines)")
    # gamma 0.97 and actor lr 3e-5 (baselines: 0.99, 1e-4): with these, ant learns without the
    # collapse that 0.99 / 1e-4 showed (experiments/results/train.md, the sweep on an H200).
    actor_after_critic: bool = knob(True, "the actor's gradient goes through the just-updated critic "
                                          "(false: the batch's starting critic, as baselines)")
    gamma: float = knob(0.97, "discount", traced=True)
    tau: float = knob(0.005, "soft target-update rate", traced=True)
    actor_lr: float = knob(3e-5, "actor Adam learning rate", traced=True)
    critic_lr: float = knob(1e-3, "critic Adam learning rate", traced=True)
    critic_l2: float = knob(0.0, "critic L2: critic_l2 * sum(W^2) / 2 over its kernels (TF's l2_regularizer)",
                            traced=True)
    reward_scale: float = knob(1.0, "rewards are multiplied by this in the TD target", traced=True)
    normalize_observations: bool = knob(True, "normalise observations by running mean and std")
    obs_var_floor: float = knob(0.0, "normalisation's std is sqrt(max(var, this)) (baselines: 1e-2); 0: sqrt(var + 1e-8)")
    initializers: str = knob("flax", "flax (lecun-normal kernels, final layer's kernel and bias uniform +-3e-3) | tf "
                                     "(baselines under TensorFlow: glorot-uniform kernels, zero biases, final kernel "
                                     "uniform +-3e-3)")
    bootstrap_time_limits: bool = knob(True, "the TD target bootstraps through a time-limit end (false: stored as "
                                             "terminal, as baselines stores gym's done)")
    obs_clip: float = knob(5.0, "normalised observations are clipped to [-obs_clip, obs_clip]")
    max_grad_norm: float = knob(0.0, "clip gradients to this global norm (0: no clipping)")
    n_step: int = knob(1, "n-step returns: the TD target sums n rewards (fewer where the episode ends) and "
                          "bootstraps with gamma^n (1: DDPG's one-step target)")
    clipped_double_q: bool = knob(False, "two critics and the smaller target Q in the TD target (TD3's clipped "
                                         "double Q); the actor climbs the first, priorities are their mean |TD|")
    matmul_precision: str = knob("default", "precision of every matrix product of the program (acting, the updates, "
                                            "parameter noise's distance, evaluation): default (JAX's: TF32 on an H100, "
                                            "float32 on a CPU) | float32 | tensorfloat32 | bfloat16 (bf16 inputs, "
                                            "float32 accumulation)")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    total_steps: int = knob(60_000_000, "env steps over all envs, rounded up to whole chunks")
    num_envs: int = knob(1024, "parallel training envs")
    updates_per_iteration: int = knob(8, "U: gradient updates after each vectorised env step")
    batch_size: int = knob(4096, "transitions per update")
    learning_starts: int = knob(100_000, "random actions and no updates until this many transitions")
    iterations_per_chunk: int = knob(100, "one jitted run_chunk call scans this many iterations")
    num_eval_envs: int = knob(16, "evaluation episodes (one per env) of the deterministic actor")
    eval_every_chunks: int = knob(20, "evaluate every this many chunks (and after the last)")
    epoch_steps: int = knob(2000, "the paper's epoch (env steps), the x axis of its curves")


def _fields_of(cls, attribute: str) -> dict[str, dataclasses.Field]:
    return {f.name: f for f in dataclasses.fields(cls) if f.metadata.get(attribute)}


SECTIONS = {"env": EnvConfig, "noise": NoiseConfig, "replay": ReplayConfig,
            "agent": AgentConfig, "train": TrainConfig}

# Where each traced hyperparameter lives in the config (`section.field`); sweeps may vary these
# inside one compiled program, everything else (sizes, U, noise kind...) is static.
TRACED_FIELDS = {name: f"{section}.{name}" for section, cls in SECTIONS.items() for name in _fields_of(cls, "traced")}


@struct.dataclass
class Hyperparams:
    """The traced scalars of a Config, one float32 array per knob marked traced (TRACED_FIELDS names where each
    lives; tests/test_config.py holds the two to one list): part of the training state, so vmappable and saved."""
    sigma: jax.Array
    ou_theta: jax.Array
    ou_dt: jax.Array
    ou_mu: jax.Array
    delta: jax.Array
    alpha: jax.Array
    beta0: jax.Array
    gamma: jax.Array
    tau: jax.Array
    actor_lr: jax.Array
    critic_lr: jax.Array
    critic_l2: jax.Array
    reward_scale: jax.Array



def noise_fields(kind: str) -> tuple[str, ...]:
    """The noise.* fields that noise kind `kind` uses."""
    return tuple(name for name, f in _fields_of(NoiseConfig, "kinds").items() if kind in f.metadata["kinds"])


@dataclasses.dataclass(frozen=True)
class Config:
    env: EnvConfig = EnvConfig()
    noise: NoiseConfig = NoiseConfig()
    replay: ReplayConfig = ReplayConfig()
    agent: AgentConfig = AgentConfig()
    train: TrainConfig = TrainConfig()
    seed: int = knob(0, "the run's seed: PRNGKey(seed) makes every random stream")

    def __post_init__(self):
        # Shorthands for the library: Config(env="ant", noise="ou", replay={"alpha": 0.5}).
        if isinstance(self.env, str) or _is_env(self.env):
            object.__setattr__(self, "env", EnvConfig(name=self.env))
        if isinstance(self.noise, str):
            object.__setattr__(self, "noise", NoiseConfig(kind=self.noise))
        for name, cls in SECTIONS.items():
            value = getattr(self, name)
            if isinstance(value, Mapping):
                object.__setattr__(self, name, from_dict(cls, value, prefix=name))
        validate(self)

    @property
    def num_iterations(self) -> int:
        """Vectorised env steps, rounded up to whole chunks."""
        t = self.train
        chunks = max(1, math.ceil(t.total_steps / (t.num_envs * t.iterations_per_chunk)))
        return chunks * t.iterations_per_chunk

    @property
    def num_chunks(self) -> int:
        return self.num_iterations // self.train.iterations_per_chunk

    @property
    def learning_iterations(self) -> int:
        """Iterations that make updates: those that end with >= learning_starts transitions stored."""
        t = self.train
        first = max(1, math.ceil(t.learning_starts / t.num_envs))  # 1-based index of the first one
        return max(0, self.num_iterations - first + 1)

    @property
    def total_updates(self) -> int:
        """Gradient updates the run makes (warm-up iterations make none): beta reaches 1 at the last."""
        return self.learning_iterations * self.train.updates_per_iteration

    def evaluation_due(self, chunk):
        """Whether the clean actor is evaluated after chunk `chunk` (0-based; an int or a traced
        array): every `eval_every_chunks` chunks and after the last."""
        return ((chunk + 1) % self.train.eval_every_chunks == 0) | (chunk == self.num_chunks - 1)

    def replace(self, **sections: Mapping[str, Any]) -> "Config":
        """Config.replace(train={"num_envs": 8}) returns a copy with those fields changed."""
        changed = {}
        for name, fields in sections.items():
            if name == "seed":
                changed[name] = fields
                continue
            if name not in SECTIONS:
                raise ConfigError(f"unknown config section {name!r}; valid: {', '.join(SECTIONS)}, seed")
            changed[name] = dataclasses.replace(getattr(self, name), **fields)
        return dataclasses.replace(self, **changed)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _is_env(obj) -> bool:
    """A user's own environment object (anything with Brax's Env interface). The names are looked
    up without being evaluated: Brax's `observation_size` property runs a whole reset op by op
    (about 30 s for ant on a CPU)."""
    def has(name):
        try:
            inspect.getattr_static(obj, name)
        except AttributeError:
            return False
        return True
    return all(has(a) for a in ("reset", "step", "observation_size", "action_size"))


def from_dict(cls, values: Mapping[str, Any], prefix: str = ""):
    """Builds a dataclass from a mapping, refusing unknown keys and coercing simple types."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in values.items():
        path = f"{prefix}.{key}" if prefix else key
        if key not in fields:
            raise ConfigError(f"unknown key {path!r}; valid keys: {', '.join(fields)}")
        kwargs[key] = _coerce(path, value, fields[key].default)
    return cls(**kwargs)


def config_from_dict(values: Mapping[str, Any]) -> Config:
    values = dict(values)
    unknown = set(values) - set(SECTIONS) - {"seed"}
    if unknown:
        raise ConfigError(f"unknown key {sorted(unknown)[0]!r}; valid keys: {', '.join(SECTIONS)}, seed")
    kwargs = {name: from_dict(cls, values.get(name) or {}, prefix=name) for name, cls in SECTIONS.items()}
    seed = _coerce("seed", values.get("seed", 0), 0)
    return Config(seed=seed, **kwargs)


def config_of_run(resolved: Mapping[str, Any]) -> Config:
    """The Config of a run's resolved config (its config.yaml): the how-to-run entries (run, resume, and
    the config groups chosen) left out. A bad value is a ConfigError."""
    return config_from_dict({k: v for k, v in resolved.items() if k not in ("run", "resume", "choices")})


def _coerce(path: str, value: Any, default: Any):
    """Accepts what a YAML or command line gives (2e6 for an int, a list for a tuple)."""
    def bad(kind):
        return ConfigError(f"{path}={value!r} is not {kind}")
    if isinstance(default, bool):
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false"):
            return value.lower() == "true"
        raise bad("a boolean (true or false)")
    if isinstance(default, int):
        if isinstance(value, bool):
            raise bad("an integer")
        number = value
        if isinstance(value, str):
            try:
                number = float(value)
            except ValueError:
                raise bad("an integer") from None
        if isinstance(number, float) and (not math.isfinite(number) or not number.is_integer()):
            raise bad("an integer")
        if not isinstance(number, (int, float)):
            raise bad("an integer")
        number = int(number)
        if abs(number) > INT32_MAX:
            raise ConfigError(f"{path}={value!r} is too large (at most {INT32_MAX:,})")
        return number
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float, str)):
            raise bad("a number")
        try:
            number = float(value)
        except ValueError:
            raise bad("a number") from None
        if not math.isfinite(number):
            raise bad("a finite number")
        return number
    if isinstance(default, tuple):
        if isinstance(value, (list, tuple)) and all(isinstance(v, int) and not isinstance(v, bool) for v in value):
            return tuple(value)
        raise bad("a list of integers like [256,256]")
    if isinstance(default, str):
        if isinstance(value, bool):  # YAML reads true / false as booleans
            return str(value).lower()
        if not isinstance(value, str):
            raise bad("a string")
        return value
    return value


def _check(ok: bool, message: str):
    if not ok:
        raise ConfigError(message)


def _one_of(path: str, value, valid):
    _check(value in valid, f"{path}={value!r} is not valid; valid: {', '.join(valid)}")


def validate(cfg: Config) -> None:
    """Raises ConfigError naming the first out-of-range field and its allowed range."""
    e, n, r, a, t = cfg.env, cfg.noise, cfg.replay, cfg.agent, cfg.train
    if isinstance(e.name, str):
        _check(e.name in env_registry.ENVS, env_registry.bad_name(e.name))
        missing = env_registry.missing_extra(e.name)
        _check(missing is None, missing)
    _check(e.episode_length > 0, f"env.episode_length={e.episode_length} must be > 0")
    _check(e.action_repeat > 0, f"env.action_repeat={e.action_repeat} must be > 0")
    _one_of("env.reset", e.reset, RESET_MODES)
    _check(e.solver_iterations >= 0, f"env.solver_iterations={e.solver_iterations} must be >= 0 (0: the env's own)")
    _check(e.ls_iterations >= 0, f"env.ls_iterations={e.ls_iterations} must be >= 0 (0: the env's own)")
    if e.solver_iterations or e.ls_iterations:
        brax_or_own = not isinstance(e.name, str) or env_registry.ENVS[e.name].source == "brax"
        _check(e.backend == "mjx" and e.name != "fast" and brax_or_own,
               f"env.solver_iterations / env.ls_iterations set the MJX solver; env={e.name!r} with "
               f"backend={e.backend!r} has none (valid: a Brax MJX env other than fast)")
    _check(n.kind in NOISE_KINDS, f"noise={n.kind!r} is not a noise kind; valid: {', '.join(NOISE_KINDS)}")
    _check(n.sigma >= 0, f"noise.sigma={n.sigma} must be >= 0")
    _check(n.ou_theta >= 0, f"noise.ou_theta={n.ou_theta} must be >= 0")
    _check(n.ou_dt > 0, f"noise.ou_dt={n.ou_dt} must be > 0")
    _check(n.delta > 0, f"noise.delta={n.delta} must be > 0")
    _check(n.adapt_every > 0, f"noise.adapt_every={n.adapt_every} must be > 0")
    _check(n.adapt_factor > 1, f"noise.adapt_factor={n.adapt_factor} must be > 1")
    _one_of("noise.adapt_batch", n.adapt_batch, ADAPT_BATCHES)
    _check(0 <= n.env_scale_min <= 1, f"noise.env_scale_min={n.env_scale_min} must be in [0, 1]")
    _check(0 < r.capacity <= 2**30, f"replay.capacity={r.capacity} must be in [1, {2**30:,}]")
    _check(0 <= r.alpha <= 1, f"replay.alpha={r.alpha} must be in [0, 1]")
    _check(0 <= r.beta0 <= 1, f"replay.beta0={r.beta0} must be in [0, 1]")
    _check(r.eps > 0, f"replay.eps={r.eps} must be > 0")
    _one_of("replay.method", r.method, REPLAY_METHODS)
    _one_of("replay.weights_max", r.weights_max, WEIGHTS_MAX)
    _check(r.final_obs_every >= 1, f"replay.final_obs_every={r.final_obs_every} must be >= 1")
    _one_of("agent.activation", a.activation, ACTIVATIONS)
    _check(len(a.actor_hidden) > 0 and min(a.actor_hidden) > 0, f"agent.actor_hidden={list(a.actor_hidden)} needs positive sizes")
    _check(len(a.critic_hidden) > 0 and min(a.critic_hidden) > 0, f"agent.critic_hidden={list(a.critic_hidden)} needs positive sizes")
    _check(0 <= a.critic_action_layer < len(a.critic_hidden),
           f"agent.critic_action_layer={a.critic_action_layer} must be in [0, {len(a.critic_hidden) - 1}] "
           f"(a hidden layer of agent.critic_hidden={list(a.critic_hidden)})")
    _check(0 <= a.gamma < 1, f"agent.gamma={a.gamma} must be in [0, 1)")
    _check(0 < a.tau <= 1, f"agent.tau={a.tau} must be in (0, 1]")
    _check(a.actor_lr > 0, f"agent.actor_lr={a.actor_lr} must be > 0")
    _check(a.critic_lr > 0, f"agent.critic_lr={a.critic_lr} must be > 0")
    _check(a.critic_l2 >= 0, f"agent.critic_l2={a.critic_l2} must be >= 0")
    _check(a.reward_scale > 0, f"agent.reward_scale={a.reward_scale} must be > 0")
    _check(a.obs_clip > 0, f"agent.obs_clip={a.obs_clip} must be > 0")
    _check(a.obs_var_floor >= 0, f"agent.obs_var_floor={a.obs_var_floor} must be >= 0")
    _one_of("agent.initializers", a.initializers, INITIALIZERS)
    _check(1 <= a.n_step <= 1000, f"agent.n_step={a.n_step} must be in [1, 1000]")
    _one_of("agent.matmul_precision", a.matmul_precision, MATMUL_PRECISIONS)
    _check(a.max_grad_norm >= 0, f"agent.max_grad_norm={a.max_grad_norm} must be >= 0")
    _check(t.total_steps > 0, f"train.total_steps={t.total_steps} must be > 0")
    _check(t.num_envs > 0, f"train.num_envs={t.num_envs} must be > 0")
    _check(t.updates_per_iteration >= 0, f"train.updates_per_iteration={t.updates_per_iteration} must be >= 0")
    _check(t.batch_size > 0, f"train.batch_size={t.batch_size} must be > 0")
    _check(t.batch_size <= r.capacity, f"train.batch_size={t.batch_size} must be <= replay.capacity={r.capacity}")
    _check(t.num_envs <= r.capacity, f"train.num_envs={t.num_envs} must be <= replay.capacity={r.capacity}")
    _check(t.learning_starts >= 0, f"train.learning_starts={t.learning_starts} must be >= 0")
    _check(t.learning_starts < t.total_steps,  # else the whole run is random actions and makes no update
           f"train.learning_starts={t.learning_starts} must be < train.total_steps={t.total_steps} "
           "(the warm-up of random actions would last the whole run)")
    _check(t.iterations_per_chunk > 0, f"train.iterations_per_chunk={t.iterations_per_chunk} must be > 0")
    _check(t.num_eval_envs > 0, f"train.num_eval_envs={t.num_eval_envs} must be > 0")
    _check(t.eval_every_chunks > 0, f"train.eval_every_chunks={t.eval_every_chunks} must be > 0")
    _check(t.epoch_steps > 0, f"train.epoch_steps={t.epoch_steps} must be > 0")
    # The device counts env steps and updates in int32: the whole run, rounded up to whole chunks, must fit.
    run_steps = cfg.num_iterations * t.num_envs
    _check(run_steps <= INT32_MAX, f"train.total_steps={t.total_steps} is too large: the run's {run_steps:,} env steps "
                                   f"(whole chunks) must be at most {INT32_MAX:,}")
    _check(cfg.total_updates <= INT32_MAX, f"train.updates_per_iteration={t.updates_per_iteration} makes "
                                           f"{cfg.total_updates:,} updates; at most {INT32_MAX:,}")
    _check(0 <= cfg.seed <= INT32_MAX, f"seed={cfg.seed} must be in [0, {INT32_MAX:,}]")


def hyperparams(cfg: Config) -> Hyperparams:
    """The traced scalars of a config; stack several with jax.tree.map(jnp.stack) to vmap them."""
    def value(path):
        section, field = path.split(".")
        return getattr(getattr(cfg, section), field)

    values = {name: jnp.asarray(value(path), jnp.float32) for name, path in TRACED_FIELDS.items()}
    if not cfg.replay.prioritized:  # plain DDPG: uniform sampling, whatever replay.alpha says
        values["alpha"] = jnp.zeros((), jnp.float32)
    return Hyperparams(**values)
