"""pddpg_jax.programs: programs compiled in background threads, at the same time."""
import threading

import jax
import jax.numpy as jnp
import pytest

from pddpg_jax.programs import CompilingProgram


def test_it_runs_the_program_it_compiled_once():
    traces = []

    def f(x, y):
        traces.append(1)
        return {"sum": x + y, "scaled": 2 * x}

    x, y = jnp.arange(3.0), jnp.ones(3)
    program = CompilingProgram(jax.jit(f), jax.ShapeDtypeStruct((3,), jnp.float32), y, name="f")
    for _ in range(3):
        out = program(x, y)
    assert jnp.array_equal(out["sum"], x + y) and jnp.array_equal(out["scaled"], 2 * x)
    assert len(traces) == 1


def test_the_programs_compile_at_the_same_time():
    # a's tracing waits for b's to start: compiled one after another, a would wait in vain.
    b_started = threading.Event()

    def a(x):
        assert b_started.wait(timeout=30), "b was not traced while a was"
        return x + 1

    def b(x):
        b_started.set()
        return x * 2

    x = jnp.ones(2)
    program_a = CompilingProgram(jax.jit(a), x, name="a")
    program_b = CompilingProgram(jax.jit(b), x, name="b")
    assert jnp.array_equal(program_a(x), x + 1) and jnp.array_equal(program_b(x), x * 2)


def test_a_compilation_error_is_raised_by_the_call():
    def bad(x):
        raise ValueError("no such shape")

    program = CompilingProgram(jax.jit(bad), jnp.ones(2), name="bad")
    with pytest.raises(ValueError, match="no such shape"):
        program(jnp.ones(2))


def test_it_keeps_the_donation_and_refuses_other_shapes():
    program = CompilingProgram(jax.jit(lambda x: x + 1, donate_argnums=0), jnp.ones(4), name="inc")
    x = jnp.ones(4)
    assert jnp.array_equal(program(x), jnp.full(4, 2.0))
    assert x.is_deleted()  # donated, as the jitted function would
    with pytest.raises(TypeError):
        program(jnp.ones(5))  # compiled for (4,): it never recompiles
