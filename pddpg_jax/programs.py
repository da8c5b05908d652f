"""Compiling a run's programs (init, run_chunk, evaluate) at the same time, each in its own thread.

XLA compiles outside Python's lock, so a run that starts its programs' compilations together waits for
the slowest one rather than for their sum (`experiments/bench_startup.py` measures it). The threads are
not daemons: a process that ends while one compiles waits for it (a daemon thread killed inside XLA's
C++ code aborts the process).
"""
from __future__ import annotations

import concurrent.futures
import threading

import jax


class CompilingProgram:
    """`jitted` compiled for the arguments `shapes` (arrays or jax.ShapeDtypeStruct) in a background
    thread. Calling it waits for the compilation, then runs it: it takes only arguments of those shapes,
    dtypes and placements (it never recompiles), and raises the compilation's error, if any, there."""

    def __init__(self, jitted, *shapes, name: str = "program"):
        self.name = name
        self._compiled: concurrent.futures.Future = concurrent.futures.Future()
        threading.Thread(target=self._compile, args=(jitted, shapes), name=f"compile {name}").start()

    def _compile(self, jitted, shapes):
        try:
            self._compiled.set_result(jitted.lower(*shapes).compile())
        except BaseException as e:  # noqa: B036 (handed to whoever calls the program)
            self._compiled.set_exception(e)

    def compiled(self) -> jax.stages.Compiled:
        return self._compiled.result()

    def __call__(self, *args):
        return self.compiled()(*args)
