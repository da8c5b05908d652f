"""A failed checkpoint read or write is said once, in the caller's line: what orbax's threads log about
it is held back, also through a handler made before (logging.basicConfig's keeps the stderr it was
given, so redirecting stderr alone let asyncio's "Task exception was never retrieved" and its traceback
through now and then: a flaky bad-input test)."""
import io
import logging

import pytest

from pddpg_jax import checkpoint


@pytest.fixture
def asyncio_log():
    logger, stream = logging.getLogger("asyncio"), io.StringIO()
    handler, level = logging.StreamHandler(stream), logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.WARNING)
    yield logger, stream
    logger.removeHandler(handler)
    logger.setLevel(level)


def test_a_failure_s_task_complaints_are_held_back_while_and_after_it_fails(asyncio_log):
    logger, stream = asyncio_log
    with pytest.raises(RuntimeError), checkpoint._orbax_quiet():
        logger.error("Task exception was never retrieved")  # an orbax thread, before the caller's except clause
        raise RuntimeError("a read failed")
    logger.error("Task exception was never retrieved")  # an abandoned task collected later, up to the exit
    assert stream.getvalue() == ""


def test_after_a_success_the_loggers_are_as_they_were(asyncio_log):
    logger, stream = asyncio_log
    with checkpoint._orbax_quiet():
        logger.error("held back")
    logger.error("said")
    assert stream.getvalue() == "said\n" and logging.getLogger("asyncio").level == logging.WARNING
