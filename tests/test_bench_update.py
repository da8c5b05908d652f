"""bench_update's own pieces: the variants' overrides and the kernel count it reports."""
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import pytest

sys.path.insert(0, str(Path(__file__).parent.parent / "experiments"))
import bench_update  # noqa: E402

from helpers import small_config  # noqa: E402

HLO = """HloModule m, entry_computation_layout={(f32[4]{0})->f32[4]{0}}

%fused_computation (param_0: f32[4]) -> f32[4] {
  %param_0 = f32[4]{0} parameter(0)
  ROOT %add = f32[4]{0} add(f32[4]{0} %param_0, f32[4]{0} %param_0)
}

%fused_computation.1 (param_0.1: f32[4]) -> (f32[4], f32[4]) {
  %param_0.1 = f32[4]{0} parameter(0)
  %copy.1 = f32[4]{0} copy(f32[4]{0} %param_0.1)
  ROOT %tuple = (f32[4]{0}, f32[4]{0}) tuple(f32[4]{0} %copy.1, f32[4]{0} %copy.1)
}

ENTRY %main (x: f32[4]) -> f32[4] {
  %x = f32[4]{0} parameter(0)
  %fusion = f32[4]{0} fusion(f32[4]{0} %x), kind=kLoop, calls=%fused_computation
  %fusion.1 = (f32[4]{0}, f32[4]{0}) fusion(f32[4]{0} %fusion), kind=kLoop, calls=%fused_computation.1
  %get-tuple-element = f32[4]{0} get-tuple-element((f32[4]{0}, f32[4]{0}) %fusion.1), index=0
  %custom-call = f32[4]{0} custom-call(f32[4]{0} %get-tuple-element), custom_call_target="__cublas$gemm"
  ROOT %copy = f32[4]{0} copy(f32[4]{0} %custom-call)
}
"""


def test_kernel_count_counts_launches_outside_fused_computations():
    # two fusions (one of them multi-output, a tuple shape), a library call and a copy; not the
    # fused computations' own instructions, parameters or tuple plumbing
    assert bench_update.kernel_count(HLO) == 4


def test_kernel_count_sees_more_kernels_in_a_bigger_program():
    x = jnp.ones((64, 64))
    count = lambda f: bench_update.kernel_count(jax.jit(f).lower(x).compile().as_text())
    one = count(lambda x: x @ x)
    three = count(lambda x: jnp.sort(jnp.tanh(x @ x) @ x, axis=0) @ x)
    assert 1 <= one < three


def test_variants_override_only_what_they_name():
    cfg = small_config().replace(replay={"capacity": 4096})  # room for the batch-size ablations
    for name, overrides in bench_update.VARIANTS.items():
        got = bench_update.override(cfg, overrides)
        for path, value in overrides.items():
            section, field = path.split(".")
            assert getattr(getattr(got, section), field) == value
        unchanged = {f"{s}.{f}" for s in ("agent", "replay", "train", "noise")
                     for f in vars(getattr(cfg, s))} - set(overrides)
        for path in unchanged:
            section, field = path.split(".")
            assert getattr(getattr(got, section), field) == getattr(getattr(cfg, section), field), (name, path)
    with pytest.raises(TypeError):
        bench_update.override(cfg, {"agent.no_such_knob": 1})


@pytest.mark.parametrize("stage, changed, kept", [("networks", "agent", "replay"), ("replay", "replay", "agent")])
def test_each_stage_runs_its_part_of_the_update_and_leaves_the_rest(stage, changed, kept):
    job = bench_update.stage_job(("stage", stage), small_config(), 1, stage)
    before = job.init(*job.init_args)
    copy = jax.tree.map(jnp.array, before)  # the job donates its input
    after = job.fn(before)
    differs = lambda a, b: any(bool(jnp.any(x != y)) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))  # noqa: E731
    assert differs(getattr(copy, changed), getattr(after, changed))
    assert not differs(getattr(copy, kept), getattr(after, kept))
