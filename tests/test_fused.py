"""The fused (Pallas) learner against the XLA update: equal to float tolerance, in interpret mode on the CPU.

Each comparison makes two updates in a row (Adam's second step reads the moments the first stored)
from parameters moved away from their init, so that every LayerNorm and bias term matters, and
compares everything the update returns: the four networks, both Adam states, |TD| and the metrics.
"""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pddpg_jax as pj
from pddpg_jax import agent, noise
from pddpg_jax.config import ConfigError
from pddpg_jax.experimental import fused
from pddpg_jax.experimental.fused import kernels
from pddpg_jax.networks import make_networks

OBS, ACT = 17, 6  # halfcheetah's: both padded inside the fused update (to 32 and 16)

# name: (AgentConfig fields, batch size, PER weights or unit weights)
CASES = {
    # The paper grid's learner (baselines' DDPG): 64-64 LayerNorm, the action after the first layer,
    # both gradients from the batch's starting critic, critic L2.
    "paper": (dict(actor_hidden=(64, 64), critic_hidden=(64, 64), critic_action_layer=1, actor_after_critic=False,
                   critic_l2=0.01), 64, True),
    # The MJX default's shapes: batch 4,096 (64 tiles of 64 rows), 256-256 LayerNorm.
    "mjx_default": (dict(actor_hidden=(256, 256), critic_hidden=(256, 256)), 4096, True),
    # No LayerNorm, unit weights (uniform replay), sizes that pad: hidden 24 and 40, 100 rows.
    "no_layer_norm": (dict(actor_hidden=(24, 40), critic_hidden=(40, 24), critic_action_layer=1, layer_norm=False),
                      100, False),
    # LayerNorm over padded hidden features (only the real ones count), float32 matrix products.
    "padded_layer_norm": (dict(actor_hidden=(24, 40), critic_hidden=(40, 24), critic_l2=0.1,
                               matmul_precision="float32"), 100, True),
    # Three hidden layers (the loops over layers, a middle layer's backward pass), the action at layer 2.
    "three_hidden_layers": (dict(actor_hidden=(16, 24, 16), critic_hidden=(24, 16, 16), critic_action_layer=2),
                            40, True),
    # The action at layer 1 (its own weight rows there, the layer below it the critic's only) with
    # LayerNorm over padded features, the actor after the updated critic.
    "action_at_layer_1_padded_layer_norm": (dict(actor_hidden=(20, 24), critic_hidden=(40, 20), critic_action_layer=1,
                                                 critic_l2=0.1), 40, True),
}


def make(agent_fields: dict, batch_size: int, per_weights: bool, noise_kind: str = "adaptive", seed: int = 0):
    cfg = pj.Config(env="fast", noise=noise_kind, agent=pj.AgentConfig(**agent_fields))
    hp = pj.hyperparams(cfg)
    nets = make_networks(cfg, ACT)
    state = agent.init(jax.random.PRNGKey(seed), cfg, hp, nets, OBS, ACT)
    rng = np.random.default_rng(seed)
    # Every parameter away from its init (LayerNorm's 1 and 0, the near-zero last layers).
    bump = lambda p: jax.tree.map(lambda x: x + jnp.asarray(rng.normal(size=x.shape) * 0.3, jnp.float32), p)  # noqa: E731
    state = state.replace(actor=bump(state.actor), critic=bump(state.critic),
                          target_actor=bump(state.actor), target_critic=bump(state.critic))
    batch = {"obs": rng.normal(size=(batch_size, OBS)).astype(np.float32),
             "action": rng.uniform(-1, 1, size=(batch_size, ACT)).astype(np.float32),
             "reward": rng.normal(size=batch_size).astype(np.float32),
             "next_obs": rng.normal(size=(batch_size, OBS)).astype(np.float32),
             "terminated": (rng.uniform(size=batch_size) < 0.2).astype(np.float32)}
    weights = (rng.uniform(0.1, 1.0, size=batch_size) if per_weights else np.ones(batch_size)).astype(np.float32)
    return cfg, hp, nets, state, batch, weights


def xla_step(cfg, nets):
    return lambda s, b, w, h: agent.update(s, b, w, cfg, h, nets)


def fused_step(cfg):
    return lambda s, b, w, h: fused.update(s, b, w, cfg, h)


def two_updates(step, state, batch, weights, hp):
    step = jax.jit(step)
    state, _, _ = step(state, batch, weights, hp)
    return step(state, batch, weights, hp)


def assert_trees_close(got, want, rtol=1e-4):
    """Every leaf within rtol of the XLA one, relative to that leaf's largest magnitude (TD errors
    near 0 carry the rounding of the larger Q values they are differences of)."""
    got_leaves = jax.tree_util.tree_leaves_with_path(got)
    assert jax.tree.structure(got) == jax.tree.structure(want)
    for (path, g), w in zip(got_leaves, jax.tree.leaves(want)):
        g, w = np.asarray(g), np.asarray(w)
        assert g.shape == w.shape and g.dtype == w.dtype, jax.tree_util.keystr(path)
        scale = max(float(np.max(np.abs(w))), 1e-30) if w.size else 1.0
        np.testing.assert_allclose(g, w, rtol=rtol, atol=rtol * scale, err_msg=jax.tree_util.keystr(path))


def assert_updates_close(got, want, start):
    """The update's outputs: the networks by how far they moved from `start` (an Adam step is about
    lr whatever the gradient, so the parameters themselves would hide a wrong step size: within 1%
    of each leaf's largest move, float32 rounding of the parameters being ~1e-3 of it), the rest
    (Adam's moments, which are the gradients' averages, |TD| and the metrics) within 1e-4."""
    nets = ("actor", "critic", "target_actor", "target_critic")
    # Adam moves a parameter by lr * mu / (sqrt(nu) + eps): one whose gradient is at float32 rounding level
    # (1e-7 of its leaf's largest: the sum of its rows' terms is then noise that each summation order draws
    # anew) moves by an arbitrary part of lr. Such moves are not compared; their moments are, below.
    def resolved(opt_state):
        return jax.tree.map(lambda mu: jnp.abs(mu) > 1e-7 * jnp.max(jnp.abs(mu)), opt_state[0].mu)
    masks = {"actor": resolved(want[0].actor_opt), "critic": resolved(want[0].critic_opt)}
    masks |= {"target_actor": masks["actor"], "target_critic": masks["critic"]}
    moved = lambda agent_state: {n: jax.tree.map(lambda a, b, m: jnp.where(m, a - b, 0.0), getattr(agent_state, n),  # noqa: E731
                                                 getattr(start, n), masks[n]) for n in nets}
    assert_trees_close(moved(got[0]), moved(want[0]), rtol=1e-2)
    rest = lambda result: (result[0].actor_opt, result[0].critic_opt, *result[1:])  # noqa: E731
    assert_trees_close(rest(got), rest(want))


@pytest.mark.parametrize("case", list(CASES))
def test_fused_update_equals_the_xla_update(case):
    cfg, hp, nets, state, batch, weights = make(*CASES[case])
    want = two_updates(xla_step(cfg, nets), state, batch, weights, hp)
    got = two_updates(fused_step(cfg), state, batch, weights, hp)
    assert_updates_close(got, want, state)
    assert int(got[0].critic_opt[0].count) == 2


@pytest.mark.parametrize("kind", list(noise.KINDS))
def test_every_noise_kinds_actor_acts_the_same_after_a_fused_update(kind):
    """The update does not read the noise kind; each kind's actor, and what its exploration does with
    it (parameter noise: perturbed actors and the adaptation's distance), comes out the same."""
    # The paper case's shapes: the same programs, compiled once for all kinds (the compilation cache).
    cfg, hp, nets, state, batch, weights = make(*CASES["paper"], noise_kind=kind)
    want = two_updates(xla_step(cfg, nets), state, batch, weights, hp)
    got = two_updates(fused_step(cfg), state, batch, weights, hp)
    assert_updates_close(got, want, state)
    got, want = got[0], want[0]

    exploration = noise.make(kind, nets.actor.apply, num_envs=4, action_size=ACT)
    obs, key = jnp.asarray(batch["obs"][:4]), jax.random.PRNGKey(1)

    def explore(actor):
        noise_state = exploration.init(key, actor, hp)
        actions, noise_state = exploration.act(noise_state, key, actor, obs, hp)
        return actions, exploration.adapt(noise_state, key, actor, jnp.asarray(batch["obs"]), hp)
    assert_trees_close(jax.jit(explore)(got.actor), jax.jit(explore)(want.actor))


def test_fused_update_vmapped_over_runs_equals_the_xla_update():
    """Runs of one program (the paper grid's shape: batch 64, 64-64 LayerNorm), each with its own
    parameters, batch, weights and hyperparameters."""
    runs = 3
    made = [make(CASES["paper"][0], 64, True, seed=seed) for seed in range(runs)]
    cfg, _, nets = made[0][:3]
    stack = lambda trees: jax.tree.map(lambda *x: jnp.stack(x), *trees)  # noqa: E731
    states, batches, weights = (stack([m[i] for m in made]) for i in (3, 4, 5))
    hps = stack([pj.hyperparams(cfg.replace(agent={"critic_lr": 1e-3 * (r + 1), "actor_lr": 1e-4 * (r + 1),
                                                   "tau": 0.01 * (r + 1), "gamma": 0.9 + 0.02 * r}))
                 for r in range(runs)])

    def run(step):
        return jax.jit(jax.vmap(lambda s, b, w, h: two_updates(step, s, b, w, h)))(states, batches, weights, hps)
    assert_updates_close(run(fused_step(cfg)), run(xla_step(cfg, nets)), states)


def test_the_fused_learners_state_is_checkpointed_as_flax_trees(tmp_path):
    """The fused learner keeps its state packed; given the learner, checkpoints hold the AgentState an XLA
    run holds (either reads the other's), and restore it packed, vmapped runs too."""
    from flax import struct

    from pddpg_jax import checkpoint

    @struct.dataclass
    class State:
        agent: object
        replay: object

    cfg, hp, nets, state, batch, weights = make(*CASES["action_at_layer_1_padded_layer_norm"][:1], 8, True)
    runs = jax.tree.map(lambda x: jnp.stack([x, 2 * x]), state)  # two runs of a grid
    learner = fused.learner(cfg, nets, OBS, ACT)
    packed = learner.from_agent_state(runs)
    assert isinstance(packed, fused.PackedAgent) and packed.packed_critic["wa1"].shape == (2, 16, 32)
    mgr = checkpoint.manager(str(tmp_path), keep=2)
    checkpoint.save(mgr, 1, State(packed, {"x": jnp.zeros(3)}), learner=learner)
    as_xla, _, _ = checkpoint.restore(mgr, jax.eval_shape(lambda: State(runs, {"x": jnp.zeros(3)})))
    as_fused, _, _ = checkpoint.restore(mgr, jax.eval_shape(lambda: State(packed, {"x": jnp.zeros(3)})),
                                        learner=learner)
    assert isinstance(as_fused.agent, fused.PackedAgent)
    assert_trees_close(as_xla.agent, runs, rtol=0)
    assert_trees_close(as_fused.agent, packed, rtol=0)
    assert_trees_close(packed.critic, runs.critic, rtol=0)  # the views read like an AgentState


@pytest.mark.parametrize("field, value", [("clipped_double_q", True), ("n_step", 3), ("max_grad_norm", 1.0),
                                          ("activation", "tanh"), ("critic_hidden", (400, 300))])
def test_the_fused_learner_refuses_what_it_does_not_implement(field, value):
    cfg = pj.Config(env="fast", agent=pj.AgentConfig(**{field: value}))
    with pytest.raises(ConfigError, match=f"fused learner does not support agent.{field}"):
        fused.learner(cfg, make_networks(cfg, ACT), OBS, ACT)
    fused.learner(pj.Config(env="fast"), make_networks(pj.Config(env="fast"), ACT), OBS, ACT)


@pytest.mark.parametrize("precision, in_the_kernels", [("tensorfloat32", "precision=(Precision.HIGH, Precision.HIGH)"),
                                                       ("bfloat16", "precision=BF16_BF16_F32")])
def test_the_kernels_multiply_at_the_configured_precision(precision, in_the_kernels):
    """Pallas' Triton lowering has TF32 (Precision.HIGH) and bf16 inputs with float32 accumulation (the
    BF16_BF16_F32 preset): the kernels' products carry them."""
    cfg, hp, nets, state, batch, weights = make(dict(actor_hidden=(16,), critic_hidden=(16,),
                                                     matmul_precision=precision), 16, True)
    text = str(jax.make_jaxpr(lambda s: fused.update(s, batch, weights, cfg, hp))(state))
    assert text.count("pallas_call") == 4 and text.count(in_the_kernels) > 0
    assert "precision=None" not in text and "Precision.HIGHEST" not in text


def test_feature_sizes_pad_to_what_triton_multiplies():
    assert [fused.padded(n) for n in (1, 6, 16, 17, 64, 100, 256)] == [16, 16, 16, 32, 64, 128, 256]


# The paper grid's program vmaps 80 runs; the MJX default is one run.
@pytest.mark.parametrize("case, runs", [("paper", 80), ("mjx_default", None), ("padded_layer_norm", 3)])
def test_the_kernels_lower_to_triton_for_a_gpu(monkeypatch, case, runs):
    """What a CPU can check of the GPU path: Pallas' Triton lowering accepts every kernel (each
    operation has a Triton rule, every array is a power of two), alone and vmapped over runs; the
    four kernels are the update's only Triton calls. Triton's own compilation needs the GPU."""
    monkeypatch.setattr(kernels, "_interpret", lambda: False)
    cfg, hp, nets, state, batch, weights = make(*CASES[case])
    step = fused_step(cfg)
    args = (state, batch, weights, hp)
    if runs:
        step, args = jax.vmap(step), jax.tree.map(lambda x: jnp.stack([x] * runs), args)
    text = jax.jit(step).trace(*args).lower(lowering_platforms=("cuda",)).as_text()
    assert text.count("@__gpu$xla.gpu.triton") == 4


def test_a_ref_read_at_a_row_offset_reads_and_writes_those_rows():
    """kernels._RowsAt (the gradient kernels' weights, at a 0 the compiler cannot see) shifts rows, not
    columns, for reads, writes and `+=`; here at offset 2."""
    from jax.experimental import pallas as pl

    x = jnp.arange(32.0).reshape(8, 4)

    def kernel(zero_ref, x_ref, o_ref):
        zero = zero_ref[0]
        o_ref[...] = jnp.zeros(o_ref.shape)
        shifted_x, shifted_o = kernels._RowsAt(x_ref, zero), kernels._RowsAt(o_ref, zero)
        shifted_o[pl.ds(1, 2), :] = shifted_x[pl.ds(0, 2), :]
        shifted_o[pl.ds(0, 4), pl.ds(0, 2)] += shifted_x[pl.ds(0, 4), pl.ds(2, 2)]

    out = pl.pallas_call(kernel, out_shape=jax.ShapeDtypeStruct((8, 4), jnp.float32), interpret=True)(
        jnp.array([2], jnp.int32), x)
    want = np.zeros((8, 4), np.float32)
    want[3:5] = x[2:4]
    want[2:6, :2] += x[2:6, 2:]
    np.testing.assert_array_equal(out, want)
