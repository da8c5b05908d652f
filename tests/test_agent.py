"""The learner's math against hand computations in float64 NumPy."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pddpg_jax as pj
from pddpg_jax import agent, normalization
from pddpg_jax.networks import make_networks

OBS, ACT, HIDDEN = 3, 2, 4


# Two learners: the default (LayerNorm, the action at the critic's input, the actor after the critic
# step) and baselines' (the action joins after the first hidden layer; both gradients from the same
# parameters).
ARCHITECTURES = {"default": dict(actor_hidden=(HIDDEN,), critic_hidden=(HIDDEN,)),
                 "baselines": dict(actor_hidden=(HIDDEN, 3), critic_hidden=(HIDDEN, 3), critic_action_layer=1,
                                   actor_after_critic=False)}


@pytest.fixture(scope="module", params=list(ARCHITECTURES))
def setup(request):
    cfg = pj.Config(env="fast", noise="none",
                    agent=pj.AgentConfig(**ARCHITECTURES[request.param], critic_l2=0.01, gamma=0.9, tau=0.1,
                                         actor_lr=1e-4, critic_lr=1e-3, normalize_observations=False))
    assert cfg.agent.layer_norm  # the default, for every noise
    hp = pj.hyperparams(cfg)
    nets = make_networks(cfg, ACT)
    state = agent.init(jax.random.PRNGKey(3), cfg, hp, nets, OBS, ACT)
    # Move every parameter away from its init (LayerNorm's 1 and 0, the near-zero last layers) so every term matters.
    rng = np.random.default_rng(0)
    bump = lambda p: jax.tree.map(lambda x: jnp.asarray(rng.normal(size=x.shape) * 0.5, jnp.float32), p)
    state = state.replace(actor=bump(state.actor), critic=bump(state.critic),
                          target_actor=bump(state.actor), target_critic=bump(state.critic))
    batch = {"obs": rng.normal(size=(5, OBS)).astype(np.float32),
             "action": rng.uniform(-1, 1, size=(5, ACT)).astype(np.float32),
             "reward": rng.normal(size=5).astype(np.float32),
             "next_obs": rng.normal(size=(5, OBS)).astype(np.float32),
             "terminated": np.array([0, 1, 0, 0, 1], np.float32)}
    weights = np.array([1.0, 0.5, 0.25, 1.0, 0.75], np.float32)
    return cfg, hp, nets, state, batch, weights


def np_params(p):
    return jax.tree.map(lambda x: np.asarray(x, np.float64), p)["params"]


def np_mlp(p, x):
    """Dense -> LayerNorm (flax: eps 1e-6, biased variance) -> relu, for each layer of p."""
    for i in range(sum(k.startswith("Dense_") for k in p)):
        x = x @ p[f"Dense_{i}"]["kernel"] + p[f"Dense_{i}"]["bias"]
        ln = p[f"LayerNorm_{i}"]
        x = (x - x.mean(-1, keepdims=True)) / np.sqrt(x.var(-1, keepdims=True) + 1e-6) * ln["scale"] + ln["bias"]
        x = np.maximum(x, 0)
    return x


def np_actor(p, obs):
    return np.tanh(np_mlp(p["MLP_0"], obs) @ p["Dense_0"]["kernel"] + p["Dense_0"]["bias"])


def np_critic(p, obs, act):
    if "MLP_1" in p:  # the action joins after the first MLP
        h = np_mlp(p["MLP_1"], np.concatenate([np_mlp(p["MLP_0"], obs), act], -1))
    else:
        h = np_mlp(p["MLP_0"], np.concatenate([obs, act], -1))
    return (h @ p["Dense_0"]["kernel"] + p["Dense_0"]["bias"])[:, 0]


def np_losses(state, batch, weights, gamma, l2):
    c = np_params(state.critic)
    ta, tc = np_params(state.target_actor), np_params(state.target_critic)
    b = {k: np.asarray(v, np.float64) for k, v in batch.items()}
    y = b["reward"] + gamma * (1 - b["terminated"]) * np_critic(tc, b["next_obs"], np_actor(ta, b["next_obs"]))
    td = y - np_critic(c, b["obs"], b["action"])
    # TF's l2_regularizer (sum w^2 / 2) on every critic kernel, as baselines' DDPG.
    kernels = [c["Dense_0"]["kernel"]] + [layer["kernel"] for name, mlp in c.items() if name.startswith("MLP")
                                          for layer in mlp.values() if "kernel" in layer]
    l2_term = l2 * sum(np.sum(k ** 2) for k in kernels) / 2
    critic_loss = np.mean(weights * td ** 2) + l2_term
    return critic_loss, td


def test_critic_loss_and_td_match_hand_computation(setup):
    cfg, hp, nets, state, batch, weights = setup
    want_loss, want_td = np_losses(state, batch, weights, 0.9, 0.01)
    target = agent.td_target(nets, state.target_actor, state.target_critic, batch["reward"], batch["next_obs"],
                             batch["terminated"], hp.gamma)
    loss, td = agent.critic_loss(state.critic, nets, batch["obs"], batch["action"], target, weights, hp.critic_l2)
    np.testing.assert_allclose(loss, want_loss, rtol=1e-5)
    np.testing.assert_allclose(td[:, 0], want_td, rtol=1e-5, atol=1e-6)


def test_terminated_transitions_do_not_bootstrap(setup):
    cfg, hp, nets, state, batch, _ = setup
    target = agent.td_target(nets, state.target_actor, state.target_critic, batch["reward"], batch["next_obs"],
                             batch["terminated"], hp.gamma)
    next_q = nets.critic.apply(state.target_critic, batch["next_obs"],
                               nets.actor.apply(state.target_actor, batch["next_obs"]))
    terminal = batch["terminated"] == 1
    np.testing.assert_array_equal(target[terminal], batch["reward"][terminal])
    np.testing.assert_allclose(target[~terminal], batch["reward"][~terminal] + 0.9 * next_q[~terminal], rtol=1e-6)
    assert np.all(np.abs(next_q[terminal]) > 1e-3)  # the masked term was not zero by accident


def _numeric_grad(f, params, h=1e-6):
    """Central differences over every parameter, in float64 throughout (NumPy arrays: JAX would
    round the perturbed parameters back to float32), in the order of ravel_pytree."""
    leaves, treedef = jax.tree.flatten(jax.tree.map(lambda x: np.asarray(x, np.float64), params))
    sizes = [x.size for x in leaves]
    flat = np.concatenate([x.ravel() for x in leaves])

    def unravel(v):
        parts = np.split(v, np.cumsum(sizes)[:-1])
        return jax.tree.unflatten(treedef, [p.reshape(x.shape) for p, x in zip(parts, leaves)])

    grad = np.zeros_like(flat)
    for i in range(flat.size):
        e = np.zeros_like(flat)
        e[i] = h
        grad[i] = (f(unravel(flat + e)) - f(unravel(flat - e))) / (2 * h)
    return grad


def test_update_is_one_adam_step_on_the_hand_gradients(setup):
    import jax.flatten_util  # noqa: F401
    cfg, hp, nets, state, batch, weights = setup
    new, td_abs, metrics = agent.update(state, batch, weights, cfg, hp, nets)

    # Critic: gradient of the hand loss by finite differences; Adam's first step is -lr * g / (|g| + eps).
    def critic_loss_of(p):
        return np_losses(state.replace(critic=p), batch, weights, 0.9, 0.01)[0]
    g_c = _numeric_grad(critic_loss_of, state.critic)
    c0, _ = jax.flatten_util.ravel_pytree(state.critic)
    c1, _ = jax.flatten_util.ravel_pytree(new.critic)
    np.testing.assert_allclose(c1, np.asarray(c0) - cfg.agent.critic_lr * g_c / (np.abs(g_c) + 1e-8), atol=2e-6)

    # Actor: -mean Q(s, mu(s)) under the updated critic (baselines: the critic the step started with).
    c_new = np_params(new.critic if cfg.agent.actor_after_critic else state.critic)
    def actor_loss_of(p):
        obs = np.asarray(batch["obs"], np.float64)
        return -np.mean(np_critic(c_new, obs, np_actor(p["params"], obs)))
    g_a = _numeric_grad(actor_loss_of, state.actor)
    a0, _ = jax.flatten_util.ravel_pytree(state.actor)
    a1, _ = jax.flatten_util.ravel_pytree(new.actor)
    np.testing.assert_allclose(a1, np.asarray(a0) - cfg.agent.actor_lr * g_a / (np.abs(g_a) + 1e-8), atol=2e-7)
    # Adam's first step shows only the gradient's signs; the loss shows which critic the actor saw.
    np.testing.assert_allclose(metrics["actor_loss"], actor_loss_of({"params": np_params(state.actor)}), rtol=1e-5)

    np.testing.assert_allclose(td_abs, np.abs(np_losses(state, batch, weights, 0.9, 0.01)[1]), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(metrics["critic_loss"], np_losses(state, batch, weights, 0.9, 0.01)[0], rtol=1e-5)


def test_soft_update_math(setup):
    _, _, _, state, _, _ = setup
    new = agent.soft_update(state.target_critic, state.critic, 0.1)
    for t, o, n in zip(jax.tree.leaves(state.target_critic), jax.tree.leaves(state.critic), jax.tree.leaves(new)):
        np.testing.assert_allclose(n, 0.9 * np.asarray(t) + 0.1 * np.asarray(o), rtol=1e-6, atol=1e-7)
    same = agent.soft_update(state.target_critic, state.critic, 1.0)
    for o, n in zip(jax.tree.leaves(state.critic), jax.tree.leaves(same)):
        np.testing.assert_allclose(n, o, rtol=1e-6)


def test_update_targets_move_by_tau_towards_new_online(setup):
    cfg, hp, nets, state, batch, weights = setup
    new, _, _ = agent.update(state, batch, weights, cfg, hp, nets)
    for t, o, n in zip(jax.tree.leaves(state.target_actor), jax.tree.leaves(new.actor), jax.tree.leaves(new.target_actor)):
        np.testing.assert_allclose(n, 0.9 * np.asarray(t) + 0.1 * np.asarray(o), rtol=1e-5, atol=1e-7)


def test_running_observation_stats_match_numpy():
    rng = np.random.default_rng(1)
    data = rng.normal(3.0, 2.0, size=(300, 4)).astype(np.float32)
    stats = normalization.init(4)
    for chunk in np.split(data, [7, 100, 101, 250]):
        stats = normalization.update(stats, jnp.asarray(chunk))
    np.testing.assert_allclose(stats.mean, data.mean(0), rtol=1e-5)
    np.testing.assert_allclose(stats.m2 / stats.count, data.var(0), rtol=1e-4)
    z = normalization.normalize(stats, jnp.asarray(data), clip=100.0)
    np.testing.assert_allclose(np.asarray(z).std(0), 1.0, rtol=1e-3)
    assert float(jnp.max(normalization.normalize(stats, jnp.asarray(data) * 100, clip=5.0))) == 5.0


# What these tests check does not depend on where the action joins the critic: one architecture.
ONE_ARCHITECTURE = pytest.mark.parametrize("setup", ["default"], indirect=True)


def _two_updates(state, batch, weights, cfg, hp, nets):
    """Two updates in a row: Adam's second step reads the moments the first one stored."""
    update = jax.jit(agent.update, static_argnums=(3, 5))
    for _ in range(2):
        state, td_abs, _ = update(state, batch, weights, cfg, hp, nets)
    return state, td_abs


def _with_agent(cfg, **changes):
    return cfg.replace(agent=changes)


@ONE_ARCHITECTURE
def test_matmul_precision_sets_the_matrix_products_precision(setup):
    cfg, hp, nets, state, batch, weights = setup
    lowered = {p: jax.jit(lambda s, p=p: agent.update(s, batch, weights, _with_agent(cfg, matmul_precision=p), hp, nets)[0])
               .lower(state).as_text() for p in ("default", "float32", "bfloat16")}
    assert "HIGHEST" in lowered["float32"] and "HIGHEST" not in lowered["default"]
    assert "lhs_precision_type = bf16" in lowered["bfloat16"] and "bf16" not in lowered["default"]
    # The knob changes nothing else: on a CPU (whose products are float32 whatever they ask for) the
    # updates are the default's, bit for bit.
    if jax.default_backend() == "cpu":
        for p in ("float32", "bfloat16"):
            got, _ = _two_updates(state, batch, weights, _with_agent(cfg, matmul_precision=p), hp, nets)
            want, _ = _two_updates(state, batch, weights, cfg, hp, nets)
            for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(want)):
                np.testing.assert_array_equal(a, b)


@ONE_ARCHITECTURE
def test_clipped_double_q_takes_the_smaller_target_and_the_actor_climbs_the_first_critic(setup):
    cfg, hp, nets, state, batch, weights = setup
    twin_cfg = _with_agent(cfg, clipped_double_q=True)
    twin_nets = make_networks(twin_cfg, ACT)
    twin = agent.init(jax.random.PRNGKey(5), twin_cfg, hp, twin_nets, OBS, ACT).replace(
        actor=state.actor, target_actor=state.target_actor)
    rng = np.random.default_rng(2)  # move the critics away from their init, each its own way
    bump = lambda p: jax.tree.map(lambda x: jnp.asarray(rng.normal(size=x.shape) * 0.5, jnp.float32), p)
    twin = twin.replace(critic=bump(twin.critic), target_critic=bump(twin.critic))
    one = lambda params, i: {"params": jax.tree.map(lambda x: x[i], params["params"]["VmapCritic_0"])}
    q = lambda params, i, obs, act: nets.critic.apply(one(params, i), obs, act)  # a single critic's Q

    obs, act, next_obs = batch["obs"], batch["action"], batch["next_obs"]
    qs = agent.q_values(twin_nets, twin.critic, obs, act)
    assert qs.shape == (5, 2)
    for i in range(2):
        np.testing.assert_allclose(qs[:, i], q(twin.critic, i, obs, act), rtol=1e-6)
    next_action = nets.actor.apply(twin.target_actor, next_obs)
    next_q = np.stack([q(twin.target_critic, i, next_obs, next_action) for i in range(2)], -1)
    assert np.any(next_q[:, 0] < next_q[:, 1]) and np.any(next_q[:, 1] < next_q[:, 0])  # the min picks both
    target = agent.td_target(twin_nets, twin.target_actor, twin.target_critic, batch["reward"], next_obs,
                             batch["terminated"], hp.gamma)
    np.testing.assert_allclose(target, batch["reward"] + 0.9 * (1 - batch["terminated"]) * next_q.min(-1), rtol=1e-5)

    loss, td = agent.critic_loss(twin.critic, twin_nets, obs, act, target, weights, hp.critic_l2)
    kernels = sum(np.sum(np.square(x)) for path, x in jax.tree_util.tree_leaves_with_path(twin.critic)
                  if "kernel" in jax.tree_util.keystr(path))
    want_td = np.asarray(target)[:, None] - np.asarray(qs)
    np.testing.assert_allclose(td, want_td, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(loss, np.sum(np.mean(weights[:, None] * want_td ** 2, 0)) + 0.01 * kernels / 2, rtol=1e-5)
    a_loss = agent.actor_loss(twin.actor, twin.critic, twin_nets, obs)
    np.testing.assert_allclose(a_loss, -np.mean(q(twin.critic, 0, obs, nets.actor.apply(twin.actor, obs))), rtol=1e-5)

    new, td_abs, _ = jax.jit(agent.update, static_argnums=(3, 5))(twin, batch, weights, twin_cfg, hp, twin_nets)
    np.testing.assert_allclose(td_abs, np.abs(want_td).mean(-1), rtol=1e-5, atol=1e-6)
    for i in range(2):  # both critics learn
        assert not np.allclose(one(new.critic, i)["params"]["Dense_0"]["kernel"], one(twin.critic, i)["params"]["Dense_0"]["kernel"])


@ONE_ARCHITECTURE
def test_an_n_step_batch_bootstraps_with_its_own_discount(setup):
    cfg, hp, nets, state, batch, weights = setup
    discount = np.array([0.9, 0.81, 0.729, 0.9, 0.5], np.float32)
    new, td_abs, metrics = jax.jit(agent.update, static_argnums=(3, 5))(
        state, {**batch, "discount": discount}, weights, cfg, hp, nets)
    next_q = nets.critic.apply(state.target_critic, batch["next_obs"], nets.actor.apply(state.target_actor, batch["next_obs"]))
    target = batch["reward"] + discount * (1 - batch["terminated"]) * next_q
    q = nets.critic.apply(state.critic, batch["obs"], batch["action"])
    np.testing.assert_allclose(td_abs, np.abs(target - q), rtol=1e-5, atol=1e-6)
