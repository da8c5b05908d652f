"""Exploration noise: OU statistics, Gaussian independence, parameter perturbations and sigma adaptation."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pddpg_jax import noise
from pddpg_jax.networks import Actor


def test_ou_matches_its_discrete_time_statistics():
    theta, mu, sigma, dt, envs, steps = 0.15, 0.3, 0.2, 1e-2, 4096, 400
    a = 1 - theta * dt
    stationary_var = sigma ** 2 * dt / (1 - a ** 2)
    key = jax.random.PRNGKey(0)
    x0 = mu + jnp.sqrt(stationary_var) * jax.random.normal(key, (envs, 1))

    def step(x, k):
        x = noise.ou_step(k, x, theta, mu, sigma, dt)
        return x, x[:, 0]
    _, xs = jax.lax.scan(step, x0, jax.random.split(jax.random.PRNGKey(1), steps))
    xs = np.asarray(xs, np.float64)
    # Started in the stationary law, it stays there: mean mu, variance sigma^2 dt / (1 - a^2).
    np.testing.assert_allclose(xs.mean(), mu, atol=0.01)
    np.testing.assert_allclose(xs[-1].var(), stationary_var, rtol=0.08)
    # Correlated in time: corr(x_t, x_{t+k}) = a^k, unlike Gaussian noise.
    dev = xs - mu
    for lag in (1, 100, 300):
        corr = np.mean(dev[:-lag] * dev[lag:]) / np.mean(dev ** 2)
        np.testing.assert_allclose(corr, a ** lag, atol=0.03)


def test_ou_resets_only_finished_envs():
    x = jnp.arange(6.0).reshape(3, 2)
    out = noise.ou_reset_where(x, jnp.array([0.0, 1.0, 0.0]), 0.5)
    np.testing.assert_array_equal(out, [[0, 1], [0.5, 0.5], [4, 5]])


def test_gaussian_noise_is_independent_per_env_and_clipped():
    action = jnp.zeros((20000, 2))
    out = np.asarray(noise.gaussian(jax.random.PRNGKey(0), action, 0.3))
    np.testing.assert_allclose(out.std(0), 0.3, rtol=0.03)
    assert abs(np.corrcoef(out[:, 0], out[:, 1])[0, 1]) < 0.03
    assert abs(np.corrcoef(out[:-1, 0], out[1:, 0])[0, 1]) < 0.03
    assert np.all(np.abs(noise.gaussian(jax.random.PRNGKey(1), action, 10.0)) <= 1.0)


@pytest.fixture(scope="module")
def actor_and_params():
    actor = Actor(action_size=2, hidden=(16, 16), layer_norm=True)
    return actor, actor.init(jax.random.PRNGKey(0), jnp.zeros((1, 5)))


def _layer_norm_leaves(tree):
    return [x for p, x in jax.tree_util.tree_leaves_with_path(tree) if "LayerNorm" in jax.tree_util.keystr(p)]


def test_perturbation_leaves_layer_norm_untouched(actor_and_params):
    _, params = actor_and_params
    eps = noise.sample_perturbation(jax.random.PRNGKey(1), params)
    perturbed = noise.perturb(params, eps, 0.5)
    assert len(_layer_norm_leaves(params)) == 4  # two LayerNorms, scale and bias each
    for before, after in zip(_layer_norm_leaves(params), _layer_norm_leaves(perturbed)):
        np.testing.assert_array_equal(before, after)
    for p, x in jax.tree_util.tree_leaves_with_path(eps):
        if "LayerNorm" not in jax.tree_util.keystr(p):
            assert float(jnp.std(x)) > 0.5  # Dense kernels and biases do get N(0, 1) noise


@pytest.mark.parametrize("layer_norm", [True, False])
def test_perturbed_actions_equal_the_materialised_perturbed_actors(layer_norm):
    # Each env i acts with its own actor theta + sigma eps_i; the exact form never builds it.
    actor = Actor(action_size=3, hidden=(32, 32), layer_norm=layer_norm)
    obs = jax.random.normal(jax.random.PRNGKey(2), (6, 5))
    params = actor.init(jax.random.PRNGKey(0), obs)
    eps = noise.sample_perturbations(jax.random.PRNGKey(1), params, 6)
    for sigma in (0.0, 0.3):
        materialised = jax.vmap(actor.apply)(noise.perturb(params, eps, sigma), obs)
        exact = noise.perturbed_actions(actor.apply, params, eps, sigma, obs)
        np.testing.assert_allclose(exact, materialised, rtol=1e-5, atol=1e-6)
    assert float(jnp.abs(exact - actor.apply(params, obs)).min()) > 1e-3  # every env's action moved


_kernel = lambda t: np.asarray(t["params"]["MLP_0"]["Dense_0"]["kernel"])


@pytest.mark.parametrize("batch_sizes", [(1,), (2,), (3,), (1, 2)])  # 2 envs start: all drawn (1,), few (others)
def test_perturbations_differ_per_env_and_resample_only_at_episode_start(actor_and_params, batch_sizes):
    _, params = actor_and_params
    eps = noise.sample_perturbations(jax.random.PRNGKey(2), params, 4)
    k = _kernel(eps)
    assert all(not np.allclose(k[i], k[j]) for i in range(4) for j in range(i + 1, 4))
    done = jnp.array([0.0, 1.0, 0.0, 1.0])
    new = noise.resample_where(jax.random.PRNGKey(3), eps, params, done, batch_sizes)
    k2 = _kernel(new)
    np.testing.assert_array_equal(k2[[0, 2]], k[[0, 2]])
    assert not np.allclose(k2[1], k[1]) and not np.allclose(k2[3], k[3]) and not np.allclose(k2[1], k2[3])
    assert 0.7 < k2[[1, 3]].std() < 1.3  # fresh N(0, 1) draws
    unchanged = noise.resample_where(jax.random.PRNGKey(3), eps, params, jnp.zeros(4), batch_sizes)
    np.testing.assert_array_equal(_kernel(unchanged), k)


def test_resampling_gives_the_same_perturbations_whichever_batch_draws_them_and_under_vmap(actor_and_params):
    _, params = actor_and_params
    eps = jax.vmap(lambda k: noise.sample_perturbations(k, params, 512))(jax.random.split(jax.random.PRNGKey(2), 3))
    starting = lambda *idx: jnp.zeros(512).at[jnp.array(idx)].set(1.0)
    done = jnp.stack([starting(5, 40), starting(*range(10)), starting(*range(100))])  # default batches: 2, 32, all
    keys = jax.random.split(jax.random.PRNGKey(3), 3)
    vmapped = jax.jit(jax.vmap(noise.resample_where, in_axes=(0, 0, None, 0)))(keys, eps, params, done)
    for i in range(3):
        one = jax.tree.map(lambda x: x[i], eps)
        results = [noise.resample_where(keys[i], one, params, done[i], sizes) for sizes in [None, (), (2,), (256,)]]
        results.append(jax.tree.map(lambda x: x[i], vmapped))
        for result in results[1:]:
            np.testing.assert_array_equal(_kernel(result), _kernel(results[0]))
        changed = np.any(_kernel(results[0]) != _kernel(one), axis=(1, 2))
        np.testing.assert_array_equal(changed, np.asarray(done[i]) > 0)


def test_sigma_adapts_towards_the_desired_distance(actor_and_params):
    actor, params = actor_and_params
    obs = jax.random.normal(jax.random.PRNGKey(4), (256, 5))
    eps = noise.sample_perturbation(jax.random.PRNGKey(5), params)
    small = noise.action_distance(actor.apply, params, eps, 1e-4, obs)
    large = noise.action_distance(actor.apply, params, eps, 5.0, obs)
    assert 0 < float(small) < 0.01 < 0.2 < float(large)
    assert float(noise.adapt_sigma(1e-4, small, 0.2, 1.01)) == pytest.approx(1e-4 * 1.01)
    assert float(noise.adapt_sigma(5.0, large, 0.2, 1.01)) == pytest.approx(5.0 / 1.01)
    # Iterating the rule drives the distance to delta.
    def adapt(sigma, key):
        d = noise.action_distance(actor.apply, params, noise.sample_perturbation(key, params), sigma, obs)
        return noise.adapt_sigma(sigma, d, 0.2, 1.01), d
    _, distances = jax.jit(lambda: jax.lax.scan(adapt, jnp.float32(1e-3), jax.random.split(jax.random.PRNGKey(6), 1500)))()
    assert float(distances[0]) < 0.01
    assert 0.15 < float(jnp.mean(distances[-200:])) < 0.25


def test_env_scales_run_evenly_from_the_minimum_to_one():
    np.testing.assert_allclose(noise.env_scales(5, 0.2)[:, 0], [0.2, 0.4, 0.6, 0.8, 1.0], rtol=1e-6)
    np.testing.assert_array_equal(noise.env_scales(4, 1.0), np.ones((4, 1)))
    np.testing.assert_array_equal(noise.env_scales(1, 0.0), np.ones((1, 1)))  # one env: the full noise


@pytest.mark.parametrize("kind", ["gaussian", "ou"])
def test_per_env_noise_scales_multiply_each_envs_action_noise(actor_and_params, kind):
    """With env_scale_min = 0, env i's deviation from the clean action is s_i = i / (n - 1) times the one
    it has without scales (the same keys); sigma is small so that nothing is clipped."""
    import pddpg_jax as pj
    actor, params = actor_and_params
    n = 5
    hp = pj.hyperparams(pj.Config(env="fast", noise={"kind": kind, "sigma": 0.01}))
    obs = jax.random.normal(jax.random.PRNGKey(7), (n, 5))
    deviation = {}
    for scale_min in (1.0, 0.0):
        exploration = noise.make(kind, actor.apply, n, 2, env_scale_min=scale_min)
        state = exploration.init(jax.random.PRNGKey(8), params, hp)
        actions, _ = exploration.act(state, jax.random.PRNGKey(9), params, obs, hp)
        deviation[scale_min] = np.asarray(actions - actor.apply(params, obs))
    assert np.all(np.abs(deviation[1.0]) > 1e-5)  # every env explores without scales
    np.testing.assert_allclose(deviation[0.0], np.linspace(0, 1, n)[:, None] * deviation[1.0], atol=2e-6)


def test_per_env_noise_scales_give_each_env_its_perturbation_std(actor_and_params):
    """Parameter noise with scales: env i acts with theta + sigma s_i eps_i (env 0 with the clean actor)."""
    import pddpg_jax as pj
    actor, params = actor_and_params
    n, sigma = 5, 0.3
    hp = pj.hyperparams(pj.Config(env="fast", noise={"kind": "adaptive", "sigma": sigma}))
    obs = jax.random.normal(jax.random.PRNGKey(7), (n, 5))
    exploration = noise.make("adaptive", actor.apply, n, 2, env_scale_min=0.0)
    state = exploration.init(jax.random.PRNGKey(8), params, hp)
    actions, _ = exploration.act(state, jax.random.PRNGKey(9), params, obs, hp)
    for i, s_i in enumerate(np.linspace(0, 1, n)):
        eps_i = jax.tree.map(lambda e: e[i], state.perturbation)
        expected = actor.apply(noise.perturb(params, eps_i, sigma * s_i), obs[i])
        np.testing.assert_allclose(actions[i], expected, atol=1e-5)
    assert float(jnp.max(jnp.abs(actions[-1] - actor.apply(params, obs[-1])))) > 0.01  # the last env explores
