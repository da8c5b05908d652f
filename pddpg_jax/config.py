"""Every knob of a training run, with its default, its meaning and its valid range.

`Config` is a frozen tree of small dataclasses, one per concern, so that the command line can
address any field as `section.field=value` and the library can write `Config(env="ant")`.
Fields are split by how JAX sees them:
  * shapes and program structure (num_envs, batch size, capacity, layer sizes, noise kind) are
    static: changing them compiles a new program;
  * scalar hyperparameters (gamma, tau, learning rates, alpha, beta0, sigma, ...) are copied into
    `Hyperparams`, a pytree of arrays that lives in the training state, so they can differ between
    `vmap`ped runs of one compiled program.
"""
from __future__ import annotations

import dataclasses
import inspect
import math
from typing import Any, Mapping

import jax.numpy as jnp
from flax import struct

NOISE_KINDS = ("none", "gaussian", "ou", "adaptive")
ACTIVATIONS = ("relu", "tanh", "elu", "gelu", "swish")
REPLAY_METHODS = ("tree", "cumsum")


class ConfigError(ValueError):
    """A configuration value is out of range; the message names the field and what is allowed."""


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    name: Any = "ant"             # a Brax env name (pddpg_jax.envs.ENV_NAMES) or an Env object
    episode_length: int = 1000    # time limit; reaching it truncates (bootstraps), never terminates
    action_repeat: int = 1
    backend: str = "mjx"          # Brax physics backend; "mjx" is MuJoCo XLA
    # Constraint solver: iterations and line-search steps per physics step (0: the env's own).
    # Brax uses 1 and 4 for ant and humanoid; halfcheetah keeps 4 and 50, which cost 8.5 times as
    # much per step at 1,024 envs on an H200 (experiments/results/env_step.md).
    solver_iterations: int = 0
    ls_iterations: int = 0


@dataclasses.dataclass(frozen=True)
class NoiseConfig:
    kind: str = "adaptive"        # none | gaussian | ou | adaptive
    sigma: float = 0.2            # action-noise std (gaussian, ou), or initial parameter-noise std
    ou_theta: float = 0.15        # OU mean reversion
    ou_dt: float = 1e-2           # OU time step
    ou_mu: float = 0.0            # OU mean
    delta: float = 0.2            # adaptive: desired action-space distance
    adapt_every: int = 50         # adaptive: adapt sigma every this many updates
    adapt_factor: float = 1.01    # adaptive: sigma *= factor below delta, /= factor above


@dataclasses.dataclass(frozen=True)
class ReplayConfig:
    prioritized: bool = True      # False: plain DDPG with uniform replay
    capacity: int = 1_000_000
    alpha: float = 0.6            # prioritization exponent; 0 is uniform
    beta0: float = 0.4            # initial IS exponent, annealed linearly to 1 over training
    eps: float = 1e-6             # priority = |td| + eps
    method: str = "cumsum"        # cumsum+searchsorted (faster on an H100) or sum "tree"


@dataclasses.dataclass(frozen=True)
class AgentConfig:
    actor_hidden: tuple[int, ...] = (256, 256)
    critic_hidden: tuple[int, ...] = (256, 256)
    activation: str = "relu"
    layer_norm: bool | None = None  # None: on exactly when parameter noise is used
    # gamma 0.97 and actor lr 3e-5 (baselines: 0.99, 1e-4): with these, ant learns without the
    # collapse that 0.99 / 1e-4 showed (experiments/results/train.md, the sweep on an H200).
    gamma: float = 0.97
    tau: float = 0.005
    actor_lr: float = 3e-5
    critic_lr: float = 1e-3
    critic_l2: float = 0.0        # L2 penalty on critic weights (baselines used 1e-2)
    reward_scale: float = 1.0
    normalize_observations: bool = True
    obs_clip: float = 5.0         # normalised observations are clipped to [-obs_clip, obs_clip]
    max_grad_norm: float = 0.0    # 0 disables gradient clipping


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    total_steps: int = 60_000_000  # env steps over all envs (about 10 minutes of ant on an H100)
    num_envs: int = 1024
    updates_per_iteration: int = 8  # U: gradient updates after each vectorised env step
    batch_size: int = 4096
    learning_starts: int = 100_000  # random actions (and no updates) until this many transitions
    iterations_per_chunk: int = 100  # one jitted run_chunk call scans this many iterations
    num_eval_envs: int = 16
    eval_every_chunks: int = 20       # evaluate the clean actor every this many chunks
    epoch_steps: int = 2000           # the paper's epoch, for its two reward curves
    devices: int = 0                  # CLI: split the envs over this many devices (0: all local)


@struct.dataclass
class Hyperparams:
    """Scalar hyperparameters as arrays: part of the training state, so vmappable and saved."""
    gamma: jnp.ndarray
    tau: jnp.ndarray
    actor_lr: jnp.ndarray
    critic_lr: jnp.ndarray
    critic_l2: jnp.ndarray
    reward_scale: jnp.ndarray
    alpha: jnp.ndarray
    beta0: jnp.ndarray
    sigma: jnp.ndarray
    delta: jnp.ndarray
    ou_theta: jnp.ndarray
    ou_dt: jnp.ndarray
    ou_mu: jnp.ndarray


SECTIONS = {"env": EnvConfig, "noise": NoiseConfig, "replay": ReplayConfig,
            "agent": AgentConfig, "train": TrainConfig}


@dataclasses.dataclass(frozen=True)
class Config:
    env: EnvConfig = EnvConfig()
    noise: NoiseConfig = NoiseConfig()
    replay: ReplayConfig = ReplayConfig()
    agent: AgentConfig = AgentConfig()
    train: TrainConfig = TrainConfig()
    seed: int = 0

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
    def layer_norm(self) -> bool:
        ln = self.agent.layer_norm
        return self.noise.kind == "adaptive" if ln is None else bool(ln)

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
    def total_updates(self) -> int:
        return self.num_iterations * self.train.updates_per_iteration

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
        default = getattr(cls(), key) if cls is not Config else None
        kwargs[key] = _coerce(path, value, default)
    return cls(**kwargs)


def config_from_dict(values: Mapping[str, Any]) -> Config:
    values = dict(values)
    unknown = set(values) - set(SECTIONS) - {"seed"}
    if unknown:
        raise ConfigError(f"unknown key {sorted(unknown)[0]!r}; valid keys: {', '.join(SECTIONS)}, seed")
    kwargs = {name: from_dict(cls, values.get(name) or {}, prefix=name) for name, cls in SECTIONS.items()}
    seed = _coerce("seed", values.get("seed", 0), 0)
    return Config(seed=seed, **kwargs)


def _coerce(path: str, value: Any, default: Any):
    """Accepts what a YAML or command line gives (2e6 for an int, a list for a tuple)."""
    def bad(kind):
        return ConfigError(f"{path}={value!r} is not {kind}")
    if isinstance(default, bool) or path == "agent.layer_norm":
        if value is None and path == "agent.layer_norm":
            return None
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false"):
            return value.lower() == "true"
        raise bad("a boolean (true or false)")
    if isinstance(default, int):
        if isinstance(value, bool):
            raise bad("an integer")
        if isinstance(value, (int, float)) and float(value).is_integer():
            return int(value)
        if isinstance(value, str):
            try:
                f = float(value)
                if f.is_integer():
                    return int(f)
            except ValueError:
                pass
        raise bad("an integer")
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float, str)):
            raise bad("a number")
        try:
            return float(value)
        except ValueError:
            raise bad("a number") from None
    if isinstance(default, tuple):
        if isinstance(value, (list, tuple)) and all(isinstance(v, int) and not isinstance(v, bool) for v in value):
            return tuple(value)
        raise bad("a list of integers like [256,256]")
    if isinstance(default, str):
        if not isinstance(value, str):
            raise bad("a string")
        return value
    return value


def _check(ok: bool, message: str):
    if not ok:
        raise ConfigError(message)


def validate(cfg: Config) -> None:
    """Raises ConfigError naming the first out-of-range field and its allowed range."""
    from pddpg_jax.envs import ENV_NAMES  # late: envs imports brax, config must stay light

    e, n, r, a, t = cfg.env, cfg.noise, cfg.replay, cfg.agent, cfg.train
    if isinstance(e.name, str):
        _check(e.name in ENV_NAMES, f"env={e.name!r} is not a known environment; valid: {', '.join(ENV_NAMES)}")
    _check(e.episode_length > 0, f"env.episode_length={e.episode_length} must be > 0")
    _check(e.action_repeat > 0, f"env.action_repeat={e.action_repeat} must be > 0")
    _check(e.solver_iterations >= 0, f"env.solver_iterations={e.solver_iterations} must be >= 0 (0: the env's own)")
    _check(e.ls_iterations >= 0, f"env.ls_iterations={e.ls_iterations} must be >= 0 (0: the env's own)")
    if e.solver_iterations or e.ls_iterations:
        _check(e.backend == "mjx" and e.name != "fast",
               f"env.solver_iterations / env.ls_iterations set the MJX solver; env={e.name!r} with "
               f"backend={e.backend!r} has none (valid: an MJX env other than fast)")
    _check(n.kind in NOISE_KINDS, f"noise={n.kind!r} is not a noise kind; valid: {', '.join(NOISE_KINDS)}")
    _check(n.sigma >= 0, f"noise.sigma={n.sigma} must be >= 0")
    _check(n.ou_theta >= 0, f"noise.ou_theta={n.ou_theta} must be >= 0")
    _check(n.ou_dt > 0, f"noise.ou_dt={n.ou_dt} must be > 0")
    _check(n.delta > 0, f"noise.delta={n.delta} must be > 0")
    _check(n.adapt_every > 0, f"noise.adapt_every={n.adapt_every} must be > 0")
    _check(n.adapt_factor > 1, f"noise.adapt_factor={n.adapt_factor} must be > 1")
    _check(r.capacity > 0, f"replay.capacity={r.capacity} must be > 0")
    _check(0 <= r.alpha <= 1, f"replay.alpha={r.alpha} must be in [0, 1]")
    _check(0 <= r.beta0 <= 1, f"replay.beta0={r.beta0} must be in [0, 1]")
    _check(r.eps > 0, f"replay.eps={r.eps} must be > 0")
    _check(r.method in REPLAY_METHODS, f"replay.method={r.method!r} is not valid; valid: {', '.join(REPLAY_METHODS)}")
    _check(a.activation in ACTIVATIONS, f"agent.activation={a.activation!r} is not valid; valid: {', '.join(ACTIVATIONS)}")
    _check(len(a.actor_hidden) > 0 and min(a.actor_hidden) > 0, f"agent.actor_hidden={list(a.actor_hidden)} needs positive sizes")
    _check(len(a.critic_hidden) > 0 and min(a.critic_hidden) > 0, f"agent.critic_hidden={list(a.critic_hidden)} needs positive sizes")
    _check(0 <= a.gamma < 1, f"agent.gamma={a.gamma} must be in [0, 1)")
    _check(0 < a.tau <= 1, f"agent.tau={a.tau} must be in (0, 1]")
    _check(a.actor_lr > 0, f"agent.actor_lr={a.actor_lr} must be > 0")
    _check(a.critic_lr > 0, f"agent.critic_lr={a.critic_lr} must be > 0")
    _check(a.critic_l2 >= 0, f"agent.critic_l2={a.critic_l2} must be >= 0")
    _check(a.reward_scale > 0, f"agent.reward_scale={a.reward_scale} must be > 0")
    _check(a.obs_clip > 0, f"agent.obs_clip={a.obs_clip} must be > 0")
    _check(a.max_grad_norm >= 0, f"agent.max_grad_norm={a.max_grad_norm} must be >= 0")
    _check(t.total_steps > 0, f"train.total_steps={t.total_steps} must be > 0")
    _check(t.num_envs > 0, f"train.num_envs={t.num_envs} must be > 0")
    _check(t.updates_per_iteration >= 0, f"train.updates_per_iteration={t.updates_per_iteration} must be >= 0")
    _check(t.batch_size > 0, f"train.batch_size={t.batch_size} must be > 0")
    _check(t.batch_size <= r.capacity, f"train.batch_size={t.batch_size} must be <= replay.capacity={r.capacity}")
    _check(t.num_envs <= r.capacity, f"train.num_envs={t.num_envs} must be <= replay.capacity={r.capacity}")
    _check(t.learning_starts >= 0, f"train.learning_starts={t.learning_starts} must be >= 0")
    _check(t.iterations_per_chunk > 0, f"train.iterations_per_chunk={t.iterations_per_chunk} must be > 0")
    _check(t.num_eval_envs > 0, f"train.num_eval_envs={t.num_eval_envs} must be > 0")
    _check(t.eval_every_chunks > 0, f"train.eval_every_chunks={t.eval_every_chunks} must be > 0")
    _check(t.epoch_steps > 0, f"train.epoch_steps={t.epoch_steps} must be > 0")
    _check(t.devices >= 0, f"train.devices={t.devices} must be >= 0 (0: all local devices)")
    _check(cfg.seed >= 0, f"seed={cfg.seed} must be >= 0")


# Where each traced hyperparameter lives in the config (`section.field`); sweeps may vary these
# inside one compiled program, everything else (sizes, U, noise kind...) is static.
TRACED_FIELDS = {
    "gamma": "agent.gamma", "tau": "agent.tau", "actor_lr": "agent.actor_lr", "critic_lr": "agent.critic_lr",
    "critic_l2": "agent.critic_l2", "reward_scale": "agent.reward_scale", "alpha": "replay.alpha",
    "beta0": "replay.beta0", "sigma": "noise.sigma", "delta": "noise.delta", "ou_theta": "noise.ou_theta",
    "ou_dt": "noise.ou_dt", "ou_mu": "noise.ou_mu"}


def hyperparams(cfg: Config) -> Hyperparams:
    """The traced scalars of a config; stack several with jax.tree.map(jnp.stack) to vmap them."""
    def value(path):
        section, field = path.split(".")
        return getattr(getattr(cfg, section), field)

    values = {name: jnp.asarray(value(path), jnp.float32) for name, path in TRACED_FIELDS.items()}
    if not cfg.replay.prioritized:  # plain DDPG: uniform sampling, whatever replay.alpha says
        values["alpha"] = jnp.zeros((), jnp.float32)
    return Hyperparams(**values)
